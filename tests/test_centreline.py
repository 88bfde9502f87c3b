"""The drivable centreline (docs/model.md, The drivable centreline): a lane polyline's corners
rounded by arcs within the lane, checked by geometry alone, and a driver that takes a kinked lane
as a human does."""
from __future__ import annotations

import csv
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from aif_controller.cli import main
from aif_controller.model.centreline import lane_offset, smooth

sumo = pytest.importorskip("sumo")


def polyline(turns_deg, spacing, start=(0.0, 0.0), heading=0.0):
    pts, h = [np.array(start, float)], heading
    for t, s in zip([0.0, *turns_deg], spacing):
        h += math.radians(t)
        pts.append(pts[-1] + s * np.array([math.cos(h), math.sin(h)]))
    return np.array(pts)


def distance_to_polyline(p, shape):
    best = math.inf
    for a, b in zip(shape[:-1], shape[1:]):
        d = b - a
        t = min(max(float(np.dot(p - a, d) / np.dot(d, d)), 0.0), 1.0)
        best = min(best, float(np.hypot(*(p - a - t * d))))
    return best


def chord_headings(points):
    d = points[1:] - points[:-1]
    return np.arctan2(d[:, 1], d[:, 0]), np.hypot(d[:, 0], d[:, 1])


def random_polylines(n=60):
    rng = np.random.default_rng(7)
    for _ in range(n):
        k = int(rng.integers(2, 9))
        turns = rng.uniform(-60, 60, k - 1) * rng.choice([0.0, 1.0], k - 1, p=[0.15, 0.85])
        yield polyline(turns, rng.uniform(1.0, 150.0, k), tuple(rng.uniform(-500, 500, 2)),
                       rng.uniform(-math.pi, math.pi)), float(rng.uniform(0.0, 1.2))


def test_the_ends_and_their_headings_stay_where_sumo_puts_them():
    for shape, offset in random_polylines():
        points, kappa = smooth(shape, offset)
        assert np.allclose(points[0], shape[0]) and np.allclose(points[-1], shape[-1])
        h, _ = chord_headings(points)
        h0, _ = chord_headings(shape)
        # a straight or the first chord of an arc tangent to the first segment
        start = h[0] - 0.5 * kappa[0] * np.hypot(*(points[1] - points[0]))
        end = h[-1] + 0.5 * kappa[-1] * np.hypot(*(points[-1] - points[-2]))
        assert abs(math.remainder(start - h0[0], math.tau)) < 1e-3
        assert abs(math.remainder(end - h0[-1], math.tau)) < 1e-3


def test_the_path_stays_within_the_offset_of_the_polyline():
    for shape, offset in random_polylines():
        points, _ = smooth(shape, offset)
        far = max(distance_to_polyline(p, shape) for p in points)
        assert far <= offset + 1e-6, (far, offset)


def test_the_heading_is_continuous_and_the_curvature_is_the_arcs():
    for shape, offset in random_polylines():
        points, kappa = smooth(shape, offset)
        h, length = chord_headings(points)
        start, end = h - 0.5 * kappa * length, h + 0.5 * kappa * length
        jumps = np.abs(np.remainder(start[1:] - end[:-1] + math.pi, math.tau) - math.pi)
        # a vertex left as it is (a turn back on itself) is the only jump
        turns = np.abs(np.remainder(np.diff(chord_headings(shape)[0]) + math.pi, math.tau) - math.pi)
        if turns.max(initial=0.0) < math.pi - 1e-6 and offset > 0.0:
            assert jumps.max(initial=0.0) < 1e-3, jumps.max()
        # three consecutive points on one arc lie on a circle of radius R, and a chord's
        # curvature is its turn over its length, 2 asin(L / 2R) / L
        for i in range(len(kappa) - 1):
            if kappa[i] != 0.0 and kappa[i + 1] == kappa[i]:
                a, b, c = points[i], points[i + 1], points[i + 2]
                area2 = abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
                r = (np.hypot(*(b - a)) * np.hypot(*(c - b)) * np.hypot(*(c - a))) / (2.0 * area2)
                chord = np.hypot(*(b - a))
                assert abs(kappa[i]) == pytest.approx(2.0 * math.asin(chord / (2.0 * r)) / chord,
                                                      rel=1e-6)
                assert np.sign(kappa[i]) == np.sign((b[0] - a[0]) * (c[1] - a[1])
                                                    - (b[1] - a[1]) * (c[0] - a[0]))


def test_a_lone_corner_is_rounded_as_wide_as_the_offset_allows():
    # a 14 deg corner between 100 m segments, 0.75 m allowed: R (1 / cos 7 deg - 1) = 0.75
    points, kappa = smooth(polyline([14.0], [100.0, 100.0]), 0.75)
    assert 1.0 / np.abs(kappa).max() == pytest.approx(0.75 / (1.0 / math.cos(math.radians(7.0)) - 1.0),
                                                      rel=1e-4)
    # dense vertices: the arcs may use half of each segment, no more
    points, kappa = smooth(polyline([10.0, 10.0, 10.0], [4.0, 4.0, 4.0, 4.0]), 5.0)
    assert 1.0 / np.abs(kappa[kappa != 0]).min() == pytest.approx(2.0 / math.tan(math.radians(5.0)),
                                                                  rel=5e-3)


