"""The runner's ground truth (cosim.metrics) against the plain formulation it was written from:
the same gaps, conflicts and overlaps, to the last bit."""
import numpy as np
import shapely

from aif_controller.cosim import metrics
from aif_controller.cosim.interface import VehicleView
from aif_controller.model.geometry import obb_corners, obb_overlap


def reference_gaps(ego, others):
    polys = shapely.polygons(obb_corners(np.array([o.box for o in others])))
    return np.asarray(shapely.distance(shapely.polygons(obb_corners(ego.box)), polys), dtype=float)


def reference_overlaps(ego, others):
    return obb_overlap(ego.box[None, :], np.array([o.box for o in others]))


def reference_conflicts(ego, others):
    tau = np.arange(0.0, metrics.CONFLICT_HORIZON + 1e-9, metrics.CONFLICT_SAMPLE)[:, None]

    def extrapolate(vehicles):
        s = np.array([v.state for v in vehicles])
        size = np.array([[v.length, v.width] for v in vehicles])
        x = s[:, 0] + tau * s[:, 3] * np.cos(s[:, 2])
        y = s[:, 1] + tau * s[:, 3] * np.sin(s[:, 2])
        theta = np.broadcast_to(s[:, 2], x.shape)
        return np.stack([x, y, theta, np.broadcast_to(size[:, 0], x.shape),
                         np.broadcast_to(size[:, 1], x.shape)], axis=-1)

    return obb_overlap(extrapolate([ego]), extrapolate(others)).any(axis=0)


def vehicle(rng, name, spread):
    state = np.array([rng.uniform(-spread, spread), rng.uniform(-spread, spread),
                      rng.uniform(-np.pi, np.pi), rng.uniform(0.0, 25.0), 0.0])
    return VehicleView(name, state, 0.0, rng.uniform(3.0, 6.0), rng.uniform(1.5, 2.5), "")


def test_measure_matches_the_plain_formulation():
    rng = np.random.default_rng(2024)
    seen = {"conflict": 0, "no_conflict": 0, "overlap": 0, "out_of_reach": 0}
    for k in range(3000):
        spread = (8.0, 40.0, 150.0)[k % 3]
        ego = vehicle(rng, "ego", spread)
        others = [vehicle(rng, f"v{i}", spread) for i in range(1 + k % 4)]
        truth = metrics.measure(ego, others)
        expected_conflicts = reference_conflicts(ego, others)
        assert np.array_equal(truth.gaps, reference_gaps(ego, others))
        assert np.array_equal(truth.overlaps, reference_overlaps(ego, others))
        assert np.array_equal(truth.conflicts, expected_conflicts)
        assert truth.conflicts.dtype == bool and truth.conflicts.shape == (len(others),)
        seen["conflict"] += int(expected_conflicts.sum())
        seen["no_conflict"] += int((~expected_conflicts).sum())
        seen["overlap"] += int(truth.overlaps.sum())
        seen["out_of_reach"] += metrics._out_of_reach(ego, others)
    assert min(seen.values()) > 100, seen


def test_out_of_reach_is_conservative_at_the_edge():
    """A head-on pair just beyond reach has no conflict; just within it, one."""
    ego = VehicleView("ego", np.array([0.0, 0.0, 0.0, 10.0, 0.0]), 0.0, 4.0, 2.0, "")
    reach = metrics._REACH * 20.0 + 4.0  # both at 10 m/s, nose to nose at the horizon
    for gap, expected in ((reach + 0.05, False), (reach - 0.05, True)):
        other = VehicleView("o", np.array([gap, 0.0, np.pi, 10.0, 0.0]), 0.0, 4.0, 2.0, "")
        assert bool(metrics.conflicts(ego, [other])[0]) is expected
        assert np.array_equal(metrics.conflicts(ego, [other]), reference_conflicts(ego, [other]))


def test_no_others():
    ego = VehicleView("ego", np.array([0.0, 0.0, 0.0, 10.0, 0.0]), 0.0, 4.0, 2.0, "")
    truth = metrics.measure(ego, [])
    assert truth.gaps.shape == truth.conflicts.shape == truth.overlaps.shape == (0,)
