"""Co-simulation pieces that need no SUMO: manoeuvre geometry, coordinate conversion, CSV output."""
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from aif_controller.cosim.maneuvers import (ManeuverSpec, ScriptedManeuver, incursion_state,
                                            longitudinal_ttc, parse_maneuver, profile)
from aif_controller.cosim.outputs import (SUMMARY_COLUMNS, TRACE_COLUMNS, format_value,
                                          write_csv_atomic)
from aif_controller.cosim.sumo import centre_to_front, front_to_centre
from aif_controller.errors import UserError

OUTPUTS_DOC = Path(__file__).resolve().parents[1] / "docs" / "outputs.md"


# -- manoeuvres --------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["sigmoid", "linear"])
def test_profiles_run_from_zero_to_one_monotonically(kind):
    u = np.linspace(-0.5, 1.5, 2001)
    s, ds = profile(u, kind, 10.0)
    assert s[0] == 0.0 and s[-1] == 1.0
    assert np.all(np.diff(s) >= -1e-15)
    assert np.all(ds >= 0)
    inner = (u > 0.01) & (u < 0.99)
    num = np.gradient(s, u)
    assert np.allclose(num[inner], ds[inner], atol=1e-2)
    if kind == "sigmoid":  # steepest half-way, gentle at both ends
        assert np.argmax(ds) == np.argmin(np.abs(u - 0.5))
        assert ds[np.argmin(np.abs(u - 0.02))] < 0.2 * ds.max()


def test_incursion_keeps_longitudinal_speed_and_reaches_offset():
    spec = ManeuverSpec(lateral_offset=4.15, duration=2.5)
    start = (200.0, 1.825, math.pi, 17.88)  # westbound
    tau = np.linspace(0, 4, 4001)
    x, y, theta, v = incursion_state(spec, start, tau)
    assert np.allclose(x, 200.0 - 17.88 * tau)  # trigger speed along the trigger heading
    assert y[0] == pytest.approx(1.825) and np.allclose(y[tau >= 2.5], 1.825 - 4.15)  # + = own left
    vx, vy = np.gradient(x, tau), np.gradient(y, tau)
    inner = (np.abs(tau - 0.0) > 0.01) & (np.abs(tau - 2.5) > 0.01) & (tau < 3.99)
    assert np.allclose(np.cos(theta[inner]), (vx / np.hypot(vx, vy))[inner], atol=2e-3)
    assert np.allclose(np.sin(theta[inner]), (vy / np.hypot(vx, vy))[inner], atol=2e-3)
    assert np.all(v >= 17.88 - 1e-12) and v.max() > 17.88 + 0.3
    assert v[-1] == pytest.approx(17.88)


def test_ttc_head_on_and_not_closing():
    ego = np.array([0.0, -1.825, 0.0, 17.88])
    other = np.array([200.0, 1.825, math.pi, 17.88])
    assert longitudinal_ttc(other, 4.2, ego, 4.2) == pytest.approx(195.8 / 35.76)
    assert longitudinal_ttc(np.array([200.0, 1.825, 0.0, 17.88]), 4.2, ego, 4.2) == math.inf
    m = ScriptedManeuver("other", ManeuverSpec(trigger_ttc=5.15))
    assert not m.check_trigger(0.0, other, 4.2, ego, 4.2)
    closer = other - np.array([12.0, 0, 0, 0])
    assert m.check_trigger(0.3, closer, 4.2, ego, 4.2) and m.active and m.trigger_time == 0.3
    assert m.state_at(0.3) == pytest.approx(tuple(closer))


def test_parse_maneuver_and_its_errors():
    assert parse_maneuver({"aif.v_des": "3"}, "r.rou.xml") is None
    spec = parse_maneuver({"aif.maneuver": "lateral_incursion", "aif.maneuver.duration": "1.5",
                           "aif.maneuver.profile": "linear", "aif.maneuver.lateral_offset": "-2"},
                          "r.rou.xml: vehicle 'x'")
    assert spec == ManeuverSpec(duration=1.5, profile="linear", lateral_offset=-2.0)
    bad = [({"aif.maneuver": "u_turn"}, "unknown manoeuvre 'u_turn'"),
           ({"aif.maneuver": "lateral_incursion", "aif.maneuver.speed": "3"},
            "unknown manoeuvre parameter 'aif.maneuver.speed'"),
           ({"aif.maneuver": "lateral_incursion", "aif.maneuver.duration": "-1"}, "in (0, 60]"),
           ({"aif.maneuver": "lateral_incursion", "aif.maneuver.trigger_ttc": "soon"}, "in (0, 60]"),
           ({"aif.maneuver": "lateral_incursion", "aif.maneuver.profile": "cubic"}, "sigmoid, linear")]
    for params, message in bad:
        with pytest.raises(UserError, match=re.escape(message)) as err:
            parse_maneuver(params, "r.rou.xml: vehicle 'x'")
        assert str(err.value).startswith("r.rou.xml: vehicle 'x'")


