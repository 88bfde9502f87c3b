"""Sweeps: the varied names, the scenario copies, a 2 x 2 grid whose values are read back from the
runs, and resume."""
import re
from pathlib import Path

import pandas as pd
import pytest

from aif_controller.errors import UserError
from aif_controller.experiments.sweep import ScenarioFiles, Varied, parse_vary
from aif_controller.model.params import describe_parameters
from conftest import read_csv, run_cli

MODEL = {name for name, _, _ in describe_parameters()}


def edit(path, pattern, replacement):
    text, n = re.subn(pattern, replacement, path.read_text(), count=1)
    assert n == 1, pattern
    path.write_text(text)


def test_parse_vary_forms():
    assert parse_vary("v_des=10,12", MODEL) == Varied("v_des", "model", ("10", "12"), key="v_des")
    v = parse_vary("aif.maneuver.trigger_ttc=4,5,6", MODEL)
    assert (v.kind, v.key, v.values, v.short) == ("aif", "aif.maneuver.trigger_ttc", ("4", "5", "6"),
                                                  "trigger_ttc")
    v = parse_vary("vType:car:jmIgnoreFoeProb=0,1", MODEL)
    assert (v.kind, v.target, v.key, v.short) == ("vtype", "car", "jmIgnoreFoeProb", "jmIgnoreFoeProb")
    v = parse_vary("vehicle:other:param:junctionModel.ignoreIDs=ego,x", MODEL)
    assert (v.kind, v.target, v.key) == ("vehicle_param", "other", "junctionModel.ignoreIDs")
    v = parse_vary("vehicle:other:departSpeed=10,12", MODEL)
    assert (v.kind, v.target, v.key) == ("vehicle_attr", "other", "departSpeed")
    for bad, fragment in (("v_des", "expected NAME=V1,V2"), ("v_des=1,,2", "expected NAME=V1,V2"),
                          ("v_des=1,1", "listed twice"), ("nosuch=1", "unknown name"),
                          ("aif.nosuch=1", "not a model parameter"), ("vType:car=1", "unknown name")):
        with pytest.raises(UserError, match=re.escape(fragment)):
            parse_vary(bad, MODEL)


