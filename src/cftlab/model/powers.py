r"""Signed powers and boundary-layer signs (docs/model.md §1), as compiled laws.

The paper writes :math:`x^{p/q}` with positive odd integers and means the real odd root. With the
parity of the *reduced* numerator: odd numerator -> :math:`\mathrm{sig}(x)^{p/q}=\mathrm{sgn}(x)|x|^{p/q}`
(sign-preserving), even numerator -> :math:`|x|^{p/q}`. :func:`odd_parity` tells which, once, when a part
builds its parameters; the laws below are what the kernels call.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

from ..engine.bits import as_f64, as_i64
from ..engine.part import law

__all__ = ["MODES", "lane_absp", "lane_exp", "lane_log", "lane_sigp2", "lane_tanh", "odd_parity", "sgn", "sigp",
           "smooth"]

MODES = {"tanh": 0, "sat": 1, "sign": 2}


def odd_parity(frac: Fraction) -> bool:
    """True when ``x^frac`` is sign-preserving under the parity rule (odd reduced numerator).

    Raises ``ValueError`` for an even reduced denominator (no real odd root).
    """
    frac = Fraction(frac)
    if frac.denominator % 2 == 0:
        raise ValueError(f"exponent {frac} has an even denominator: no real odd root")
    return frac.numerator % 2 == 1


@law
def sigp(x, p):
    r""":math:`\mathrm{sig}(x)^p=\mathrm{sgn}(x)|x|^p` for p > 0, 0 at 0 (as exp(p log|x|): cheaper than pow)."""
    if x > 0.0:
        return math.exp(p * math.log(x))
    if x < 0.0:
        return -math.exp(p * math.log(-x))
    return 0.0


@law
def sgn(x):
    """The sign function, 0 at 0."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@law
def smooth(x, mode, width):
    r"""Implementation of :math:`\mathrm{sgn}(x)`: mode 0 ``tanh(x/width)`` (:func:`lane_tanh`), 1 ``sat(x/width)``,
    2 exact sign; branch-free for a given mode, so that a lane law can call it."""
    if mode == 0:
        return lane_tanh(x / width)
    if mode == 1:
        v = x / width
        return 1.0 if v > 1.0 else (-1.0 if v < -1.0 else v)
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


# ---------------------------------------------------------------------------- branch-free exp and log
# For loops over robots (SIMD lanes): glibc's exp and log are calls, which LLVM cannot vectorise (llvmlite from
# PyPI has no SVML). These are the fdlibm algorithms (Sun Microsystems, e_exp.c and e_log.c): range reduction by
# ln 2 and a rational approximation, < 1 ulp, written without branches so that a lane loop vectorises. Their
# callers keep the arguments in the normal range (see each law).
_LN2HI, _LN2LO, _INVLN2 = 6.93147180369123816490e-01, 1.90821492927058770002e-10, 1.44269504088896338700e+00
_P1, _P2, _P3 = 1.66666666666666019037e-01, -2.77777777770155933842e-03, 6.61375632143793436117e-05
_P4, _P5 = -1.65339022054652515390e-06, 4.13813679705723846039e-08
_LG1, _LG2, _LG3 = 6.666666666666735130e-01, 3.999999999940941908e-01, 2.857142874366239149e-01
_LG4, _LG5, _LG6, _LG7 = 2.222219843214978396e-01, 1.818357216161805012e-01, 1.531383769920937332e-01, \
    1.479819860511658591e-01


@law
def lane_exp(x):
    r""":math:`e^x` for :math:`-708 \le x \le 709` (clamped outside), without branches (fdlibm's e_exp)."""
    x = min(max(x, -708.0), 709.0)
    k = math.floor(x * _INVLN2 + 0.5)
    hi = x - k * _LN2HI
    lo = k * _LN2LO
    r = hi - lo
    t = r * r
    c = r - t * (_P1 + t * (_P2 + t * (_P3 + t * (_P4 + t * _P5))))
    y = 1.0 - ((lo - (r * c) / (2.0 - c)) - hi)
    return as_f64(as_i64(y) + (np.int64(k) << 52))


@law
def lane_log(x):
    r""":math:`\ln x` for a normal, finite x > 0, without branches (fdlibm's e_log)."""
    bits = as_i64(x)
    hx = bits >> 32
    k = (hx >> 20) - 1023
    hx &= 0x000FFFFF
    i = (hx + 0x95F64) & 0x100000
    m = as_f64(((hx | (i ^ 0x3FF00000)) << 32) | (bits & 0xFFFFFFFF))   # mantissa in [sqrt(2)/2, sqrt(2))
    k += i >> 20
    f = m - 1.0
    s = f / (2.0 + f)
    dk = float(k)
    z = s * s
    w = z * z
    R = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7))) + w * (_LG2 + w * (_LG4 + w * _LG6))
    hfsq = 0.5 * f * f
    return dk * _LN2HI - ((hfsq - (s * (hfsq + R) + dk * _LN2LO)) - f)


_TP0, _TP1, _TP2 = -9.64399179425052238628e-1, -9.92877231001918586564e1, -1.61468768441708447952e3
_TQ0, _TQ1, _TQ2 = 1.12811678491632931402e2, 2.23548839060100448583e3, 4.84406305325125486048e3


@law
def lane_tanh(x):
    r""":math:`\tanh x` without branches (Cephes' tanh: a rational form below :math:`|x| = 0.625`,
    :math:`1 - 2/(e^{2|x|} + 1)` above, :math:`\pm1` beyond :math:`|x| = 20`); NaN stays NaN."""
    ax = min(abs(x), 20.0)
    z = x * x
    small = x + x * z * (((_TP0 * z + _TP1) * z + _TP2) / (((z + _TQ0) * z + _TQ1) * z + _TQ2))
    big = 1.0 - 2.0 / (lane_exp(2.0 * ax) + 1.0)
    r = small if ax < 0.625 else (big if x > 0.0 else -big)
    return r if x == x else x


@law
def lane_absp(x, p):
    r""":math:`|x|^p` (p > 0), branch-free; 0 at 0. Below 1e-300 in modulus the logarithm is
    taken at 1e-300 (so :math:`|x|^p` is over-estimated there, never 0 for x != 0, and stays far below 1)."""
    ax = abs(x)
    v = lane_exp(p * lane_log(max(ax, 1e-300)))
    return (v if ax != 0.0 else 0.0) + 0.0 * ax    # + 0 * ax: a NaN or inf argument gives NaN


@law
def lane_sigp2(x, p, q):
    r""":math:`(\mathrm{sig}(x)^p, \mathrm{sig}(x)^q)`, branch-free, from one logarithm (taken at
    1e-300 below it, as in :func:`lane_absp`); (0, 0) at 0."""
    ax = abs(x)
    lx = lane_log(max(ax, 1e-300))
    sg = (1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)) + 0.0 * ax   # NaN or inf: NaN
    return sg * lane_exp(p * lx), sg * lane_exp(q * lx)
