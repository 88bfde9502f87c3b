"""``aif-sumo reproduce --paper collision-avoidance``: the report's checks on small real batches
(SUMO's driver and the constant controller: seconds per run) and on synthetic measures."""
import json
import math

import pandas as pd
import pytest

from aif_controller import cli
from aif_controller.experiments.papers import collision_avoidance as ca

from conftest import read_csv, run_cli
from test_report import table_after


def first_table(text, heading):
    """The rows of the first table after ``heading`` (up to the first line that is no row)."""
    section = text.split(heading, 1)[1].lstrip("\n").split("\n\n")
    block = next(b for b in section if b.startswith("|"))
    return table_after("\n" + block + "\n", "\n")

CONDITIONS = ["lead_vehicle_braking/v10_thw0.5", "lead_vehicle_braking/v10_thw1.0",
              "lead_vehicle_braking/v10_thw2.0", "lateral_incursion/*", "right_turn_conflict/*"]


def _reproduce(out, controller, only, runs=1):
    args = ["reproduce", "--paper", "collision-avoidance", "--out", str(out), "--runs", str(runs),
            "--jobs", "2", "--controller", controller, "--no-progress"]
    for pattern in only:
        args += ["--only", pattern]
    assert cli.main(args) == 0
    return out


@pytest.fixture(scope="module")
def sumo_dir(tmp_path_factory):
    return _reproduce(tmp_path_factory.mktemp("ca_sumo"), "sumo", CONDITIONS)


def _findings(out):
    rows = first_table((out / "report.md").read_text(), "## The paper's findings")
    return {(r["scenario"], r["variant"], r["paper"]): r for r in rows}


def test_plan_is_the_papers_experiment():
    specs = ca.plan_experiment("/tmp/x", None, (), "active_inference", ())
    per = pd.Series([s.scenario for s in specs]).value_counts().to_dict()
    assert per == {"lead_vehicle_braking": 28 * 32, "lateral_incursion": 3 * 64,
                   "right_turn_conflict": 2 * 96}
    assert len(specs) == 1280 and len({s.run_id for s in specs}) == 1280
    assert len(ca.plan_experiment("/tmp/x", 2, ["right_turn_conflict/*"], "sumo", ())) == 4


def test_real_batch_report(sumo_dir):
    summary = pd.read_csv(sumo_dir / "summary.csv")
    assert len(summary) == 8 and (summary.outcome != "error").all()
    assert json.loads((sumo_dir / "batch.json").read_text())["paper"] == "collision-avoidance"
    found = _findings(sumo_dir)
    assert len(found) == len(ca.ca_checks())
    # the response time, recomputed here from the run directories: SUMO's driver brakes (below
    # -1 m/s^2) at its first step after the lead's onset at 0.8 s
    rts = []
    for gap in ("0.5", "1.0"):
        trace = read_csv(sumo_dir / "runs" / "lead_vehicle_braking" / f"v10_thw{gap}" / "seed0" / "trace.csv")
        t = next(float(r["time"]) for r in trace if float(r["time"]) > 0.8 + 1e-9
                 and r["ego_accel"] and float(r["ego_accel"]) < -1.0)
        rts.append(t - 0.8)
    row = found[("lead_vehicle_braking", "gaps 0.5–1.5 s", "response time is about 1 s over time gaps 0.5–1.5 s")]
    med = sum(rts) / 2
    assert row["measured"] == f"median {med:.2f} s (n=2 of 2)"
    assert row["holds"] == ("yes" if abs(med - 1.0) <= ca.RT_TOLERANCE else "**no**")
    # SUMO's driver has no steering angle: the swerve checks cannot be made, never pass
    steep = found[("lateral_incursion", "steep", "steep incursions draw swerves to the left (towards the opposite lane)")]
    assert steep["holds"] == "n/a"
    rate = found[("lateral_incursion", "medium", "collision rate")]
    n_coll = int(((summary.scenario == "lateral_incursion") & (summary.variant == "medium")
                  & (summary.outcome == "collision")).sum())
    assert rate["measured"] == f"{100 * n_coll:.0f} % ({n_coll} of 1)"
    text = (sumo_dir / "report.md").read_text()
    assert "## Emotions" in text and "(the controller does not compute it)" in text
    # every table names the shipped non-compliant incursion as the report's findings do
    outcomes = first_table(text, "## Outcomes")
    assert {r["variant"] for r in outcomes if r["scenario"] == "lateral_incursion"} == {
        "shallow", "medium", "steep"}
    assert (sumo_dir / "figures" / "lead_vehicle_braking_by_time_gap.png").stat().st_size > 5000
    assert (sumo_dir / "figures" / "right_turn_conflict_trajectories.png").is_file()


