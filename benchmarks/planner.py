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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30, help="planning steps per measurement")
    ap.add_argument("--repeat", type=int, default=2, help="interleaved repetitions of every case")
    args = ap.parse_args()
    dt = resolve_params().driver.dt
    measure(ROUTINE, 5)  # warm-up: first-use costs of numpy, numba and the network must not count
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