def test_a_lane_offset_keeps_a_car_inside_its_lane():
    assert lane_offset(3.5) == pytest.approx(0.75)
    assert lane_offset(2.0) == 0.0
    assert 0.5 * 1.8 + lane_offset(3.2) < 1.6


# -- driving a kinked lane --------------------------------------------------------------------

LIMIT = 16.67
TURNS = [12.0, -14.0, 10.0, 14.0, -20.0, 12.0, 25.0, -10.0]


def _net(tmp: Path) -> Path:
    shape = polyline(TURNS, [100.0] * (len(TURNS) + 1))
    (tmp / "k.nod.xml").write_text(
        f'<nodes><node id="a" x="{shape[0][0]}" y="{shape[0][1]}"/>'
        f'<node id="b" x="{shape[-1][0]:.3f}" y="{shape[-1][1]:.3f}"/></nodes>')
    coords = " ".join(f"{x:.3f},{y:.3f}" for x, y in shape)
    (tmp / "k.edg.xml").write_text(f'<edges><edge id="e" from="a" to="b" numLanes="1" '
                                   f'speed="{LIMIT}" width="3.5" shape="{coords}"/></edges>')
    subprocess.run([str(Path(sumo.SUMO_HOME) / "bin" / "netconvert"), "-n", "k.nod.xml", "-e",
                    "k.edg.xml", "-o", "k.net.xml", "--no-turnarounds"], cwd=tmp, check=True,
                   capture_output=True)
    (tmp / "k.rou.xml").write_text(
        '<routes><vType id="car" vClass="passenger" length="4.2" width="1.72" sigma="0"/>'
        '<vehicle id="ego" type="car" depart="0" departPos="5" departSpeed="15">'
        '<route edges="e"/><param key="aif.controller" value="active_inference"/></vehicle>'
        '</routes>')
    (tmp / "k.sumocfg").write_text(
        '<configuration><input><net-file value="k.net.xml"/><route-files value="k.rou.xml"/>'
        '</input><time><begin value="0"/><end value="90"/><step-length value="0.1"/></time>'
        '<processing><time-to-teleport value="-1"/><collision.action value="warn"/></processing>'
        '<report><no-step-log value="true"/></report></configuration>')
    return shape


@pytest.mark.slow
def test_a_kinked_lane_is_driven_at_the_speed_its_arcs_allow_and_within_the_lane(tmp_path):
    import sumolib

    _net(tmp_path)
    # the lane's own shape: netconvert puts a one-lane edge's lane right of the edge's line
    shape = np.array(sumolib.net.readNet(str(tmp_path / "k.net.xml")).getLane("e_0").getShape())
    assert main(["run", str(tmp_path / "k.sumocfg"), "--out", str(tmp_path / "out")]) == 0
    rows = list(csv.DictReader(open(tmp_path / "out" / "trace.csv")))
    a_lat = 2.5  # comfort_lateral_accel's default
    half_lane, half_car = 1.75, 0.86
    vertices = shape[1:-1]
    # the widest arc within the lane at each vertex allows this speed there
    widest = [(half_lane - half_car) / (1.0 / math.cos(math.radians(abs(t)) / 2.0) - 1.0)
              for t in TURNS]
    allowed = [min(LIMIT, math.sqrt(a_lat * r)) for r in widest]
    # the speed where the ego passes each corner (at its sample nearest the vertex)
    nearest = [math.inf] * len(vertices)
    at_corner = [math.nan] * len(vertices)
    for r in rows:
        p = np.array([float(r["ego_x"]), float(r["ego_y"])])
        d = np.hypot(*(vertices - p).T)
        k = int(np.argmin(d))
        # the footprint stays on the lane: the centre within half a lane less half a car; past a
        # corner sharper than 20 deg the driver cuts it by up to 0.2 m more (docs/model.md, The
        # drivable centreline)
        cut = 0.05 if abs(TURNS[k]) <= 20.0 else 0.2
        assert distance_to_polyline(p, shape) <= half_lane - half_car + cut, (r["time"], TURNS[k])
        if d[k] < nearest[k]:
            nearest[k], at_corner[k] = d[k], float(r["ego_speed"])
    assert max(nearest) < 2.0
    for k, (v, ok) in enumerate(zip(at_corner, allowed)):
        if ok >= 0.9 * LIMIT:  # an arc within the lane allows the limit: at least 90 % of it
            assert v >= 0.9 * LIMIT, (k, TURNS[k], v)
        else:  # a sharper corner: no slower than 80 % of what the widest arc allows
            assert v >= 0.8 * ok, (k, TURNS[k], v, ok)
    summary = list(csv.DictReader(open(tmp_path / "out" / "summary.csv")))[0]
    assert summary["end_reason"] == "ego_arrived"
