"""Population benchmark: many active inference drivers among SUMO's traffic in one simulation
(``docs/api.md``; ``docs/roads.md``, Populations).

On the roads benchmark's nets (``benchmarks/roads.py``: its ``grid`` and its OpenStreetMap
imports), with its SUMO traffic from ``randomTrips.py``, N vehicles of the vType ``aif_car``
depart one after another, ``--spacing`` s apart, on random routes that do not turn back, and
every one of them is driven by the model through the public step listener,
``ActiveInferenceDriver(vtype="aif_car")``, in this process with libsumo. Per net and count it
prints:

- collisions of a model driver (its ground-truth footprint check), split into model-model (the
  other vehicle is a model driver too) and model-SUMO, and the drives SUMO recorded a collision
  of that the footprints did not see;
- arrivals: the model drivers that reached their route's end, of those driven;
- the real-time factor: simulated seconds over wall seconds of the whole loop (SUMO, every
  driver and their outputs), after the kernels are compiled;
- planning time per driver step: the wall time spent in the listener over the number of
  planning steps of all drivers (ms), and SUMO's own share of the loop.

The drivers plan one after another in this process: there is no parallel planning yet, so the
figures are what the cost per driver gives serially.

    python benchmarks/population.py [--nets grid] [--counts 5,10,20,40] [--duration 60]
                                    [--warmup 20] [--spacing 1.0] [--seed 0] [--out DIR]
"""
from __future__ import annotations