def test_copies_modify_only_the_copy(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    route = cfg.with_name("noncompliant.rou.xml")
    before = route.read_bytes(), cfg.read_bytes()
    files = ScenarioFiles(cfg, "ego")
    assignment = [(parse_vary("vType:car:accel=2", MODEL), "2"),
                  (parse_vary("vehicle:other:param:foo=1", MODEL), "bar"),
                  (parse_vary("vehicle:ego:departSpeed=15", MODEL), "15"),
                  (parse_vary("aif.maneuver.lateral_offset=3", MODEL), "3"),
                  (parse_vary("aif.v_des=12", MODEL), "12"),
                  (parse_vary("v_des=1", MODEL), "1")]
    copy = files.write_copy(tmp_path / "point", assignment, "test -- header")
    assert (route.read_bytes(), cfg.read_bytes()) == before
    text = (tmp_path / "point" / "noncompliant.rou.xml").read_text()
    assert re.search(r'<vType id="car"[^>]* accel="2"', text)
    assert re.search(r'<vehicle id="ego"[^>]* departSpeed="15"', text)
    assert '<param key="foo" value="bar" />' in text
    assert '<param key="aif.maneuver.lateral_offset" value="3" />' in text
    assert '<param key="aif.v_des" value="12" />' in text
    cfg_text = copy.read_text()
    net = (cfg.parent / "../../sumo_nets/two_lane_road/two_lane_road.net.xml").resolve()
    assert f'<net-file value="{net}"' in cfg_text
    assert '<route-files value="noncompliant.rou.xml"' in cfg_text
    with pytest.raises(UserError, match='no <vType id="truck">'):
        files.write_copy(tmp_path / "p2", [(parse_vary("vType:truck:accel=1", MODEL), "1")], "h")
    compliant = ScenarioFiles(cfg.with_name("compliant.sumocfg"), "ego")
    with pytest.raises(UserError, match="no vehicle or vType declares aif.maneuver"):
        compliant.write_copy(tmp_path / "p3", [(parse_vary("aif.maneuver.duration=1", MODEL), "1")], "h")


def test_bad_value_is_one_error_line_before_any_run(tmp_path):
    cfg = Path(__file__).resolve().parents[1] / "scenarios/lateral_incursion/noncompliant.sumocfg"
    proc = run_cli("sweep", cfg, "--vary", "aif.maneuver.duration=1,-2", "--runs", "1",
                   "--out", tmp_path / "s", "--controller", "constant", "--no-progress")
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "duration" in proc.stderr
    assert not (tmp_path / "s" / "runs").exists()


def sweep(cfg, out, *vary, runs=1, controller="active_inference", extra=()):
    args = ["sweep", cfg, "--runs", runs, "--jobs", 2, "--out", out, "--controller", controller,
            "--no-progress", *extra]
    for v in vary:
        args += ["--vary", v]
    return run_cli(*args, timeout=300)


def test_two_by_two_sweep_reaches_sumo_and_the_model_and_resumes(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "compliant")
    edit(cfg, r'<end value="12"/>', '<end value="2"/>')  # ten planning steps are enough
    out = tmp_path / "sweep"
    vary = ("vehicle:other:departSpeed=12,17.88", "v_des=12,17.88")
    quick = ("--set", "surprise_threshold=1e-6")  # replan as soon as the speed is not the desired
    proc = sweep(cfg, out, *vary, extra=quick)
    assert proc.returncode == 0, proc.stderr
    rows = read_csv(out / "sweep.csv")
    assert [(r["vehicle:other:departSpeed"], r["v_des"]) for r in rows] == [
        ("12", "12"), ("12", "17.88"), ("17.88", "12"), ("17.88", "17.88")]
    assert all(r["outcome"] == "no_conflict" for r in rows)
    speeds = {}
    for r in rows:
        trace = read_csv(out / "runs" / r["scenario"] / r["variant"] / f"seed{r['seed']}" / "trace.csv")
        # SUMO inserted the other vehicle at the varied departSpeed ...
        assert float(trace[0]["other_speed"]) == pytest.approx(float(r["vehicle:other:departSpeed"]))
        speeds[(r["vehicle:other:departSpeed"], r["v_des"])] = float(trace[-1]["ego_speed"])
    # ... and the driver model slowed down towards the varied desired speed
    for dep in ("12", "17.88"):
        assert speeds[(dep, "12")] < speeds[(dep, "17.88")] - 1.0, speeds
    # the user's files are untouched: the copies carry the values
    assert 'departSpeed="12"' not in cfg.with_name("compliant.rou.xml").read_text()
    summary = pd.read_csv(out / "sweep_summary.csv")
    assert list(summary["runs"]) == [1, 1, 1, 1] and list(summary["collision_rate"]) == [0, 0, 0, 0]
    assert summary["mean_max_arousal"].notna().all() and "visited_happy" in summary
    assert (out / "sweep.png").stat().st_size > 1000

    # resume: nothing finished runs again; a lost run is redone
    finished = sorted(out.glob("runs/*/*/seed*/summary.csv"))
    assert len(finished) == 4
    stamps = {p: p.stat().st_mtime_ns for p in finished}
    finished[1].unlink()
    proc = sweep(cfg, out, *vary, extra=quick)
    assert proc.returncode == 0, proc.stderr
    assert all(p.stat().st_mtime_ns == stamps[p] for p in finished if p != finished[1])
    assert finished[1].is_file() and len(read_csv(out / "sweep.csv")) == 4
    # another grid in the same directory is refused
    proc = sweep(cfg, out, "v_des=12,15", extra=quick)
    assert proc.returncode == 2 and "resuming would mix" in proc.stderr


def test_maneuver_shorthand_reaches_the_cosimulation(tmp_path):
    cfg = Path(__file__).resolve().parents[1] / "scenarios/lateral_incursion/noncompliant.sumocfg"
    out = tmp_path / "s"
    proc = sweep(cfg, out, "aif.maneuver.lateral_offset=3,4.3", controller="constant")
    assert proc.returncode == 0, proc.stderr
    for r in read_csv(out / "sweep.csv"):
        trace = read_csv(out / "runs" / r["scenario"] / r["variant"] / "seed0" / "trace.csv")
        # before the cars meet the incursion is complete: its centre is offset from y = +1.825
        y = [float(t["other_y"]) for t in trace if 3.2 <= float(t["time"]) <= 3.4]
        assert y and y[0] == pytest.approx(1.825 - float(r["aif.maneuver.lateral_offset"]), abs=0.05)


def test_figure_lines_for_one_name_heat_maps_for_two(tmp_path):
    from aif_controller.experiments.sweep import plot_sweep

    one = pd.DataFrame({"v_des": [10.0, 12.0, 14.0], "runs": 2, "collision_rate": [0, 0.5, 1],
                        "mean_max_arousal": [0.1, 0.2, 0.3], "mean_min_valence": [-1, -2, -3]})
    assert plot_sweep(one, ["v_des"], tmp_path / "one.png").stat().st_size > 1000
    two = pd.DataFrame({"a": [1, 1, 2, 2], "b": ["x", "y", "x", "y"], "runs": 2,
                        "collision_rate": [0, 0.5, 1, 0.5], "mean_max_arousal": 0.2,
                        "mean_min_valence": [-1, -2, -3, float("nan")]})
    assert plot_sweep(two, ["a", "b"], tmp_path / "two.png").stat().st_size > 1000
    assert plot_sweep(two, ["a", "b", "runs"], tmp_path / "three.png") is None


# ------------------------------------------------------------------------- fidelity of the copies

def other_to_vtype(route):
    """The other vehicle's manoeuvre declared on a vType of its own, the vehicle keeping its own
    lateral_offset (which wins over the vType's)."""
    text = route.read_text()
    edit(route, r'(<route id="eastbound")',
         '<vType id="incurser" vClass="passenger" length="4.2" width="1.72" sigma="0" '
         'maxSpeed="17.88" speedFactor="1" speedDev="0">'
         '<param key="aif.maneuver" value="lateral_incursion"/>'
         '<param key="aif.maneuver.trigger_ttc" value="5.15"/>'
         '<param key="aif.maneuver.lateral_offset" value="1.0"/>'
         '<param key="aif.maneuver.duration" value="2.5"/></vType>\n\\1')
    edit(route, r'<vehicle id="other" type="car"', '<vehicle id="other" type="incurser"')
    for key in ("aif.maneuver", "aif.maneuver.trigger_ttc", "aif.maneuver.duration"):
        edit(route, rf'<param key="{re.escape(key)}" value="[^"]*"/>\s*(?=<!--|<param|</vehicle)', "")
    assert text != route.read_text()


def offsets(out):
    """{lateral_offset value: the other vehicle's lateral offset (m) once its incursion is over}."""
    found = {}
    for r in read_csv(out / "sweep.csv"):
        trace = read_csv(out / "runs" / r["scenario"] / r["variant"] / "seed0" / "trace.csv")
        y = [float(t["other_y"]) for t in trace if 3.2 <= float(t["time"]) <= 3.4]
        found[r["aif.maneuver.lateral_offset"]] = 1.825 - y[0]
    return found


def test_a_maneuver_key_on_the_vehicle_wins_over_its_vtype(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    other_to_vtype(cfg.with_name("noncompliant.rou.xml"))
    out = tmp_path / "s"
    proc = sweep(cfg, out, "aif.maneuver.lateral_offset=3,4.3", controller="constant")
    assert proc.returncode == 0, proc.stderr
    found = offsets(out)
    assert found["3"] == pytest.approx(3.0, abs=0.05) and found["4.3"] == pytest.approx(4.3, abs=0.05)


def test_a_vtype_attribute_the_vehicle_sets_itself_is_varied_on_the_vehicle(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    route = cfg.with_name("noncompliant.rou.xml")
    edit(route, r'(<vType id="car")', r'\1 color="red"')
    edit(route, r'(<vehicle id="other")', r'\1 color="blue"')
    files = ScenarioFiles(cfg, "ego")
    files.write_copy(tmp_path / "p", [(parse_vary("vType:car:color=green", MODEL), "green")], "h")
    text = (tmp_path / "p" / "noncompliant.rou.xml").read_text()
    assert re.search(r'<vType id="car"[^>]* color="green"', text)
    assert re.search(r'<vehicle id="other"[^>]* color="green"', text)
    assert not re.search(r'<vehicle id="ego"[^>]* color=', text)  # it takes the vType's


def test_distinct_values_give_distinct_grid_points(scenario_copy, tmp_path):
    from aif_controller.experiments.sweep import point_name

    assert point_name(["a"], ("a/b",)) != point_name(["a"], ("a_b",))
    # '+' and '=' cannot make two assignments one name
    assert point_name(["x", "y"], ("1+y=2", "3")) != point_name(["x", "y"], ("1", "2+y=3"))
    long = point_name(["v"], ("9" * 300,))
    assert long.startswith("p-") and len(long) == 18
    assert point_name(["v_des"], ("12.5",)) == "v_des=12.5"
    assert not point_name(["v"], ("..",)).startswith(".")
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    out = tmp_path / "s"
    proc = sweep(cfg, out, "vehicle:other:param:note=a/b,a_b," + "n" * 300, controller="constant")
    assert proc.returncode == 0, proc.stderr
    rows = read_csv(out / "sweep.csv")
    assert len({r["scenario"] for r in rows}) == 3
    index = {r["point"]: r["vehicle:other:param:note"] for r in read_csv(out / "points.csv")}
    assert sorted(index.values()) == sorted(["a/b", "a_b", "n" * 300])
    for r in rows:
        assert index[r["scenario"]] == r["vehicle:other:param:note"]
        copy = (out / "runs" / r["scenario"] / "noncompliant.rou.xml").read_text()
        assert f'<param key="note" value="{r["vehicle:other:param:note"]}" />' in copy


def test_copies_keep_relative_includes_working(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    route = cfg.with_name("noncompliant.rou.xml")
    text = route.read_text()
    start, end = text.index("    <!-- Other vehicle"), text.index("</routes>")
    (cfg.parent / "sub").mkdir()
    (cfg.parent / "sub" / "others.xml").write_text("<routes>\n" + text[start:end] + "</routes>\n")
    route.write_text(text[:start] + '    <include href="sub/others.xml"/>\n' + text[end:])
    out = tmp_path / "s"
    proc = sweep(cfg, out, "vehicle:ego:departSpeed=15,17", controller="constant")
    assert proc.returncode == 0, proc.stderr
    for r in read_csv(out / "sweep.csv"):
        trace = read_csv(out / "runs" / r["scenario"] / r["variant"] / "seed0" / "trace.csv")
        assert trace[0]["other_id"] == "other", "the included vehicle is missing"
        assert float(trace[0]["ego_speed"]) == pytest.approx(float(r["vehicle:ego:departSpeed"]))


@pytest.mark.parametrize("name", ["noncompliant.rou.xml.gz", "noncompliant", "noncompliant.sumocfg"])
def test_a_gzipped_route_file_or_one_named_like_the_variant_sweeps(scenario_copy, tmp_path, name):
    import gzip

    cfg = scenario_copy("lateral_incursion", "noncompliant")
    route = cfg.with_name("noncompliant.rou.xml")
    target = cfg.parent / "r" / name if name.endswith(".sumocfg") else cfg.with_name(name)
    target.parent.mkdir(exist_ok=True)
    data = route.read_bytes()
    target.write_bytes(gzip.compress(data) if name.endswith(".gz") else data)
    route.unlink()
    relative = target.relative_to(cfg.parent).as_posix()
    edit(cfg, r'<route-files value="noncompliant.rou.xml"/>', f'<route-files value="{relative}"/>')
    assert run_cli("run", cfg, "--out", tmp_path / "run", "--controller", "constant").returncode == 0
    out = tmp_path / "s"
    proc = sweep(cfg, out, "aif.maneuver.lateral_offset=3,4.3", controller="constant")
    assert proc.returncode == 0, proc.stderr
    found = offsets(out)
    assert found["3"] == pytest.approx(3.0, abs=0.05) and found["4.3"] == pytest.approx(4.3, abs=0.05)


def test_a_scenario_beyond_the_simulated_time_bound_is_refused_before_any_run(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "compliant")
    edit(cfg, r'<end value="12"/>', '<end value="3"/>')
    proc = sweep(cfg, tmp_path / "s", "vType:car:accel=2,3", controller="constant",
                 extra=("--max-sim-time", "2"))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(cfg) in lines[0] and "lasts 3 s" in lines[0], lines
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("vary, reason", [
    ("vehicle:other:departSpeed=17,abc", "departSpeed"),
    ("vType:car:accel=2,abc", "accel"),
    ("vehicle:other:departLane=0,7", "departLane"),
])
def test_a_value_sumo_refuses_is_exit_2_naming_the_grid_point_before_any_run(scenario_copy, tmp_path,
                                                                          vary, reason):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    edit(cfg, r'<end value="12"/>', '<end value="2"/>')
    proc = sweep(cfg, tmp_path / "s", vary, controller="constant")
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    bad = vary.split("=")[0] + "=" + vary.split(",")[-1]
    assert len(lines) == 1 and f"--vary grid point {bad}" in lines[0] and reason in lines[0], lines
    assert "SUMO refuses" in lines[0] and "aif-sweep-" not in lines[0], lines
    assert not (tmp_path / "s").exists()
