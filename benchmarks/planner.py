"""Wall time of one planning step of the active inference driver, on one core.

Paper configuration: 75 particles, 32 norm candidates, H = 30, CEM 100 samples, on the shipped
two-lane road. Prints a table of

- a routine step (belief update, predictions, extension of the reference policy), one other
  vehicle oncoming: median and 90th percentile;
- a step with a full replan (forced), CEM 100 x 10 and the default 100 x 20;
- 1, 3, 10 and 30 other vehicles in perception range (oncoming and leading cars, default
  parameters: the ego replans when surprised), and the cost per added vehicle (least squares);

with the real-time factor dt / median step time, and the first-run compile time of the
numba kernels (a fresh process with an empty cache, then one that loads the cache).

Times are the process's CPU time per step (one core, no threads: what a step costs even when
the machine is shared and the wall clock is not), with the wall-clock median beside them. Run:
``python benchmarks/planner.py [--steps N] [--repeat R]``: each case is measured ``--repeat``
times, interleaved, and the median over all steps is printed.

``--parts``: instead, where a full replan's time goes: the wall time per step (mean over
``--steps`` replanning steps) inside each compiled kernel, called from Python, and the rest
outside them (Python, numpy and the calls' own overhead). Each call is timed, which adds a
little to it; the total beside is the same steps untimed.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from aif_controller.model.driver import Driver, Percept  # noqa: E402
from aif_controller.model.params import resolve_params  # noqa: E402
from aif_controller.model.road import Road  # noqa: E402

NET = Path(__file__).resolve().parents[1] / "sumo_nets" / "two_lane_road" / "two_lane_road.net.xml"
V = 17.88  # m/s, everybody's speed
LANE_Y = 1.825  # m, lane centres at -/+ this


def traffic(n: int, k: int, dt: float) -> list[Percept]:
    """``n`` other vehicles at step ``k``: alternately oncoming in the west lane (from 150 m on,
    every 20 m) and leading in the east lane (from 30 m on, every 15 m, at the ego's speed)."""
    out = []
    for i in range(n):
        if i % 2 == 0:
            x0 = 150.0 + 20.0 * (i // 2)
            state = np.array([x0 - V * dt * k, LANE_Y, np.pi, V])
        else:
            x0 = 30.0 + 15.0 * (i // 2)
            state = np.array([x0 + V * dt * k, -LANE_Y, 0.0, V])
        out.append(Percept(f"v{i}", state, 4.2, 1.72))
    return out


def measure(overrides: list[tuple[str, str]], steps: int, vehicles: int = 1,
            replan: bool = False) -> np.ndarray:
    """CPU and wall times (s), (steps, 2), of ``steps`` planning steps after the first (which
    has no predictions); ``replan``: every step replans (its surprise starts at the threshold).
    """
    params = resolve_params([(k, v, "benchmark") for k, v in overrides])
    road = Road.from_net_file(NET)
    d = Driver(road, params, 4.2, 1.72, V, np.random.default_rng(0), np.random.default_rng(1),
               route=("east",))
    dt = params.driver.dt
    ego = np.array([0.0, -LANE_Y, 0.0, V, 0.0])
    times = []
    for k in range(steps + 1):
        others = traffic(vehicles, k, dt)
        if replan:
            d.surprise = d.p.surprise_threshold
        c0, t0 = time.process_time(), time.perf_counter()
        d.step(k, ego, others)
        times.append((time.process_time() - c0, time.perf_counter() - t0))
        ego = ego + np.array([V * dt, 0, 0, 0, 0])
    return np.array(times[1:])


ROUTINE = [("surprise_threshold", "1e9")]
CASES = [
    ("routine step (no replan)", ROUTINE, 1, False),
    ("full replan, CEM 100 x 10", [("cem_iterations_replan", "10")], 1, True),
    ("full replan, CEM 100 x 20 (default)", [], 1, True),
    *[(f"{n} other vehicle{'s' if n > 1 else ''}, default", [], n, False) for n in (1, 3, 10, 30)],
]

COMPILE = ("import time; t = time.perf_counter(); from aif_controller.model import kernels; "
           "kernels.warm_up(); print(time.perf_counter() - t)")


def compile_time() -> tuple[float, float] | None:
    """Seconds to import and compile every kernel in a fresh process, with an empty numba cache
    and then with that cache filled; None where the code has no numba kernels."""
    try:
        from aif_controller.model import kernels  # noqa: F401
    except ImportError:
        return None
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        root = str(Path(__file__).resolve().parents[1])
        env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
        out = [float(subprocess.run([sys.executable, "-c", COMPILE], env=env, check=True,
                                    capture_output=True, text=True).stdout) for _ in range(2)]
    return out[0], out[1]


def parts(steps: int) -> None:
    """Print the wall time per full replanning step (CEM 100 x 20) inside each compiled kernel
    and outside them, means over ``steps`` steps."""
    from numba.core.registry import CPUDispatcher

    from aif_controller.model import kernels

    plain = measure([], steps, 1, True)[:, 1].sum() / steps  # untimed, for the total
    spent: dict[str, list] = {}

    def timed(name, f):
        def call(*a):
            t = time.perf_counter()
            try:
                return f(*a)
            finally:
                rec = spent.setdefault(name, [0.0, 0])
                rec[0] += time.perf_counter() - t
                rec[1] += 1
        return call

    kept = {name: f for name, f in vars(kernels).items() if isinstance(f, CPUDispatcher)}
    try:
        for name, f in kept.items():
            setattr(kernels, name, timed(name, f))
        total = measure([], steps, 1, True)[:, 1].sum()
    finally:
        for name, f in kept.items():
            setattr(kernels, name, f)
    inside = sum(t for t, _ in spent.values())
    print(f"full replan, CEM 100 x 20 (default): {total / steps * 1e3:.1f} ms per step with each "
          f"call timed, {plain * 1e3:.1f} ms untimed (means over {steps} steps)")
    print(f"{'part':26s} {'ms per step':>11s} {'share':>6s} {'calls per step':>15s}"
          f" {'us per call':>12s}")
    for name, (t, n) in sorted(spent.items(), key=lambda kv: -kv[1][0]):
        if t / steps >= 5e-6:
            print(f"{'kernels.' + name:26s} {t / steps * 1e3:11.2f} {t / total:6.0%}"
                  f" {n / steps:15.1f} {t / n * 1e6:12.1f}")
    print(f"{'outside the kernels':26s} {(total - inside) / steps * 1e3:11.2f} "
          f"{(total - inside) / total:6.0%}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30, help="planning steps per measurement")
    ap.add_argument("--repeat", type=int, default=2, help="interleaved repetitions of every case")
    ap.add_argument("--parts", action="store_true",
                    help="where a full replan's time goes, kernel by kernel")
    args = ap.parse_args()
    dt = resolve_params().driver.dt
    measure(ROUTINE, 5)  # warm-up: first-use costs of numpy, numba and the network must not count
    if args.parts:
        parts(args.steps)
        return
    times: dict[str, list] = {name: [] for name, *_ in CASES}
    for _ in range(args.repeat):
        for name, overrides, n, replan in CASES:
            times[name].append(measure(overrides, args.steps, n, replan))
    print(f"{'case':38s} {'median ms':>10s} {'p90 ms':>8s} {'real-time factor':>17s}"
          f" {'wall median ms':>15s}")
    medians = {}
    for name, _, n, _ in CASES:
        t = np.concatenate(times[name])
        med, p90, wall = np.median(t[:, 0]), np.percentile(t[:, 0], 90), np.median(t[:, 1])
        medians[name] = (n, med)
        print(f"{name:38s} {med * 1e3:10.1f} {p90 * 1e3:8.1f} {dt / med:17.2f} {wall * 1e3:15.1f}")
    n, med = np.array([v for k, v in medians.items() if k.endswith("default")]).T
    slope = np.polyfit(n, med, 1)[0]
    per = np.diff(med) / np.diff(n)
    print(f"cost per added vehicle: {slope * 1e3:.1f} ms (least squares over 1-30); "
          "between counts: " + ", ".join(f"{a:.0f}-{b:.0f}: {p * 1e3:.1f} ms"
                                         for a, b, p in zip(n[:-1], n[1:], per)))
    ct = compile_time()
    print("numba compile time: " + ("none (no kernels)" if ct is None else
                                    f"{ct[0]:.1f} s with an empty cache, {ct[1]:.1f} s from the cache"))


if __name__ == "__main__":
    main()