import argparse
import csv
import importlib.util
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _roads():
    """benchmarks/roads.py as a module (the nets, the traffic and the routes it builds)."""
    spec = importlib.util.spec_from_file_location("roads_benchmark", REPO / "benchmarks" / "roads.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


roads = _roads()
VTYPE = "aif_car"
#: model drivers' trips drawn per needed one: those that turn back are dropped
TRIPS_PER_DRIVER = 3


def prepare(net_name: str, net: Path, n: int, args, run_dir: Path) -> Path:
    """Traffic, ``n`` model drivers and the sumocfg of one run; the sumocfg's path."""
    run_dir.mkdir(parents=True, exist_ok=True)
    end = args.warmup + args.duration
    roads.random_trips(net, run_dir / "traffic.rou.xml", args.seed, 0.0, end,
                       roads.traffic_period(net_name, net, None), "t", 50.0,
                       net_name in roads.FRINGE_ONLY)
    drawn = run_dir / "aif_routes.rou.xml"
    roads.random_trips(net, drawn, 1000 + args.seed, 0.0, float(TRIPS_PER_DRIVER * n), 1.0, "aif",
                       roads.EGO_MIN_DISTANCE[net_name])
    sumo_net = roads.route_net(net)
    routes = [r.get("edges", "").split() for r in ET.parse(drawn).getroot().iter("route")]
    routes = [r for r in routes if len(r) >= 2 and not roads.turns_back(sumo_net, r)]
    if len(routes) < n:
        raise SystemExit(f"population.py: {len(routes)} routes for {n} drivers on {net_name}")
    vehicles = "\n".join(
        f'  <vehicle id="aif{k}" type="{VTYPE}" depart="{args.warmup + k * args.spacing:g}" '
        f'departLane="best" departSpeed="max">\n    <route edges="{" ".join(r)}"/>\n  </vehicle>'
        for k, r in enumerate(routes[:n]))
    (run_dir / "aif.rou.xml").write_text(
        f'<routes>\n  <vType id="{VTYPE}" vClass="passenger" length="{roads.EGO_LENGTH}" '
        f'width="{roads.EGO_WIDTH}"/>\n{vehicles}\n</routes>\n')
    return roads.write_sumocfg(run_dir / "run.sumocfg", net, ("traffic.rou.xml", "aif.rou.xml"),
                               end, '<no-warnings value="true"/>')


def one_run(net_name: str, net: Path, n: int, args) -> dict:
    import libsumo
    import sumolib

    from aif_controller import ActiveInferenceDriver

    run_dir = args.out / net_name / f"n{n}"
    cfg = prepare(net_name, net, n, args, run_dir)
    libsumo.start([sumolib.checkBinary("sumo"), "-c", str(cfg), "--seed", str(args.seed)])
    driver = ActiveInferenceDriver(vtype=VTYPE, out_dir=run_dir / "drivers")
    in_listener = 0.0
    step = driver.step

    def timed(t=0):
        nonlocal in_listener
        t0 = time.perf_counter()
        try:
            return step(t)
        finally:
            in_listener += time.perf_counter() - t0

    driver.step = timed
    libsumo.addStepListener(driver)
    end = args.warmup + args.duration
    wall0 = time.perf_counter()
    t0 = None
    try:
        while libsumo.simulation.getTime() < end - 1e-9:
            libsumo.simulationStep()
            if t0 is None and libsumo.simulation.getTime() >= args.warmup - 1e-9:
                # the clock starts as the first driver departs (the kernels compiled before)
                t0, wall0, in_listener = libsumo.simulation.getTime(), time.perf_counter(), 0.0
        results = driver.finish()
    finally:
        libsumo.close()
    wall = time.perf_counter() - wall0
    sim = end - (t0 if t0 is not None else end)
    model = set(results)
    rows = [r.summary for r in results.values()]
    steps = sum(int(r["n_steps"]) for r in rows)
    hit = [r for r in rows if r["outcome"] == "collision"]
    return {"net": net_name, "drivers": n, "driven": len(rows),
            "model-model collisions": sum(str(r["collision_with"]) in model for r in hit),
            "model-SUMO collisions": sum(str(r["collision_with"]) not in model for r in hit),
            "SUMO collisions unseen": sum(int(r["sumo_ego_collisions_unseen"] or 0) for r in rows),
            "arrived": f"{sum(bool(r['arrived']) for r in rows)}/{len(rows)}",
            "real-time factor": f"{sim / wall:.2f}" if wall > 0 else "",
            "planning ms / driver step": f"{1e3 * in_listener / steps:.1f}" if steps else "",
            "SUMO share of the loop": f"{max(wall - in_listener, 0.0) / wall:.2f}" if wall > 0 else ""}


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nets", default="grid", help=f"comma list of {', '.join(roads.NETS)}")
    ap.add_argument("--counts", default="5,10,20,40", help="comma list of model-driver counts")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated s after the warm-up")
    ap.add_argument("--warmup", type=float, default=20.0, help="s of SUMO traffic before the first driver")
    ap.add_argument("--spacing", type=float, default=1.0, help="s between the drivers' departures")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("population_out"))
    args = ap.parse_args(argv)
    args.nets = [s for s in args.nets.split(",") if s]
    args.counts = [int(s) for s in args.counts.split(",") if s]
    unknown = [n for n in args.nets if n not in roads.NETS]
    if unknown or not args.counts or min(args.counts) < 1:
        ap.error(f"--nets from {', '.join(roads.NETS)}; --counts positive integers")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in args.nets:
        net = roads.build_net(name, args.out)
        for n in args.counts:
            # libsumo runs one simulation per process: each count in a process of its own
            extra = sys.argv[1:] if argv is None else list(argv)
            proc = subprocess.run([sys.executable, __file__, "--one", name, str(net), str(n)]
                                  + extra, capture_output=True, text=True)
            if proc.returncode != 0:
                print(f"{name} n={n}: failed: {proc.stderr.strip().splitlines()[-1:]}")
                continue
            rows.append(eval_row(proc.stdout))
            print(" | ".join(f"{k} {v}" for k, v in rows[-1].items()), flush=True)
    if rows:
        with (args.out / "population.csv").open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        cols = list(rows[0])
        table = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        table += ["| " + " | ".join(str(r[c]) for c in cols) + " |" for r in rows]
        (args.out / "population.md").write_text("\n".join(table) + "\n")
        print("\n".join(table))
    return 0


def eval_row(stdout: str) -> dict:
    """The one result line a ``--one`` process prints: tab-separated key=value pairs."""
    line = [ln for ln in stdout.splitlines() if ln.startswith("RESULT\t")][-1]
    return dict(kv.split("=", 1) for kv in line.split("\t")[1:])


if __name__ == "__main__":
    if len(sys.argv) > 4 and sys.argv[1] == "--one":
        name, net, n = sys.argv[2], Path(sys.argv[3]), int(sys.argv[4])
        row = one_run(name, net, n, parse_args(sys.argv[5:]))
        print("RESULT\t" + "\t".join(f"{k}={v}" for k, v in row.items()))
        raise SystemExit(0)
    raise SystemExit(main())
