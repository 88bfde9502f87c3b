"""Wall time of one planning step of the active inference driver, on one core.

Paper configuration: 75 particles, CEM 100 samples x 10 iterations, H = 30, one other vehicle
oncoming on the shipped two-lane road. Prints the median and 90th percentile of

- a routine step (belief update, predictions, extension of the reference policy), and
- a full replan with CEM 100 x 10 and with the default 100 x 20,

and the real-time factor dt / step time. Run: ``python benchmarks/planner.py [--steps N]``.
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from aif_controller.model.driver import Driver, Percept  # noqa: E402
from aif_controller.model.params import resolve_params  # noqa: E402
from aif_controller.model.road import Road  # noqa: E402

NET = Path(__file__).resolve().parents[1] / "sumo_nets" / "two_lane_road" / "two_lane_road.net.xml"


def measure(threshold: str, iterations: int, steps: int) -> np.ndarray:
    params = resolve_params([("surprise_threshold", threshold, "benchmark"),
                             ("cem_iterations_replan", str(iterations), "benchmark")])
    road = Road.from_net_file(NET)
    d = Driver(road, params, 4.2, 1.72, 17.88, np.random.default_rng(0), np.random.default_rng(1),
               route=("east",))
    dt = params.driver.dt
    ego = np.array([0.0, -1.825, 0.0, 17.88, 0.0])
    times = []
    for k in range(steps):
        other = Percept("other", np.array([150.0 - 17.88 * dt * k, 1.825, np.pi, 17.88]), 4.2, 1.72)
        t0 = time.perf_counter()
        d.step(k, ego, [other])
        times.append(time.perf_counter() - t0)
        ego = ego + np.array([17.88 * dt, 0, 0, 0, 0])
    return np.array(times[1:])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30)
    args = ap.parse_args()
    dt = resolve_params().driver.dt
    measure("1e9", 20, 5)  # warm-up: first-use costs of numpy and the network must not count
    print(f"{'case':38s} {'median ms':>10s} {'p90 ms':>8s} {'real-time factor':>17s}")
    for name, threshold, iters in (("routine step (no replan)", "1e9", 20),
                                   ("full replan, CEM 100 x 10", "1e-12", 10),
                                   ("full replan, CEM 100 x 20 (default)", "1e-12", 20)):
        t = measure(threshold, iters, args.steps)
        med, p90 = np.median(t), np.percentile(t, 90)
        print(f"{name:38s} {med * 1e3:10.1f} {p90 * 1e3:8.1f} {dt / med:17.2f}")


if __name__ == "__main__":
    main()