def test_constant_baseline_collides_at_every_gap(tmp_path):
    out = _reproduce(tmp_path, "constant", CONDITIONS[:3])
    row = _findings(out)[("lead_vehicle_braking", "all", "collisions happen only at the 0.5 s time gap")]
    assert row["measured"] == "0.5 s: 1/1, 1 s: 1/1, 2 s: 1/1" and row["holds"] == "**no**"
    rt = _findings(out)[("lead_vehicle_braking", "gaps 0.5–1.5 s",
                         "response time is about 1 s over time gaps 0.5–1.5 s")]
    assert rt["measured"] == "no brake response in 2 runs" and rt["holds"] == "**no**"
    # a directory of this paper is not resumed as the emotion paper's, nor the other way round
    proc = run_cli("reproduce", "--out", out, "--runs", "2", "--controller", "constant",
                   "--no-predictions")
    assert proc.returncode == 2 and "holds the runs of reproduce --paper collision-avoidance" in proc.stderr


def test_bad_options_exit_2(tmp_path):
    proc = run_cli("reproduce", "--paper", "collision-avoidance", "--out", tmp_path / "a",
                   "--only", "nowhere/*")
    assert proc.returncode == 2 and "--only nowhere/*: matches none" in proc.stderr
    proc = run_cli("reproduce", "--out", tmp_path / "b", "--only", "lateral_incursion/*")
    assert proc.returncode == 2 and "--only selects conditions of --paper collision-avoidance" in proc.stderr
    proc = run_cli("reproduce", "--paper", "collision-avoidance", "--out", tmp_path / "c",
                   "--runs", "0")
    assert proc.returncode == 2 and "--runs 0" in proc.stderr


def _runs(rows):
    """Synthetic run measures with every column the checks read."""
    base = {"scenario": "lateral_incursion", "label": "steep", "variant": "noncompliant",
            "collided": False, "brake_rt": math.nan, "steer_rt": math.nan, "brake_time": math.nan,
            "response_rt": math.nan, "steer_dir": "", "steer_known": True, "thw": math.nan,
            "speed": math.nan, "inv_ttc_at_brake": math.nan, "max_decel": math.nan,
            "outcome": "avoided"}
    return pd.DataFrame([{**base, **r} for r in rows])


def _verdict(m, variant, statement):
    return {(f.variant, f.statement): f.holds for f in ca.ca_findings(m)}[(variant, statement)]


