"""The ``aif-sumo`` command.

    aif-sumo run SCENARIO.sumocfg --out DIR [--seed N] [--ego ID] [--controller NAME] [--set k=v ...]
                 [--gui] [--gui-screenshots DIR] [--format csv|parquet]
                 [--sumo-output fcd,ssm,tripinfo]
    aif-sumo check SCENARIO.sumocfg [--ego ID] [--set k=v ...]
    aif-sumo params
    aif-sumo batch | sweep | plot | reproduce   (aif_controller.experiments.commands)

Each subcommand is a ``add_<name>_parser(subparsers)`` function that registers its arguments and
sets ``func``, a function of the parsed arguments returning the exit code. Bad input
(:class:`UserError`, exit 2) and a SUMO failure mid-run (:class:`SimulationError`, exit 3) become
one line ``aif-sumo: error: ...`` on stderr, never a traceback, and so does a file system that
refuses a write (a full disk, a name too long, no permission, a read-only file system: exit 2).
Ctrl-C exits with 130; SIGTERM is handled as Ctrl-C is (:class:`~.errors.Terminated`) and exits
with 143. Either prints one line on stderr.
"""
from __future__ import annotations

import _thread
import argparse
import contextlib
import importlib
import os
import signal
import sys
import threading
from collections.abc import Sequence

from . import __version__
from .errors import SimulationError, Terminated, UserError, closest
from .options import (add_controller_option, add_ego_option, add_max_sim_time_option,
                      add_output_options, add_set_option, check_controller_arg, overrides_from_args)

PROG = "aif-sumo"
_EXPERIMENT_MODULES = tuple(f"aif_controller.experiments.{m}" for m in ("commands", "batch", "plot", "reproduce"))


def _cmd_run(args) -> int:
    from .cosim.confine import is_program
    from .cosim.runner import run_scenario

    check_controller_arg(args)
    overrides = overrides_from_args(args)
    gui = args.gui or args.gui_screenshots is not None
    # the program exists for this one run: the kernel may confine its writes (sumo-gui writes
    # its own settings, so a --gui run is not confined)
    result = run_scenario(args.scenario, args.out, seed=args.seed, ego=args.ego,
                          controller=args.controller, overrides=overrides, gui=gui,
                          screenshots=args.gui_screenshots, max_sim_time=args.max_sim_time,
                          confine=is_program() and not gui, fmt=args.table_format,
                          sumo_outputs=args.sumo_output)
    s = result.summary
    print(f"trace:   {result.trace_path}")
    print(f"summary: {result.summary_path}")
    line = f"{s['run_id']}: {s['outcome']}"
    if s["outcome"] == "collision":
        line += (f" at t={s['collision_time']:.2f} s with '{s['collision_with']}'"
                 f" ({s['collision_speed']:.2f} m/s relative speed)")
    else:
        md = s["min_distance"]
        line += f", min distance {md:.2f} m" if md is not None else ", no other vehicle"
        line += f", ended by {s['end_reason']} at t={s['end_time']:.2f} s"
    unseen = s.get("sumo_ego_collisions_unseen") or 0
    if unseen:
        line += (f"; warning: SUMO recorded {unseen} collision{'s' if unseen > 1 else ''} of the "
                 f"ego that the footprints did not see (sumo_collisions in the summary)")
    print(line)
    return 0


def add_run_parser(sub) -> None:
    p = sub.add_parser("run", help="run one scenario with one seed, write trace.csv and summary.csv",
                       description="Run one SUMO scenario; the ego is driven by the chosen controller.")
    p.add_argument("scenario", metavar="SCENARIO.sumocfg", help="SUMO configuration file")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--seed", type=int, default=0, help="seed of SUMO and of the driver model (default 0)")
    add_ego_option(p)
    add_controller_option(p)
    add_set_option(p)
    p.add_argument("--gui", action="store_true",
                   help="watch the run in sumo-gui: the ego coloured by its emotion, its planned "
                        "path, the predicted particles (same trace as without --gui)")
    p.add_argument("--gui-screenshots", metavar="DIR", default=None,
                   help="with the live view, save DIR/step<N>.png at every planning step "
                        "(implies --gui)")
    add_max_sim_time_option(p)
    add_output_options(p)
    p.set_defaults(func=_cmd_run)


def _cmd_check(args) -> int:
    from .cosim.check import check_scenario

    report = check_scenario(args.scenario, ego=args.ego, overrides=overrides_from_args(args))
    print(report.text())
    return report.exit_code


