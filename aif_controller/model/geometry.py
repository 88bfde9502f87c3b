"""Oriented rectangles and their overlap by the separating axis theorem.

A box is the last axis ``(x, y, theta, length, width)``: centre (m), heading (rad), length along the
heading and width across it (m). Every function broadcasts over leading axes, so the planner tests
(policies, horizon, particles) pairs in one call.
"""
from __future__ import annotations

import numpy as np

_SIGNS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])


def obb_corners(box):
    """Corners (..., 4, 2) of boxes (..., 5), counter-clockwise from the front-left one."""
    box = np.asarray(box, dtype=float)
    c, s = np.cos(box[..., 2]), np.sin(box[..., 2])
    hl, hw = 0.5 * box[..., 3], 0.5 * box[..., 4]
    dx = _SIGNS[:, 0] * hl[..., None]  # (..., 4) offsets along the heading
    dy = _SIGNS[:, 1] * hw[..., None]  # (..., 4) offsets across it
    cx = box[..., 0, None] + dx * c[..., None] - dy * s[..., None]
    cy = box[..., 1, None] + dx * s[..., None] + dy * c[..., None]
    return np.stack([cx, cy], axis=-1)


def obb_overlap(a, b):
    """True where boxes ``a`` and ``b`` (broadcastable (..., 5)) overlap; touching counts as overlap.

    Separating axis theorem for two rectangles: they are disjoint exactly when, along one of the
    four edge normals (two per box), the distance between the centres' projections exceeds the sum
    of the projected half-extents. A bounding-circle test first rejects distant pairs cheaply.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim == 1 and b.ndim == 1:
        return bool(obb_overlap(a[None], b[None])[0])
    dx = b[..., 0] - a[..., 0]
    dy = b[..., 1] - a[..., 1]
    ra = 0.5 * np.hypot(a[..., 3], a[..., 4])
    rb = 0.5 * np.hypot(b[..., 3], b[..., 4])
    near = dx * dx + dy * dy <= (ra + rb) ** 2
    shape = near.shape
    if not near.any():
        return near
    ix = np.nonzero(near)
    # index the broadcast views: only the near pairs are ever materialised
    a_n = np.broadcast_to(a, shape + (5,))[ix]
    b_n = np.broadcast_to(b, shape + (5,))[ix]
    out = np.zeros(shape, dtype=bool)
    out[ix] = _sat(a_n, b_n, dx[ix], dy[ix])
    return out


def _sat(a, b, dx, dy):
    """Exact SAT test on flat (n, 5) box arrays with centre offsets ``(dx, dy) = b - a``."""
    return ~separated(dx, dy, np.cos(a[:, 2]), np.sin(a[:, 2]), 0.5 * a[:, 3], 0.5 * a[:, 4],
                      np.cos(b[:, 2]), np.sin(b[:, 2]), 0.5 * b[:, 3], 0.5 * b[:, 4])


def separated(dx, dy, ca, sa, hla, hwa, cb, sb, hlb, hwb):
    """True where one of the four edge normals separates box a (heading cosine and sine ``ca``,
    ``sa``, half length and width ``hla``, ``hwa``) from box b, whose centre is ``(dx, dy)``
    from a's; every argument broadcasts."""
    # cos and sin of the relative heading: projections of b's axes on a's and vice versa
    c = np.abs(ca * cb + sa * sb)
    s = np.abs(sa * cb - ca * sb)
    sep = np.abs(dx * ca + dy * sa) > hla + hlb * c + hwb * s  # a's length axis
    sep |= np.abs(-dx * sa + dy * ca) > hwa + hlb * s + hwb * c  # a's width axis
    sep |= np.abs(dx * cb + dy * sb) > hlb + hla * c + hwa * s  # b's length axis
    sep |= np.abs(-dx * sb + dy * cb) > hwb + hla * s + hwa * c  # b's width axis
    return sep
