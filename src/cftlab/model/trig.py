r"""Sine and cosine for loops over robots (SIMD lanes), as compiled laws (docs/model.md §5.1).

glibc's ``sin`` and ``cos`` are calls, which LLVM cannot vectorise (llvmlite from PyPI has no SVML). A robot
model that computes its trigonometry for a block of robots at once (the ``features`` law of
:mod:`cftlab.model.robots.base`) uses :func:`lane_sincos` instead: fdlibm's algorithm (Sun Microsystems,
k_sin.c, k_cos.c) without branches. The argument is reduced by the nearest multiple :math:`k` of
:math:`\pi/2` in three parts of 33 bits and a tail (Cody and Waite; each product :math:`k\,p_j` of a part is
exact for :math:`|k| < 2^{20}`, and the subtractions that cancel are exact, so the reduced argument keeps its
relative accuracy next to a multiple of :math:`\pi/2`), the two kernels are evaluated on
:math:`r\in[-\pi/4,\pi/4]` and the quadrant picks and signs them. Within 2 ulp of glibc for
:math:`|x|\le` :data:`LANE_TRIG_RANGE` (tested); beyond it, and for a non-finite argument,
:func:`libm_sincos` is glibc's. :func:`lane_features` picks one of the two for the robot models' ``features``
laws, and the actuator's lane law (:mod:`cftlab.model.actuator`) does the same for its torques.
"""

from __future__ import annotations

import math

import numpy as np

from ..engine.part import law

__all__ = ["LANE_TRIG_RANGE", "in_lane_range", "lane_features", "lane_sincos", "libm_sincos"]

LANE_TRIG_RANGE = 1.0e5   # |x| up to which lane_sincos is within 2 ulp (the reduction is exact to |x| ~ 1.6e6)

_PIO2_1, _PIO2_2, _PIO2_3 = 1.57079632673412561417e+00, 6.07710050630396597660e-11, 2.02226624871116645580e-21
_PIO2_3T = 8.47842766036889956997e-32   # pi/2 - _PIO2_1 - _PIO2_2 - _PIO2_3 (for x next to a multiple of pi/2)
_TWO_OVER_PI = 6.36619772367581382433e-01
_ROUND = 6755399441055744.0   # 1.5 * 2^52: (y + _ROUND) - _ROUND rounds y to the nearest integer (|y| < 2^51)
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


@law
def lane_sincos(x):
    r""":math:`(\sin x, \cos x)` without branches, for :math:`|x|\le` :data:`LANE_TRIG_RANGE` (fdlibm's kernels
    after a Cody–Waite reduction by :math:`\pi/2`; see the module docstring). NaN and inf give NaN."""
    kf = (x * _TWO_OVER_PI + _ROUND) - _ROUND
    r = (((x - kf * _PIO2_1) - kf * _PIO2_2) - kf * _PIO2_3) - kf * _PIO2_3T
    z = r * r
    s = r + z * r * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    w = z * z
    rc = z * (_C1 + z * (_C2 + z * _C3)) + w * w * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    v = 1.0 - hz
    c = v + (((1.0 - v) - hz) + z * rc)
    n = np.int64(kf) if abs(kf) < 1e15 else np.int64(0)   # (a NaN or huge kf: the result is NaN or the libm path's)
    odd = (n & 1) != 0
    sn = c if odd else s
    cs = s if odd else c
    return (-sn if (n & 2) != 0 else sn), (-cs if ((n + 1) & 2) != 0 else cs)


@law
def libm_sincos(x):
    r""":math:`(\sin x, \cos x)` from glibc (any argument)."""
    return math.sin(x), math.cos(x)


@law
def in_lane_range(Q, o, d):
    """True when the d angles ``Q[o:o + d]`` are finite and their moduli sum to at most LANE_TRIG_RANGE (so every
    sum of them is in the range of :func:`lane_sincos`)."""
    a = 0.0
    for k in range(d):
        a += abs(Q[o + k])
    return a <= LANE_TRIG_RANGE


@law
def lane_features(Q, lo, n, d, F, trig):
    r"""A robot model's ``features`` law for n robots of d joints, robot j's angles at ``Q[lo + d j]``:
    ``trig(Q, o, F, j, sincos)`` writes the trigonometry of the angles at ``Q[o:o + d]`` into ``F[:, j]``. One loop
    with :func:`lane_sincos`, without branches, so it vectorises; then, for the rare robot with an angle sum
    beyond :data:`LANE_TRIG_RANGE` (or not finite), again with :func:`libm_sincos`."""
    big = 0
    for j in range(n):
        trig(Q, lo + d * j, F, j, lane_sincos)
        big += 0 if in_lane_range(Q, lo + d * j, d) else 1
    if big:
        for j in range(n):
            if not in_lane_range(Q, lo + d * j, d):
                trig(Q, lo + d * j, F, j, libm_sincos)