def add_check_parser(sub) -> None:
    p = sub.add_parser("check", help="check a scenario without simulating the driver",
                       description="Print the ego, the model parameters that differ from the "
                                   "defaults and where they come from, the scripted manoeuvres, the "
                                   "other vehicles, and warnings a user can act on. Exit 0 clean, "
                                   "1 warnings, 2 errors.")
    p.add_argument("scenario", metavar="SCENARIO.sumocfg", help="SUMO configuration file")
    add_ego_option(p)
    add_set_option(p)
    p.set_defaults(func=_cmd_check)


def _cmd_params(args) -> int:
    from .model.params import (MAX_BELIEF_WORK, MAX_POLICY_WORK, describe_parameters,
                               parameter_info)

    rows = describe_parameters()
    width = max(len(name) for name, _, _ in rows)
    info = {name: parameter_info(name) for name, _, _ in rows}
    rwidth = max(len(r) for r, _, _ in info.values())
    uwidth = max(len("unit"), *(len(u) for _, u, _ in info.values()))
    shown = {name: ",".join(map(str, v)) if isinstance(v, tuple) else str(v) for name, _, v in rows}
    dwidth = max(len("default"), *(len(v) for v in shown.values()))
    print(f"{'name':<{width}}  {'group':<7}  {'valid range':<{rwidth}}  {'unit':<{uwidth}}  "
          f"{'default':<{dwidth}}  meaning")
    for name, group, _ in rows:
        valid, unit, meaning = info[name]
        print(f"{name:<{width}}  {group:<7}  {valid:<{rwidth}}  {unit:<{uwidth}}  "
              f"{shown[name]:<{dwidth}}  {meaning}")
    print(f"\nAlso: cem_elites <= cem_samples, cem_knots <= horizon, emotion_window < horizon, "
          f"norm_p_gross <= norm_p_marginal, dt a whole number of milliseconds, "
          f"cem_samples x horizon x particles <= {MAX_POLICY_WORK:g} and "
          f"particles x norm_candidates <= {MAX_BELIEF_WORK:g} (memory and time of one step).")
    print("Set with --set name=value, or <param key=\"aif.name\" value=\"...\"/> on the ego's "
          "<vehicle> or <vType>.")
    return 0


def add_params_parser(sub) -> None:
    p = sub.add_parser("params", help="list every model parameter with its valid range and default",
                       description="List every parameter --set and aif.* params accept.")
    p.set_defaults(func=_cmd_params)


def _add_experiment_commands(sub) -> None:
    """``batch``, ``plot`` and ``reproduce``, registered by aif_controller.experiments.commands.

    An installation without (some of) the experiments package still runs ``run`` and ``params``.
    """
    try:
        commands = importlib.import_module("aif_controller.experiments.commands")
        commands.add_experiment_commands(sub)
    except ModuleNotFoundError as exc:
        if exc.name not in _EXPERIMENT_MODULES:  # a missing module is absent, a bug is not
            raise


def did_you_mean(name: str, known) -> str:
    """``"; did you mean X?"`` for the known name closest to a mistyped one, else ``""``."""
    close = closest(name, known)
    return f"; did you mean {close}?" if close else ""


class _Parser(argparse.ArgumentParser):
    """argparse's parser with its usage errors on one line, as every other error (exit 2):
    ``aif-sumo: error: COMMAND: ...; see `aif-sumo COMMAND --help```, instead of the usage text
    and then the error. The subcommands' parsers are of this class too (argparse makes them of
    their parent's class).

    A mistyped option or subcommand ends with the closest known one instead
    (``run: unrecognized option --outt; did you mean --out?``), and is named before any other
    usage error of the line: ``--outt DIR`` in place of ``--out DIR`` is a mistyped ``--out``
    before it is a missing one. Each subcommand's parser refuses what it does not know itself
    (``parse_known_args`` leaves nothing over), so the error names that subcommand and its
    options."""

    _commands = None  # the subcommands' action, on the parser that has them

    def add_subparsers(self, **kwargs):
        self._commands = super().add_subparsers(**kwargs)
        return self._commands

    def parse_known_args(self, args=None, namespace=None):
        args = sys.argv[1:] if args is None else list(args)
        self._refuse_unknown(args)
        namespace, extras = super().parse_known_args(args, namespace)
        if extras:
            self.error(f"unrecognized arguments: {' '.join(extras)}")
        return namespace, extras

    def _refuse_unknown(self, args: list[str]) -> None:
        """Exit 2 on the first option-like word no option of this parser starts with, or on a
        subcommand that is none of them. An option-like word is what argparse reads as an option:
        a dash and more, no space, not a negative number, before ``--``."""
        options = [o for o in self._option_string_actions if o.startswith("--")]
        for word in args:
            if word == "--":
                return
            if not word.startswith("-") or word == "-" or " " in word or _is_number(word):
                if self._commands is not None:  # the subcommand; what follows is its own
                    commands = self._commands.choices
                    if word not in commands:
                        self._fail(f"unknown command {word!r} (choose from {', '.join(commands)})",
                                   did_you_mean(word, commands))
                    return
                continue
            name = word.split("=", 1)[0]
            if name in self._option_string_actions or any(o.startswith(name) for o in options
                                                          if name.startswith("--")):
                continue  # known, or a prefix argparse resolves (or calls ambiguous)
            self._fail(f"unrecognized option {name}", did_you_mean(name, options))

    def _fail(self, message: str, hint: str = "") -> None:
        command = self.prog[len(PROG):].strip()
        where = f"{command}: " if command else ""
        tail = hint or f"; see `{self.prog} --help`"
        self.exit(2, f"{PROG}: error: {where}{message}{tail}\n")

    def error(self, message):
        self._fail(" ".join(message.split()))