def test_checks_cut_both_ways():
    lvb = dict(scenario="lead_vehicle_braking", label="x", variant="x")
    rt = "response time is about 1 s over time gaps 0.5–1.5 s"
    assert _verdict(_runs([dict(lvb, thw=0.5, brake_rt=1.1), dict(lvb, thw=1.5, brake_rt=0.9)]),
                    "gaps 0.5–1.5 s", rt) is True
    assert _verdict(_runs([dict(lvb, thw=0.5, brake_rt=1.6), dict(lvb, thw=3.0, brake_rt=1.0)]),
                    "gaps 0.5–1.5 s", rt) is False
    only = "collisions happen only at the 0.5 s time gap"
    assert _verdict(_runs([dict(lvb, thw=0.5, collided=True), dict(lvb, thw=1.0)]), "all", only) is True
    assert _verdict(_runs([dict(lvb, thw=0.5, collided=True), dict(lvb, thw=1.0, collided=True)]),
                    "all", only) is False
    left = "steep incursions draw swerves to the left (towards the opposite lane)"
    assert _verdict(_runs([{"steer_dir": "left"}, {"steer_dir": "left"}, {"steer_dir": "right"}]),
                    "steep", left) is True
    assert _verdict(_runs([{"steer_dir": "right"}, {"steer_dir": ""}]), "steep", left) is False
    medium = [{"label": "medium", "collided": i < 8} for i in range(10)]
    assert _verdict(_runs(medium), "medium", "collision rate") is True  # 80 % vs 82.3 %
    assert _verdict(_runs(medium[2:]), "medium", "collision rate") is True  # 75 %
    assert _verdict(_runs([{"label": "medium", "collided": i < 5} for i in range(10)]),
                    "medium", "collision rate") is False  # 50 %
    earlier = "steering comes earlier from steep to shallow"
    order = [{"label": "shallow", "steer_rt": 2.0}, {"label": "medium", "steer_rt": 2.5},
             {"label": "steep", "steer_rt": 3.0}]
    assert _verdict(_runs(order), "all", earlier) is True
    assert _verdict(_runs([dict(o, steer_rt=5 - o["steer_rt"]) for o in order]),
                    "all", earlier) is False


# ------------------------------------------------------------ against the published model's runs

DEPOSIT_CONDITIONS = ["lead_vehicle_braking/v15_thw1.5", "lead_vehicle_braking/v25_thw1.0"]


@pytest.fixture(scope="module")
def driver_dir(tmp_path_factory):
    """Two lead-braking conditions, two seeds each, driven by the active inference driver."""
    return _reproduce(tmp_path_factory.mktemp("ca_driver"), "active_inference", DEPOSIT_CONDITIONS,
                      runs=2)


def _plain_strategy(rows):
    """The strategy of one trace (rows of trace.csv), by its own route: the docs' definitions in
    plain Python, the lane frame rotated by hand and the footprint's four corners."""
    num = lambda r, c: float(r[c]) if r[c] != "" else math.nan  # noqa: E731
    if any(r["collision"] not in ("", "0", "0.0") for r in rows):
        return "collision"
    x0, y0, h0 = num(rows[0], "ego_x"), num(rows[0], "ego_y"), num(rows[0], "ego_heading")
    def frame(x, y):  # noqa: E306
        dx, dy = x - x0, y - y0
        return dx * math.cos(h0) + dy * math.sin(h0), dy * math.cos(h0) - dx * math.sin(h0)
    onset = next(float(a["time"]) for a, b in zip(rows, rows[1:])
                 if abs(num(b, "other_speed") - num(rows[0], "other_speed")) > 1e-6)
    off_road = crossed = passed = braked = steered = False
    for r in rows:
        x, y, h = num(r, "ego_x"), num(r, "ego_y"), num(r, "ego_heading")
        for sl, sw in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            cx = x + sl * 2.1 * math.cos(h) - sw * 0.86 * math.sin(h)
            cy = y + sl * 2.1 * math.sin(h) + sw * 0.86 * math.cos(h)
            if not -1.825 <= frame(cx, cy)[1] <= 5.475:
                off_road = True
            if not -1.825 <= frame(cx, cy)[1] <= 1.825:
                steered = True  # a corner beyond its lane's edge: it left its lane
        along, lateral = frame(x, y)
        crossed = crossed or lateral > 1.825
        if crossed and r["other_x"] != "" and along > frame(num(r, "other_x"), num(r, "other_y"))[0]:
            passed = True
        if float(r["time"]) > onset + 1e-9 and r["ego_accel"] != "":
            braked = braked or float(r["ego_accel"]) < -1.0
    if off_road:
        return "left the road"
    if passed:
        return "lane change"
    if braked:
        return "brake + steer" if steered or crossed else "brake only"
    return "steer only" if steered or crossed else "neither"


