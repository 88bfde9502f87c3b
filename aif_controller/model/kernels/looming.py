"""The looming observation's gain (``looming.LoomingObservation``; docs/model.md, "Looming perception").
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def looming_gain(ego, mu, cov, width, threshold, r):
    """``1/2 ln det(J Σ Jᵀ + R) - 1/2 ln det R`` (M, H) for ego states ``ego`` (M, H, 5), a
    vehicle's predicted mean states ``mu`` (H, 4) and covariances ``cov`` (H, 4, 4) of ``(x, y,
    θ, v)``, with ``J`` the Jacobian of the looming observation ``(ψ, φ, φ̇*, θ)`` at the mean
    (:func:`~aif_controller.model.looming.epistemic_value`; its formulas are those of
    docs/model.md, "Looming perception") and ``R = diag(r)``."""
    m, h = ego.shape[0], ego.shape[1]
    out = np.empty((m, h))
    jac = np.zeros((4, 4))
    js = np.zeros((4, 4))
    c = np.zeros((4, 4))
    ld_r = 0.0
    for i in range(4):
        ld_r += math.log(r[i])
    for t in range(h):
        ox, oy, oth, ov = mu[t, 0], mu[t, 1], mu[t, 2], mu[t, 3]
        co, so = math.cos(oth), math.sin(oth)
        for a in range(m):
            rx = ox - ego[a, t, 0]
            ry = oy - ego[a, t, 1]
            rng = max(math.sqrt(rx * rx + ry * ry), 0.1)
            ex = rx / rng
            ey = ry / rng
            ux = ov * co - ego[a, t, 3] * math.cos(ego[a, t, 2])
            uy = ov * so - ego[a, t, 3] * math.sin(ego[a, t, 2])
            rate = ex * ux + ey * uy
            q = rng * rng + 0.25 * width * width
            k = -width / q
            dk = 2.0 * width * rng / (q * q)
            jac[0, 0] = -ry / (rng * rng)
            jac[0, 1] = rx / (rng * rng)
            jac[1, 0] = k * ex
            jac[1, 1] = k * ey
            if abs(k * rate) >= threshold:
                jac[2, 0] = rate * dk * ex + k * (ux - rate * ex) / rng
                jac[2, 1] = rate * dk * ey + k * (uy - rate * ey) / rng
                jac[2, 2] = k * ov * (-ex * so + ey * co)
                jac[2, 3] = k * (ex * co + ey * so)
            else:
                jac[2, 0] = 0.0
                jac[2, 1] = 0.0
                jac[2, 2] = 0.0
                jac[2, 3] = 0.0
            jac[3, 2] = 1.0
            for i in range(4):
                for j in range(4):
                    acc = 0.0
                    for l in range(4):
                        acc += jac[i, l] * cov[t, l, j]
                    js[i, j] = acc
            for i in range(4):
                for j in range(i + 1):
                    acc = 0.0
                    for l in range(4):
                        acc += js[i, l] * jac[j, l]
                    c[i, j] = acc + (r[i] if i == j else 0.0)
            # ln det by Cholesky (C is symmetric positive definite: R > 0)
            ld = 0.0
            for j in range(4):
                d = c[j, j]
                for l in range(j):
                    d -= c[j, l] * c[j, l]
                d = math.sqrt(d)
                ld += 2.0 * math.log(d)
                c[j, j] = d
                for i in range(j + 1, 4):
                    e = c[i, j]
                    for l in range(j):
                        e -= c[i, l] * c[j, l]
                    c[i, j] = e / d
            out[a, t] = 0.5 * (ld - ld_r)
    return out
