"""C-library trigonometry for numpy code, and the slip angle every kernel computes.

``tan``, ``arctan``, ``arcsin`` and ``arctan2`` are numpy's own versions on some CPUs (those
with AVX-512), which differ from the C library's in the last bit. The model's numpy code takes the
C library's from the ufuncs :func:`libm_tan`, :func:`libm_arctan`, :func:`libm_arcsin`,
:func:`libm_arctan2` and :func:`libm_slip` instead, so that numpy code and kernels compute the
same numbers on every CPU (docs/model.md, "Implementation and speed").
"""
from __future__ import annotations

import math

from numba import njit, vectorize


@njit(cache=True, inline="always")
def _slip1(d):
    """The slip angle ``atan(tan(d) / 2)`` of a steering angle ``d`` with the C library's
    ``tan`` and ``atan`` (:func:`libm_slip` for numpy code)."""
    return math.atan(math.tan(d) * 0.5)


@njit(cache=True, inline="always")
def _slip(d1, beta):
    """The slip angles ``beta = atan(tan(d1) / 2)`` (P, M) of steering angles ``d1`` into
    ``beta``, with the C library's ``tan`` and ``atan``."""
    n, m = d1.shape
    for i in range(n):
        for j in range(m):
            beta[i, j] = _slip1(d1[i, j])


@vectorize(["float64(float64)"], cache=True)
def libm_tan(x):
    """``tan`` of the C library, as the kernels call it, for numpy code: numpy's own ``tan``
    is a vectorised one of its own on CPUs with AVX-512, which differs in the last bit."""
    return math.tan(x)


@vectorize(["float64(float64)"], cache=True)
def libm_arctan(x):
    """``atan`` of the C library (:func:`libm_tan`)."""
    return math.atan(x)


@vectorize(["float64(float64)"], cache=True)
def libm_arcsin(x):
    """``asin`` of the C library (:func:`libm_tan`)."""
    return math.asin(x)


@vectorize(["float32(float32, float32)", "float64(float64, float64)"], cache=True)
def libm_arctan2(y, x):
    """``atan2`` of the C library in single and double precision (:func:`libm_tan`); numpy's
    own differs from it in the last bit on some CPUs."""
    return math.atan2(y, x)


@vectorize(["float64(float64)"], cache=True)
def libm_slip(d):
    """The slip angle ``atan(tan(d) / 2)`` of a steering angle ``d``, as :func:`_slip1`
    computes it (:func:`libm_tan`)."""
    return _slip1(d)
