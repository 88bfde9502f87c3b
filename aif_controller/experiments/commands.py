"""The experiment subcommands of ``aif-sumo``: ``batch``, ``sweep``, ``plot`` (with ``--map``) and
``reproduce``.

:func:`add_experiment_commands` registers them on the command line's subparsers; each sets
``func``, a function of the parsed arguments returning the exit code, as ``aif-sumo run`` does.
"""
from __future__ import annotations

from .batch import add_batch_parser
from .emotion_map import add_map_options
from .plot import add_plot_parser
from .reproduce import add_reproduce_parser
from .sweep import add_sweep_parser


def add_experiment_commands(subparsers) -> None:
    """Register ``batch``, ``sweep``, ``plot`` and ``reproduce`` on an argparse subparsers object."""
    add_batch_parser(subparsers)
    add_sweep_parser(subparsers)
    add_plot_parser(subparsers)
    add_map_options(subparsers.choices["plot"])
    add_reproduce_parser(subparsers)