# -- coordinates -------------------------------------------------------------------------------
def test_front_bumper_and_navigational_angle_conversion():
    x, y, theta = front_to_centre(102.1, -1.825, 90.0, 4.2)  # eastbound
    assert (x, y, theta) == pytest.approx((100.0, -1.825, 0.0))
    x, y, theta = front_to_centre(0.0, 10.0, 0.0, 4.0)  # northbound: math heading pi/2
    assert (x, y, theta) == pytest.approx((0.0, 8.0, math.pi / 2))
    x, y, theta = front_to_centre(0.0, 0.0, 270.0, 4.0)  # westbound
    assert (x, y) == pytest.approx((2.0, 0.0)) and abs(abs(theta) - math.pi) < 1e-12
    rng = np.random.default_rng(1)
    for _ in range(100):
        cx, cy, th, length = rng.uniform(-100, 100), rng.uniform(-100, 100), rng.uniform(-3, 3), 4.2
        fx, fy, angle = centre_to_front(cx, cy, th, length)
        assert 0.0 <= angle < 360.0
        bx, by, bth = front_to_centre(fx, fy, angle, length)
        assert (bx, by) == pytest.approx((cx, cy)) and math.cos(bth - th) == pytest.approx(1.0)


# -- outputs -----------------------------------------------------------------------------------
def documented_columns(heading: str) -> list[str]:
    text = OUTPUTS_DOC.read_text()
    block = text.split(heading, 1)[1].split("\n\n`", 1)[1].split("`", 1)[0]
    return [c.strip() for c in block.replace("\n", " ").split(",")]


def test_columns_are_the_documented_order():
    assert list(TRACE_COLUMNS) == documented_columns("Trace columns, at least")
    assert list(SUMMARY_COLUMNS) == documented_columns("Summary columns, at least")


def test_columns_contract():
    from aif_controller.cosim.outputs import DRIVER_COLUMNS, RUNNER_COLUMNS
    from aif_controller.model.driver import StepValues

    # every model quantity has a column, and each planner / emotion column of the contract is
    # one the driver fills (else it would stay empty in every run)
    fields = [f for f in StepValues.__dataclass_fields__]
    assert [name for name, _ in DRIVER_COLUMNS] == fields
    driver = {column for _, column in DRIVER_COLUMNS}
    planner = [c for c in TRACE_COLUMNS if c not in RUNNER_COLUMNS and c != "other_id"]
    assert planner and set(planner) <= driver, set(planner) - driver
    assert len(set(TRACE_COLUMNS)) == len(TRACE_COLUMNS)


def test_format_value_is_fixed_and_leaves_missing_empty():
    assert format_value(0.1 + 0.2) == "0.3"
    assert format_value(1 / 3) == "0.3333333333"
    assert format_value(-0.0) == "0"
    assert format_value(float("nan")) == "" and format_value(None) == ""
    assert format_value(True) == "1" and format_value(np.bool_(False)) == "0"
    assert format_value(np.float32(2.5)) == "2.5" and format_value(np.int64(7)) == "7"
    assert format_value(pd.NA) == ""


def test_write_csv_atomic_rows_and_frames(tmp_path):
    out = tmp_path / "sub" / "t.csv"
    write_csv_atomic(out, [{"a": 1, "b": 0.5}, {"a": 2, "c": "x,y"}], ["a", "b", "c"])
    assert out.read_text() == 'a,b,c\n1,0.5,\n2,,"x,y"\n'
    write_csv_atomic(out, pd.DataFrame({"a": [1.0, math.nan], "z": ["p", "q"]}))
    assert out.read_text() == "a,z\n1,p\n,q\n"
    assert sorted(p.name for p in out.parent.iterdir()) == ["t.csv"]  # no temporary left behind


def test_write_csv_atomic_keeps_old_file_when_writing_fails(tmp_path):
    out = tmp_path / "t.csv"
    out.write_text("old\n")

    class Boom(dict):
        def get(self, key, default=None):
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        write_csv_atomic(out, [Boom(a=1)], ["a"])
    assert out.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["t.csv"]
