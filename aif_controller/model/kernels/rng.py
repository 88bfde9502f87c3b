"""numpy's PCG64 generator and the ziggurat of its ``standard_normal``, copied so that compiled
code draws the same numbers in the same order as numpy.

:func:`pcg64_state` reads a generator's state as uint64 (4,), :func:`draw_pcg64` and
:func:`_draw` advance it, :func:`set_pcg64_state` hands it back to numpy.
"""
from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit
from numba.core import types
from numba.extending import intrinsic
try:  # numpy's ziggurat tables, as numba's own Generator support copies them (not public API)
    from numba.np.random import _constants as _zig
except ImportError:  # pragma: no cover - another numba: pcg64_state says so
    _zig = None


# numpy's PCG64 (its 128-bit LCG and XSL-RR output) and the ziggurat of its standard_normal
# (numpy/random/src/distributions/distributions.c, with the tables of ziggurat_constants.h that
# numba's own Generator support copies), inline: numba's Generator calls numpy's bit generator
# through a function pointer for every number
if _zig is not None:
    _KI = _zig.ki_double.astype(np.uint64)
    _WI = _zig.wi_double.astype(np.float64)
    _FI = _zig.fi_double.astype(np.float64)
    _ZIG_R = float(_zig.ziggurat_nor_r)
    _ZIG_INV_R = float(_zig.ziggurat_nor_inv_r)
else:
    _KI = np.zeros(256, np.uint64)
    _WI = _FI = np.zeros(256)
    _ZIG_R = _ZIG_INV_R = 0.0
_U1 = np.uint64(1)
_U8 = np.uint64(8)
_U11 = np.uint64(11)
_U58 = np.uint64(58)
_U63 = np.uint64(63)
_U64 = np.uint64(64)
_U255 = np.uint64(0xFF)
_U52 = np.uint64(0x000FFFFFFFFFFFFF)
_TO_DOUBLE = 1.0 / 9007199254740992.0


_PCG_MUL = (0x2360ED051FC65DA4 << 64) | 0x4385DF649FCCF645


@intrinsic
def _lcg128(typingctx, hi, lo, inc_hi, inc_lo):
    """One step ``state * _PCG_MUL + inc`` (mod 2^128) of PCG64's LCG, on the state and the
    increment as their high and low uint64: the new state's ``(hi, lo)``, in 128-bit integer
    arithmetic (which numba has no type for)."""
    u64 = types.uint64
    sig = types.UniTuple(u64, 2)(u64, u64, u64, u64)

    def codegen(context, builder, signature, args):
        i64, i128 = ir.IntType(64), ir.IntType(128)
        shift = ir.Constant(i128, 64)

        def join(h, l):
            return builder.or_(builder.shl(builder.zext(h, i128), shift), builder.zext(l, i128))
        s = builder.add(builder.mul(join(args[0], args[1]), ir.Constant(i128, _PCG_MUL)),
                        join(args[2], args[3]))
        return context.make_tuple(builder, signature.return_type,
                                  [builder.trunc(builder.lshr(s, shift), i64),
                                   builder.trunc(s, i64)])
    return sig, codegen


@njit(cache=True, inline="always")
def _next_uint64(hi, lo, inc_hi, inc_lo):
    """numpy's ``pcg64_next64``: the next uint64 of the PCG64 state ``(hi, lo)`` with the
    increment ``(inc_hi, inc_lo)``, and the advanced state (kept in locals by the callers: in
    an array, every store of a draw would make the compiler reload it)."""
    hi, lo = _lcg128(hi, lo, inc_hi, inc_lo)
    x = hi ^ lo
    rot = hi >> _U58
    return (x >> rot) | (x << ((_U64 - rot) & _U63)), hi, lo


@njit(cache=True, inline="always")
def _next_double(hi, lo, inc_hi, inc_lo):
    """numpy's ``next_double`` of PCG64, a uniform in [0, 1) from the top 53 bits, and the
    advanced state."""
    r, hi, lo = _next_uint64(hi, lo, inc_hi, inc_lo)
    # below 2^53: converted exactly, and through int64, which the CPU converts in one step
    return np.float64(np.int64(r >> _U11)) * _TO_DOUBLE, hi, lo


@njit(cache=True, inline="always")
def _zig_fast(r):
    """The ziggurat's first try from the uint64 ``r``: ``(x, accepted, idx, rabs)``."""
    idx = np.intp(r & _U255)
    r = r >> _U8
    rabs = (r >> _U1) & _U52
    # rabs < 2^52: exact; the sign's factor instead of a branch (x * -1.0 is -x)
    x = np.float64(np.int64(rabs)) * _WI[idx] * (1.0 - 2.0 * np.float64(np.int64(r & _U1)))
    return x, rabs < _KI[idx], idx, rabs


