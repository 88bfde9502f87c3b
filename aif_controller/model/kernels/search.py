"""The policy search: the knot policies of a replan, the sums of a policy evaluation and the
cross-entropy refit (``planner.evaluate``, ``planner.cem_search``; docs/model.md, "Policy search and surprise").

A policy evaluation's glue between the kernels: each kernel here does what a few numpy calls
did, operation for operation.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def knot_policies(reference, w, z, a_lim, w_lim):
    """Candidate policies (S, H, 2) of a replan: ``reference`` (H, 2) plus the knot offsets
    ``z`` (S, K, 2) interpolated by ``w`` (H, K), clipped to the actuation limits
    (``planner.clip_policy``). Each step's offset is the plain sum over the knots, which is
    ``numpy.einsum``'s: an interpolation row has at most two nonzero weights, so the order of
    the sum cannot matter."""
    h, k = w.shape
    n = z.shape[0]
    out = np.empty((n, h, 2))
    acc = np.empty((h, 2))
    for i in range(n):
        # each step's sum in knot order, as before, with the steps in the inner loop
        for t in range(h):
            acc[t, 0] = 0.0
            acc[t, 1] = 0.0
        for q in range(k):
            z0 = z[i, q, 0]
            z1 = z[i, q, 1]
            for t in range(h):
                acc[t, 0] += w[t, q] * z0
                acc[t, 1] += w[t, q] * z1
        for t in range(h):
            out[i, t, 0] = min(max(reference[t, 0] + acc[t, 0], -a_lim), a_lim)
            out[i, t, 1] = min(max(reference[t, 1] + acc[t, 1], -w_lim), w_lim)
    return out


@njit(cache=True, inline="always")
def _pairwise_block(a, lo, n):
    """:func:`pairwise_sum` of at most 128 values, numpy's unrolled case."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - n % 8:
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def pairwise_sum(a, lo, n):
    """``numpy.sum``'s pairwise summation of ``a[lo:lo + n]`` (its ``pairwise_sum`` of a
    contiguous run): fewer than 8 values added in order; up to 128 in eight interleaved partial
    sums, ``((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))``, then the rest in order; more
    split in two at half (rounded down to a multiple of 8), each half summed so and the two
    added (the recursion walked with a stack: numba caches no recursive function)."""
    if n <= 128:
        return _pairwise_block(a, lo, n)
    depth = 64
    s_lo = np.empty(depth, dtype=np.int64)
    s_n = np.empty(depth, dtype=np.int64)
    s_state = np.empty(depth, dtype=np.int64)
    vals = np.empty(depth)
    top = 0
    nv = 0
    s_lo[0], s_n[0], s_state[0] = lo, n, 0
    while top >= 0:
        cl, cn = s_lo[top], s_n[top]
        if cn <= 128:
            vals[nv] = _pairwise_block(a, cl, cn)
            nv += 1
            top -= 1
            continue
        n2 = cn // 2
        n2 -= n2 % 8
        st = s_state[top]
        if st == 2:  # both halves summed
            vals[nv - 2] = vals[nv - 2] + vals[nv - 1]
            nv -= 1
            top -= 1
            continue
        s_state[top] = st + 1
        top += 1
        if st == 0:
            s_lo[top], s_n[top] = cl, n2
        else:
            s_lo[top], s_n[top] = cl + n2, cn - n2
        s_state[top] = 0
    return vals[0]


@njit(cache=True)
def evaluation_sums(g_ego, g_coll, g_safe, reached, g_epist, epistemic_weight):
    """The end of ``planner.evaluate``, as its numpy code computed it: ``g_prag = g_ego + g_coll
    + g_safe`` (M, H); where ``reached`` (M, H) is given (M > 0), from the first step that
    reaches the route's end on (``planner.arrived``, accumulated here) ``g_prag``, ``g_coll`` and
    ``g_safe`` are 0 (the latter two set in place); and ``efe`` (M,), ``-sum_k (g_prag +
    epistemic_weight * g_epist)`` over each row, with ``numpy.sum``'s order
    (:func:`pairwise_sum`, added to numpy's initial 0). ``g_epist`` (M, H), a broadcast view
    too. Returns ``g_prag`` and ``efe``."""
    m, h = g_ego.shape
    g_prag = np.empty((m, h))
    efe = np.empty(m)
    row = np.empty(h)
    done = reached.shape[0] > 0
    for i in range(m):
        ended = False
        for k in range(h):
            gp = g_ego[i, k] + g_coll[i, k] + g_safe[i, k]
            if done:
                ended = ended or reached[i, k]
                if ended:
                    gp = 0.0
                    g_coll[i, k] = 0.0
                    g_safe[i, k] = 0.0
            g_prag[i, k] = gp
            row[k] = gp + epistemic_weight * g_epist[i, k]
        efe[i] = -(0.0 + pairwise_sum(row, 0, h))
    return g_prag, efe


@njit(cache=True, inline="always")
def _sorts_before(a, b):
    """Whether ``a`` sorts before ``b`` in numpy's sort of floats: NaN last."""
    return a < b or (b != b and a == a)


@njit(cache=True)
def cem_refit(z, g, n_elites, floor):
    """A cross-entropy iteration's refit, as ``planner.cem_search`` computed it in numpy, of the
    samples ``z`` (S, D) with the values ``g`` (S,): the index of the first of
    ``numpy.argsort(g, kind="stable")`` (-1 where S = 0), and the mean ``mu`` (D,) and standard
    deviation ``sd`` (D,) of its first ``n_elites`` samples, ``sd`` at least ``floor`` (D,)
    (``numpy.maximum``: a NaN stays). The elites are the stable sort's: lowest first, NaN last,
    a tie in sample order. ``mean`` and ``std`` of numpy over the samples' axis: the sums in
    sample order from 0 (numpy sums along a slow axis row by row), over the count; the
    deviations squared."""
    s, d = z.shape
    n = min(n_elites, s)
    idx = np.empty(n, dtype=np.int64)
    cnt = 0
    first = -1
    for i in range(s):
        v = g[i]
        if first < 0 or _sorts_before(v, g[first]):
            first = i
        if cnt == n:
            if n == 0 or not _sorts_before(v, g[idx[n - 1]]):
                continue
            cnt -= 1  # the last elite drops out
        p = cnt
        while p > 0 and _sorts_before(v, g[idx[p - 1]]):
            idx[p] = idx[p - 1]
            p -= 1
        idx[p] = i
        cnt += 1
    mu = np.zeros(d)
    for e in range(n):
        for j in range(d):
            mu[j] += z[idx[e], j]
    for j in range(d):
        mu[j] = mu[j] / n
    var = np.zeros(d)
    for e in range(n):
        for j in range(d):
            x = z[idx[e], j] - mu[j]
            var[j] += x * x
    sd = np.empty(d)
    for j in range(d):
        sj = np.sqrt(var[j] / n)
        f = floor[j]
        sd[j] = sj if (sj >= f or sj != sj) else f
    return first, mu, sd
