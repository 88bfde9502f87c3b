"""Cost of the co-simulation runner per SUMO step, without a planner.

Runs ``scenarios/lateral_incursion/noncompliant.sumocfg`` with ``--controller constant`` a few
times (each run in its own process: libsumo runs one simulation per process) and prints, over all
SUMO steps after the ego's departure (SUMO's start-up and the loading of the scenario excluded):

- ``step``: wall time from one SUMO step to the next: everything the runner does per step;
- ``sumo``: the time spent inside ``libsumo.simulationStep`` alone;
- ``runner``: the difference, the runner's own cost (reading vehicles, placing the ego, the
  collision, distance and conflict checks, and per planning step the trace row).

Figures only, no thresholds: later work compares the planner's share against them.

    python benchmarks/runner.py [--repeat 5] [--scenario PATH] [--controller constant]
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT = REPO / "scenarios" / "lateral_incursion" / "noncompliant.sumocfg"


def child(scenario: str, controller: str) -> None:
    """One run with the SUMO step timed; prints a JSON line of per-step timings (s)."""
    sys.path.insert(0, str(REPO))
    import libsumo

    from aif_controller.cosim import runner, sumo

    calls: list[float] = []  # perf_counter at the start of each SUMO step
    inside: list[float] = []  # time inside libsumo.simulationStep
    original = sumo.SumoAdapter.step

    def timed_step(self):
        calls.append(time.perf_counter())
        t0 = time.perf_counter()
        original(self)
        inside.append(time.perf_counter() - t0)

    sumo.SumoAdapter.step = timed_step
    departed_at: list[int] = []
    original_start = runner.RunContext.__init__

    def mark(self, *args, **kwargs):  # the controller is started once the ego has departed
        departed_at.append(len(calls))
        original_start(self, *args, **kwargs)

    runner.RunContext.__init__ = mark
    with tempfile.TemporaryDirectory() as out:
        wall0 = time.perf_counter()
        result = runner.run_scenario(scenario, out, seed=0, controller=controller)
        wall = time.perf_counter() - wall0
    first = departed_at[0] if departed_at else 0
    steps = [b - a for a, b in zip(calls[first:], calls[first + 1:])]
    print(json.dumps({"step": steps, "sumo": inside[first + 1:], "wall": wall,
                      "outcome": result.summary["outcome"], "libsumo": libsumo.__file__}))


def percentile(values, q):
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scenario", default=str(DEFAULT))
    ap.add_argument("--controller", default="constant")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.scenario, args.controller)
        return
    step, inside, walls = [], [], []
    for _ in range(args.repeat):
        proc = subprocess.run([sys.executable, __file__, "--child", "--scenario", args.scenario,
                               "--controller", args.controller], capture_output=True, text=True)
        if proc.returncode != 0:
            sys.exit(proc.stderr)
        data = json.loads(proc.stdout.strip().splitlines()[-1])
        step += data["step"]
        inside += data["sumo"]
        walls.append(data["wall"])
    own = [s - i for s, i in zip(step, inside)]
    print(f"scenario {Path(args.scenario).relative_to(REPO) if Path(args.scenario).is_relative_to(REPO) else args.scenario}, "
          f"controller {args.controller}, {args.repeat} runs, {len(step)} SUMO steps "
          f"(outcome {data['outcome']})")
    print(f"{'per SUMO step':<15} {'median':>10} {'p90':>10}")
    for name, values in (("step", step), ("sumo", inside), ("runner", own)):
        print(f"{name:<15} {statistics.median(values) * 1e6:8.1f} us {percentile(values, 0.9) * 1e6:8.1f} us")
    print(f"whole run_scenario (incl. start-up): median {statistics.median(walls) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
