"""Command-line options shared by the subcommands of ``aif-sumo``, defined once.

``--controller``, ``--ego`` and ``--set`` choose how a run is configured (``run``, ``batch``,
``reproduce``), ``--format`` and ``--sumo-output`` what files it writes (``run``, ``batch``,
``sweep``); :func:`overrides_from_args` turns ``--set name=value`` into the
``(name, value, source)`` overrides that :func:`~aif_controller.model.params.resolve_params`
validates, and :func:`check_controller_arg` checks the controller name before anything runs.
"""
from __future__ import annotations

from collections.abc import Iterable

from .cosim.controllers import CONTROLLERS, check_controller
from .errors import UserError


def add_controller_option(p) -> None:
    p.add_argument("--controller", default="active_inference", metavar="NAME",
                   help=f"who drives the ego: {', '.join(CONTROLLERS)} (default active_inference)")


def add_ego_option(p) -> None:
    p.add_argument("--ego", metavar="ID", default=None,
                   help="id of the ego vehicle (default: the vehicle with the aif.controller param)")


def add_max_sim_time_option(p, every_run: bool = False) -> None:
    where = " each run" if every_run else " the run"
    p.add_argument("--max-sim-time", type=float, default=None, metavar="S",
                   help=f"the simulated time{where} may last (default 600 s); a scenario without "
                        f"<end> lasts up to 3600 s")


def add_output_options(p, every_run: bool = False) -> None:
    """``--format`` and ``--sumo-output``: the files a run writes (``docs/outputs.md``)."""
    from .cosim.outputs import SUMO_OUTPUTS, TABLE_FORMATS

    where = " of every run" if every_run else ""
    p.add_argument("--format", choices=TABLE_FORMATS, default="csv", dest="table_format",
                   help=f"file type of the trace and summary{where}: csv (default) or parquet")
    p.add_argument("--sumo-output", metavar="NAMES", default=None,
                   help=f"also have SUMO write its own outputs{where} into the run directory, a "
                        f"comma list of {', '.join(SUMO_OUTPUTS)} "
                        f"({', '.join(SUMO_OUTPUTS.values())})")


def add_set_option(p, every_run: bool = False) -> None:
    where = " in every run" if every_run else ""
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help=f"override a model parameter{where} (repeatable; see `aif-sumo params` "
                        f"for names and valid ranges)")


def check_controller_arg(args) -> None:
    """UserError naming ``--controller`` if it names no controller."""
    check_controller(args.controller)


def parse_assignments(items: Iterable[str], source: str = "--set") -> list[tuple[str, str, str]]:
    """Parse ``name=value`` strings from the command line into override triples."""
    out = []
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise UserError(f"{source} {item!r}: expected name=value, e.g. --set horizon=30")
        out.append((name.strip(), value, source))
    return out


def overrides_from_args(args) -> list[tuple[str, str, str]]:
    """The ``--set`` overrides of parsed arguments (and ``--save-predictions`` where it exists)."""
    overrides = parse_assignments(getattr(args, "set", None) or [])
    if getattr(args, "save_predictions", False):
        overrides.append(("save_predictions", "true", "--save-predictions"))
    return overrides
