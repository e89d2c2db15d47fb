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

__all__ = ["MODES", "absp", "odd_parity", "sgn", "sigp", "smooth"]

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
    r""":math:`\mathrm{sig}(x)^p=\mathrm{sgn}(x)|x|^p`, 0 at 0."""
    if x > 0.0:
        return x**p
    if x < 0.0:
        return -((-x) ** p)
    return 0.0


@law
def absp(x, p):
    r""":math:`|x|^p`."""
    return abs(x) ** p


@law
def sgn(x):
    """The sign function, 0 at 0."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@law
def smooth(x, mode, width):
    r"""Implementation of :math:`\mathrm{sgn}(x)`: mode 0 ``tanh(x/width)``, 1 ``sat(x/width)``, 2 exact sign."""
    if mode == 0:
        return math.tanh(x / width)
    if mode == 1:
        v = x / width
        return 1.0 if v > 1.0 else (-1.0 if v < -1.0 else v)
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
