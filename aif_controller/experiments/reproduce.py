"""``aif-sumo reproduce``: run a paper's experiment, draw its figures and write its report.

``--paper`` chooses whose: each paper is a module of :mod:`.papers` (its experiment, its measures,
its table of checks and its report, written with the toolkit of :mod:`.findings`), and this one
only parses the command line and hands it to the paper's ``reproduce``.
"""
from __future__ import annotations

import sys
from pathlib import Path

from ..errors import UserError
from ..options import add_controller_option, add_set_option, overrides_from_args
from .batch import add_executor_options
from .papers import collision_avoidance, emotion

def add_reproduce_parser(sub) -> None:
    p = sub.add_parser("reproduce", help="run a paper's experiment: batch, figures and report",
                       description="Run the experiment of a paper, then draw the figures and write "
                                   "DIR/report.md. --paper emotion (the default): both scenarios of "
                                   "the emotion paper, half the runs compliant and half "
                                   "non-compliant. --paper collision-avoidance: the three scenarios "
                                   "of the collision-avoidance paper with its runs per condition "
                                   "(docs/reproduction-collision-avoidance.md). Resumable like "
                                   "`aif-sumo batch`.")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--paper", choices=list(PAPERS), default=emotion.PAPER,
                   help="whose experiment: emotion (default) or collision-avoidance")
    p.add_argument("--runs", type=int, default=None, metavar="N",
                   help="emotion: runs per scenario, an even number (default 128: 64 + 64); "
                        "collision-avoidance: runs per condition (default: the paper's, 32 per "
                        "lead-braking condition, 64 per incursion and 96 per right-turn variant)")
    p.add_argument("--only", action="append", default=[], metavar="GLOB",
                   help="collision-avoidance: only the conditions whose scenario/variant matches "
                        "(repeatable), e.g. 'lead_vehicle_braking/v10_*'")
    add_controller_option(p)
    add_set_option(p, every_run=True)
    p.add_argument("--no-predictions", action="store_true",
                   help="emotion: do not save predictions.npz (about 1.4 MB per run); the trajectory "
                        "figures then show no predicted paths (collision-avoidance runs save none)")
    add_executor_options(p)
    p.set_defaults(func=_cmd_reproduce)


def _emotion(args, command: str | None):
    if args.only:
        raise UserError("--only selects conditions of --paper collision-avoidance; the emotion "
                        "paper's experiment always runs both of its scenarios")
    return emotion.reproduce(args.out, runs=128 if args.runs is None else args.runs,
                             jobs=args.jobs, controller=args.controller,
                             overrides=overrides_from_args(args), executor=args.executor,
                             scheduler=args.scheduler, save_predictions=not args.no_predictions,
                             progress=not args.no_progress, command=command)


def _collision_avoidance(args, command: str | None):
    return collision_avoidance.reproduce_ca(
        args.out, runs=args.runs, only=args.only, jobs=args.jobs, controller=args.controller,
        overrides=overrides_from_args(args), executor=args.executor, scheduler=args.scheduler,
        progress=not args.no_progress, command=command)


#: ``--paper`` name -> its reproduction of the parsed arguments and the command line, returning
#: ``(report path, wall seconds)``
PAPERS = {emotion.PAPER: _emotion, collision_avoidance.PAPER: _collision_avoidance}


def _cmd_reproduce(args) -> int:
    command = "aif-sumo " + " ".join(sys.argv[1:]) if sys.argv[1:] else None
    path, wall = PAPERS[args.paper](args, command)
    print(f"report:  {path}")
    print(f"figures: {Path(args.out) / 'figures'}")
    print(f"wall time: {wall:.1f} s ({wall / 60:.1f} min)")
    return 0