@njit(cache=True)
def _normal_slow(hi, lo, inc_hi, inc_lo, idx, rabs, x):
    """The rare branches of numpy's ``random_standard_normal`` (the tail and the wedges) after
    a first try ``idx``, ``rabs``, ``x`` that was not accepted, and its further tries: the
    normal and the advanced state."""
    while True:
        if idx == 0:
            while True:
                u1, hi, lo = _next_double(hi, lo, inc_hi, inc_lo)
                u2, hi, lo = _next_double(hi, lo, inc_hi, inc_lo)
                xx = -_ZIG_INV_R * np.log1p(-u1)
                yy = -np.log1p(-u2)
                if yy + yy > xx * xx:
                    if (rabs >> _U8) & _U1:
                        return -(_ZIG_R + xx), hi, lo
                    return _ZIG_R + xx, hi, lo
        u1, hi, lo = _next_double(hi, lo, inc_hi, inc_lo)
        if (_FI[idx - 1] - _FI[idx]) * u1 + _FI[idx] < np.exp(-0.5 * x * x):
            return x, hi, lo
        r, hi, lo = _next_uint64(hi, lo, inc_hi, inc_lo)
        x, ok, idx, rabs = _zig_fast(r)
        if ok:
            return x, hi, lo


@njit(cache=True, inline="always")
def _normal(hi, lo, inc_hi, inc_lo):
    """numpy's ``random_standard_normal`` from the PCG64 state: the normal and the advanced
    state."""
    r, hi, lo = _next_uint64(hi, lo, inc_hi, inc_lo)
    x, ok, idx, rabs = _zig_fast(r)
    if ok:
        return x, hi, lo
    return _normal_slow(hi, lo, inc_hi, inc_lo, idx, rabs, x)


@njit(cache=True)
def draw_pcg64(st, n, m, steps, uniforms):
    """The random numbers of ``steps`` steps of ``n`` particles with ``m`` candidates each, as
    :func:`.prediction.predict` draws them (:func:`_draw`): ``z`` (steps, 2, n, m) and ``u``
    (steps, n), (steps, 0) without ``uniforms``, from the PCG64 state ``st`` (uint64 (4,),
    :func:`pcg64_state`), which it advances as numpy's generator would advance. The test of
    the copy against numpy's own draws."""
    z = np.empty((steps, 2, n, m))
    u = np.empty((steps, n if uniforms else 0))
    for k in range(steps):
        _draw(st, z[k], u[k])
    return z, u


def pcg64_state(rng: np.random.Generator):
    """The state of ``rng``'s bit generator as the uint64 (4,) of the compiled draws. Raises
    TypeError where it is not a PCG64 (``numpy.random.default_rng`` gives one), and RuntimeError
    where numba lacks numpy's ziggurat tables (``numba.np.random._constants``)."""
    bg = rng.bit_generator
    if type(bg) is not np.random.PCG64:
        raise TypeError(f"the model draws from a PCG64 generator, not {type(bg).__name__}")
    if _zig is None:
        raise RuntimeError("this numba has no copy of numpy's ziggurat tables "
                           "(numba.np.random._constants): install numba >= 0.60")
    s = bg.state["state"]
    m = (1 << 64) - 1
    return np.array([s["state"] >> 64, s["state"] & m, s["inc"] >> 64, s["inc"] & m],
                    dtype=np.uint64)


def set_pcg64_state(rng: np.random.Generator, st) -> None:
    """Move ``rng`` on to the state ``st`` that compiled draws advanced (:func:`pcg64_state`)."""
    state = rng.bit_generator.state
    state["state"]["state"] = (int(st[0]) << 64) | int(st[1])
    rng.bit_generator.state = state


@njit(cache=True, inline="always")
def _draw(st, z, u):
    """Standard normals into ``z`` (2, P, M) and, where ``u`` is not empty, uniforms into ``u``
    (P,) from the PCG64 state ``st`` (:func:`pcg64_state`), in numpy's order: the normals of
    the accelerations (P, M), then those of the steering rates (P, M), each in row-major order,
    then the uniforms that pick one candidate per particle."""
    hi, lo, inc_hi, inc_lo = st[0], st[1], st[2], st[3]
    for c in range(2):
        for i in range(z.shape[1]):
            for j in range(z.shape[2]):
                z[c, i, j], hi, lo = _normal(hi, lo, inc_hi, inc_lo)
    for i in range(u.shape[0]):
        u[i], hi, lo = _next_double(hi, lo, inc_hi, inc_lo)
    st[0] = hi
    st[1] = lo