def _is_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="Active inference driver with emotion, "
                     "co-simulated in SUMO.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    add_run_parser(sub)
    add_check_parser(sub)
    _add_experiment_commands(sub)
    add_params_parser(sub)
    return parser


#: the signals that arrived during this command: an exception raised while one unwinds is the
#: signal's, whatever turned it into something else on the way (numba, compiling a kernel when
#: Ctrl-C arrives, reports it as a RuntimeError or a SystemError)
_signalled: list[int] = []


def _on_sigterm(signum, frame) -> None:
    _signalled.append(signum)
    # a second SIGTERM must not interrupt the clean-up the first one started
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise Terminated()


def _on_sigint(signum, frame) -> None:
    _signalled.append(signum)
    raise KeyboardInterrupt


def _on_unraisable(unraisable) -> None:
    """An interrupt raised where Python cannot propagate it is delivered again, to the main flow,
    instead of being printed as a traceback and dropped. numba's compiler calls back into Python
    through ctypes, and a Ctrl-C that lands in such a callback is otherwise lost."""
    if unraisable.exc_type is None or not issubclass(unraisable.exc_type, KeyboardInterrupt):
        sys.__unraisablehook__(unraisable)
        return
    if not _signalled:
        _signalled.append(signal.SIGTERM if issubclass(unraisable.exc_type, Terminated)
                          else signal.SIGINT)
    try:
        signal.signal(signal.SIGINT, _on_sigint)
    except ValueError:  # not the main thread: the first signal's exit code is still reported
        return
    # from another thread, a moment later: raised here, it would be dropped again; one that lands in
    # the next callback comes back here
    again = threading.Timer(0.01, _thread.interrupt_main, (signal.SIGINT,))
    again.daemon = True
    again.start()


def _signal_exit() -> int:
    """The one line and the exit code of the first signal that arrived: 143 for SIGTERM, 130 for
    Ctrl-C."""
    if _signalled[0] == signal.SIGTERM:
        print(f"{PROG}: terminated (SIGTERM)", file=sys.stderr)
        return Terminated.exit_code
    print(f"{PROG}: interrupted", file=sys.stderr)
    return 130


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _signalled.clear()
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    # a SIGINT the shell ignores (a background job) stays ignored
    previous_int = signal.getsignal(signal.SIGINT)
    if previous_int is signal.default_int_handler:
        signal.signal(signal.SIGINT, _on_sigint)
    previous_hook, sys.unraisablehook = sys.unraisablehook, _on_unraisable
    try:
        code = int(args.func(args) or 0)
        return _signal_exit() if _signalled else code
    except (UserError, SimulationError) as exc:
        if _signalled:
            return _signal_exit()
        message = " ".join(str(exc).split())
        print(f"{PROG}: error: {message}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt as exc:  # Terminated too
        _signalled.append(signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT)
        return _signal_exit()
    except BrokenPipeError:  # the reader of stdout went away (`aif-sumo params | head`)
        sys.stdout = None
        return 0
    except OSError as exc:  # a write outside outputs.write_atomic that the file system refused
        from .cosim.outputs import OUTPUT_ERRNOS

        if exc.errno not in OUTPUT_ERRNOS:
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"{PROG}: error: {where}cannot write it: {OUTPUT_ERRNOS[exc.errno]}", file=sys.stderr)
        return 2
    except Exception:
        if _signalled:
            return _signal_exit()
        raise
    finally:
        sys.unraisablehook = previous_hook
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)


def run() -> None:
    """The ``aif-sumo`` command: :func:`main`'s exit code. After a signal the process ends at
    once, its streams flushed: every result is written or removed by then, and the interpreter's
    finalisation after an interrupted numba compile can crash (a segmentation fault, seen once in
    four cold runs interrupted 10 s in), which would turn exit 130 into -11."""
    code = main()
    if _signalled:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    run()
