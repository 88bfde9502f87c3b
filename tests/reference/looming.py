"""The looming observation and its epistemic value (docs/model.md, Looming perception).

``h = (psi, phi, phi_dot*, theta)``: bearing, visual angle ``2 atan(w / (2 range))``, its rate
``-w range_rate / (range^2 + w^2/4)`` where its magnitude reaches ``looming_threshold`` (else
0), and the other's heading; range floored at 0.1 m. The epistemic value of a step is
``1/2 ln det(J S J^T + R) - 1/2 ln det R`` with ``J = dh/ds`` at the vehicle's predicted mean,
here by central finite differences of ``h``, and ``S`` the particles' weighted covariance
(heading mean circular, deviations wrapped)."""
from __future__ import annotations

import math

import numpy as np

from .geometry import wrap

MIN_RANGE = 0.1


def observation(ego, other, width: float, threshold: float, thresholded: bool = True):
    """``h`` (4,) of another vehicle's ``(x, y, theta, v)`` seen from the ego's state."""
    rx, ry = other[0] - ego[0], other[1] - ego[1]
    rng = max(math.hypot(rx, ry), MIN_RANGE)
    ux = other[3] * math.cos(other[2]) - ego[3] * math.cos(ego[2])
    uy = other[3] * math.sin(other[2]) - ego[3] * math.sin(ego[2])
    rate = (rx * ux + ry * uy) / rng
    phi = 2.0 * math.atan(width / (2.0 * rng))
    phi_dot = -width * rate / (rng * rng + 0.25 * width * width)
    if thresholded and abs(phi_dot) < threshold:
        phi_dot = 0.0
    return np.array([math.atan2(ry, rx), phi, phi_dot, other[2]])


def jacobian(ego, mu, width: float, threshold: float, eps: float = 1e-6) -> np.ndarray:
    """``dh/ds`` (4, 4) over ``s = (x, y, theta, v)`` by central differences of the untruncated
    ``h``; the rate's row is 0 where the rate at ``mu`` is below the threshold."""
    j = np.zeros((4, 4))
    for c in range(4):
        up, down = np.array(mu[:4], float), np.array(mu[:4], float)
        up[c] += eps
        down[c] -= eps
        d = observation(ego, up, width, threshold, False) - observation(ego, down, width,
                                                                          threshold, False)
        d[0] = wrap(d[0])
        j[:, c] = d / (2.0 * eps)
    if observation(ego, mu, width, threshold)[2] == 0.0:
        j[2] = 0.0
    return j


def moments(states, weights):
    """The weighted mean (4,) and covariance (4, 4) of states (P, >= 4)."""
    x = np.asarray(states, float)[:, :4]
    mu = weights @ x
    mu[2] = math.atan2(weights @ np.sin(x[:, 2]), weights @ np.cos(x[:, 2]))
    d = x - mu
    d[:, 2] = [wrap(a) for a in d[:, 2]]
    return mu, (d * weights[:, None]).T @ d


def epistemic_value(ego_traj, others, sigma, threshold: float) -> np.ndarray:
    """``g_epist`` (M, H) of ego trajectories (M, H, 5), summed over the vehicles;
    ``sigma`` (4,) the observation noise's standard deviations."""
    m, h = ego_traj.shape[:2]
    r = np.diag(np.asarray(sigma, float) ** 2)
    out = np.zeros((m, h))
    for o in others:
        for k in range(h):
            mu, cov = moments(o.traj[:, k], o.weights)
            for i in range(m):
                j = jacobian(ego_traj[i, k], mu, o.width, threshold)
                c = j @ cov @ j.T + r
                out[i, k] += 0.5 * (math.log(np.linalg.det(c)) - math.log(np.linalg.det(r)))
    return out


def analytic_jacobian(ego, other, width, threshold) -> np.ndarray:
    """``dh/ds`` (..., 4, 4) by the formulas of docs/model.md (Looming perception), at ego
    states (..., 5) and other states (..., >= 4): with ``r`` the offset, ``D = |r|``,
    ``e = r / D``, ``u`` the relative velocity, ``D' = e . u``, ``k = -w / (D^2 + w^2/4)``:
    ``dpsi/dr = (-r_y, r_x) / D^2``, ``dphi/dr = k e``,
    ``dphidot/dr = D' (dk/dD) e + k (u - D' e) / D`` with ``dk/dD = 2 w D / (D^2 + w^2/4)^2``,
    ``dphidot/dtheta = k v e . (-sin theta, cos theta)``, ``dphidot/dv = k e . (cos theta,
    sin theta)``, ``dtheta/dtheta = 1``; the rate's row 0 below the threshold."""
    ego, other = np.asarray(ego, float), np.asarray(other, float)
    rx, ry = other[..., 0] - ego[..., 0], other[..., 1] - ego[..., 1]
    rng = np.maximum(np.hypot(rx, ry), MIN_RANGE)
    ex, ey = rx / rng, ry / rng
    c, sn = np.cos(other[..., 2]), np.sin(other[..., 2])
    ux = other[..., 3] * c - ego[..., 3] * np.cos(ego[..., 2])
    uy = other[..., 3] * sn - ego[..., 3] * np.sin(ego[..., 2])
    rate = ex * ux + ey * uy
    q = rng * rng + 0.25 * width * width
    k = -width / q
    dk = 2.0 * width * rng / (q * q)
    seen = np.abs(k * rate) >= threshold
    j = np.zeros(np.broadcast_shapes(rx.shape, other[..., 3].shape) + (4, 4))
    j[..., 0, 0], j[..., 0, 1] = -ry / (rng * rng), rx / (rng * rng)
    j[..., 1, 0], j[..., 1, 1] = k * ex, k * ey
    j[..., 2, 0] = np.where(seen, rate * dk * ex + k * (ux - rate * ex) / rng, 0.0)
    j[..., 2, 1] = np.where(seen, rate * dk * ey + k * (uy - rate * ey) / rng, 0.0)
    j[..., 2, 2] = np.where(seen, k * other[..., 3] * (-ex * sn + ey * c), 0.0)
    j[..., 2, 3] = np.where(seen, k * (ex * c + ey * sn), 0.0)
    j[..., 3, 2] = 1.0
    return j
