"""The separating-axis overlap test against shapely polygons built independently."""
import math

import numpy as np
import pytest
import shapely
from shapely import affinity
from shapely.geometry import box as shp_box

from aif_controller.model.geometry import obb_corners, obb_overlap


def reference_polygon(x, y, theta, length, width):
    """The footprint built by shapely alone (not from obb_corners)."""
    rect = shp_box(-length / 2, -width / 2, length / 2, width / 2)
    return affinity.translate(affinity.rotate(rect, theta, origin=(0, 0), use_radians=True), x, y)


def random_boxes(rng, n, spread=4.0):
    return np.column_stack([rng.uniform(-spread, spread, n), rng.uniform(-spread, spread, n),
                            rng.uniform(-2 * math.pi, 2 * math.pi, n), rng.uniform(0.3, 6.0, n),
                            rng.uniform(0.3, 3.0, n)])


def test_sat_matches_shapely_on_random_pairs():
    rng = np.random.default_rng(12345)
    n = 12000
    a, b = random_boxes(rng, n), random_boxes(rng, n)
    ours = obb_overlap(a, b)
    pa = [reference_polygon(*row) for row in a]
    pb = [reference_polygon(*row) for row in b]
    dist = shapely.distance(pa, pb)
    area = shapely.area(shapely.intersection(pa, pb))
    clear = (dist > 1e-9) | (area > 1e-9)  # pairs not within rounding of touching
    expected = shapely.intersects(pa, pb)
    assert clear.sum() > n - 10
    assert 0.2 < ours.mean() < 0.8  # both outcomes well represented
    mismatch = np.nonzero((ours != expected) & clear)[0]
    assert mismatch.size == 0, f"{mismatch.size} mismatches, first {a[mismatch[0]]}, {b[mismatch[0]]}"


def test_sat_rotated_near_touching_pairs():
    """Pairs set up to touch (edge to edge, corner to edge, corner to corner) in a random frame,
    then pushed apart or together by 1e-7 m: apart must be disjoint, together must overlap."""
    rng = np.random.default_rng(7)
    rows_a, rows_b, expect = [], [], []
    for _ in range(1000):
        la, wa, lb, wb = rng.uniform(0.5, 5, 4)
        phi = rng.uniform(-math.pi, math.pi)  # frame rotation
        kind = rng.integers(3)
        if kind == 0:  # edge to edge along a's length axis, same heading, sliding sideways
            rel_theta = 0.0
            offset = np.array([(la + lb) / 2, rng.uniform(-(wa + wb) / 2 + 0.01, (wa + wb) / 2 - 0.01)])
            normal = np.array([1.0, 0.0])
        elif kind == 1:  # b's corner on a's side edge, b rotated 45 degrees
            rel_theta = math.pi / 4
            reach = (lb + wb) / (2 * math.sqrt(2))  # b's half-extent along a's width axis
            corner_x = (wb - lb) / (2 * math.sqrt(2))  # the lowest corner, relative to b's centre
            touch_x = rng.uniform(-0.45 * la, 0.45 * la)  # where it touches a's side edge
            offset = np.array([touch_x - corner_x, wa / 2 + reach])
            normal = np.array([0.0, 1.0])
        else:  # corner to corner, same heading
            rel_theta = 0.0
            offset = np.array([(la + lb) / 2, (wa + wb) / 2])
            normal = np.array([1.0, 1.0]) / math.sqrt(2)
        for push, hit in ((1e-7, False), (-1e-7, True)):
            off = offset + push * normal
            c, s = math.cos(phi), math.sin(phi)
            world = np.array([c * off[0] - s * off[1], s * off[0] + c * off[1]])
            ax, ay = rng.uniform(-50, 50, 2)
            rows_a.append([ax, ay, phi, la, wa])
            rows_b.append([ax + world[0], ay + world[1], phi + rel_theta, lb, wb])
            expect.append(hit)
    rows_a, rows_b, expect = np.array(rows_a), np.array(rows_b), np.array(expect)
    ours = obb_overlap(rows_a, rows_b)
    ref = shapely.intersects([reference_polygon(*r) for r in rows_a],
                             [reference_polygon(*r) for r in rows_b])
    assert np.array_equal(ref, expect)  # the construction itself is right
    assert np.array_equal(ours, expect)


def test_exactly_touching_counts_as_overlap():
    a = np.array([0.0, 0.0, 0.0, 4.0, 2.0])
    assert obb_overlap(a, [4.0, 0.0, 0.0, 4.0, 2.0])  # shared edge
    assert obb_overlap(a, [4.0, 2.0, 0.0, 4.0, 2.0])  # shared corner
    assert obb_overlap(a, [0.0, 2.0, 0.0, 4.0, 2.0])  # shared long edge
    assert not obb_overlap(a, [4.0 + 1e-9, 0.0, 0.0, 4.0, 2.0])
    assert not obb_overlap(a, [4.0, 2.0 + 1e-9, 0.0, 4.0, 2.0])


def test_broadcasting_matches_elementwise():
    rng = np.random.default_rng(3)
    a = random_boxes(rng, 4, spread=3.0).reshape(4, 1, 1, 5)  # e.g. policies
    b = random_boxes(rng, 6 * 5, spread=3.0).reshape(1, 6, 5, 5)  # horizon x particles
    out = obb_overlap(a, b)
    assert out.shape == (4, 6, 5)
    for i in range(4):
        for j in range(6):
            for k in range(5):
                assert out[i, j, k] == obb_overlap(a[i, 0, 0], b[0, j, k])


def test_corners_are_the_reference_polygon():
    rng = np.random.default_rng(11)
    for row in random_boxes(rng, 50):
        ours = shapely.Polygon(obb_corners(row))
        assert ours.is_valid and ours.exterior.is_ccw
        assert shapely.hausdorff_distance(ours, reference_polygon(*row)) < 1e-9
