r"""Signed powers and boundary-layer signs (docs/model.md §1), as compiled laws.

The paper writes :math:`x^{p/q}` with positive odd integers and means the real odd root. With the
parity of the *reduced* numerator: odd numerator -> :math:`\mathrm{sig}(x)^{p/q}=\mathrm{sgn}(x)|x|^{p/q}`
(sign-preserving), even numerator -> :math:`|x|^{p/q}`. :func:`odd_parity` tells which, once, when a part
builds its parameters; the laws below are what the kernels call.
"""

from __future__ import annotations

import math
from fractions import Fraction

from ..engine.part import law

__all__ = ["MODES", "absp", "odd_parity", "sgn", "sigp", "sigp2", "smooth"]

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
def absp(x, p):
    r""":math:`|x|^p` for p > 0, 0 at 0."""
    return math.exp(p * math.log(abs(x))) if x != 0.0 else 0.0


@law
def sigp2(x, p, q):
    r""":math:`(\mathrm{sig}(x)^p, \mathrm{sig}(x)^q)` from one logarithm."""
    if x == 0.0:
        return 0.0, 0.0
    lx = math.log(abs(x))
    a = math.exp(p * lx)
    b = math.exp(q * lx)
    if x < 0.0:
        return -a, -b
    return a, b


@law
def sgn(x):
    """The sign function, 0 at 0."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@law
def smooth(x, mode, width):
    r"""Implementation of :math:`\mathrm{sgn}(x)`: mode 0 ``tanh(x/width)``, 1 ``sat(x/width)``, 2 exact sign."""
    if mode == 0:
        v = x / width
        if v > 20.0:
            return 1.0
        if v < -20.0:
            return -1.0
        t = math.expm1(2.0 * v)     # tanh(v) = (e^2v - 1)/(e^2v + 1), one expm1
        return t / (t + 2.0)
    if mode == 1:
        v = x / width
        return 1.0 if v > 1.0 else (-1.0 if v < -1.0 else v)
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