def _plain_brake_rt(rows):
    onset = next(float(a["time"]) for a, b in zip(rows, rows[1:])
                 if abs(float(b["other_speed"]) - float(rows[0]["other_speed"])) > 1e-6)
    return next((float(r["time"]) - onset for r in rows if float(r["time"]) > onset + 1e-9
                 and r["ego_accel"] != "" and float(r["ego_accel"]) < -1.0), math.nan)


def _plain_label_changes(rows):
    labels = [r["emotion"] for r in rows if r["emotion"] != ""]
    return sum(a != b for a, b in zip(labels, labels[1:]))


@pytest.mark.slow
def test_comparison_with_the_deposit_on_a_real_batch(driver_dir):
    text = (driver_dir / "report.md").read_text()
    assert "## The paper's findings" in text and "## Against the published model's own runs" in text
    rows = {(r["v0 (m/s)"], r["gap (s)"]): r for r in first_table(text, "### Lead-vehicle braking")}
    assert set(rows) == {("15", "1.5"), ("25", "1")}
    for (speed, gap), row in rows.items():
        cond = f"v{speed}_thw{float(gap):.1f}"
        traces = [read_csv(driver_dir / "runs" / "lead_vehicle_braking" / cond / f"seed{s}" / "trace.csv")
                  for s in (0, 1)]
        kinds = [_plain_strategy(tr) for tr in traces]
        deposit = ca.ca_deposit.LEAD_BRAKING[(float(speed), float(gap))]
        assert row["runs"] == "2"
        for name in ("collision", "left the road", "lane change", "brake only", "brake + steer"):
            ours = kinds.count(name) / 2
            dep, cell = row[name].split(" / ")
            assert float(cell.split()[0]) == pytest.approx(ours, abs=0.005), (cond, name, kinds)
            lo, hi = deposit[name]
            holds = (ours <= ca.ROAD_DEPARTURE_LIMIT if name == "left the road"
                     else lo - ca.RATE_TOLERANCE <= ours <= hi + ca.RATE_TOLERANCE)
            assert cell.endswith("**no**") != holds, (cond, name, row[name])
        assert float(row["other (ours)"]) == pytest.approx(
            sum(k in ("steer only", "neither") for k in kinds) / 2, abs=0.005)
        rts = [rt for rt in map(_plain_brake_rt, traces) if not math.isnan(rt)]
        cell = row["brake response (s)"]
        if (float(speed), float(gap)) in ca.ca_deposit.BRAKE_RESPONSE:
            dep = ca.ca_deposit.BRAKE_RESPONSE[(float(speed), float(gap))]
            assert cell.startswith(f"{dep:g} / ")
            med = sorted(rts)[len(rts) // 2] if len(rts) % 2 else sum(rts) / 2 if rts else math.nan
            if rts:
                assert float(cell.split(" / ")[1].split()[0]) == pytest.approx(med, abs=0.005)
                assert cell.endswith("**no**") == (abs(med - dep) > ca.DEPOSIT_RT_TOLERANCE)
            else:
                assert cell.startswith(f"{dep:g} / none") and cell.endswith("**no**")
        else:
            assert cell.startswith("– / ")  # the deposit gives none at this gap
    # one condition of the two has a deposit brake response: the count line says of how many
    line = next(ln for ln in text.splitlines() if ln.startswith("- brake response (s): "))
    assert line.endswith("of 1 conditions within ± 0.4 s")
    # the label's stability, per run, from the traces: the 1.5 s gap's two runs
    emotions = {r["runs"]: r for r in first_table(text, "## Emotions")}
    changes = [_plain_label_changes(read_csv(driver_dir / "runs" / "lead_vehicle_braking" / "v15_thw1.5"
                                             / f"seed{s}" / "trace.csv")) for s in (0, 1)]
    row = emotions["time gap 1.5 s"]
    assert float(row["label changes"]) == pytest.approx(sum(changes) / 2, abs=0.05)
    assert row["≤ 2 changes"] == f"{100 * sum(c <= 2 for c in changes) / 2:.0f} %"
