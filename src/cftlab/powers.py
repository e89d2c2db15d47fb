"""Signed powers and boundary-layer signs (spec §1).

The paper writes ``x^{p/q}`` with positive odd integers and means the real odd root. The rule
implemented by :func:`odd_power` uses the parity of the *reduced* numerator: odd numerator ->
sign-preserving ``sgn(x)|x|^{p/q}``, even numerator -> ``|x|^{p/q}`` (spec §1, tag [R]).
"""

from __future__ import annotations

from fractions import Fraction
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ConfigError

__all__ = ["OddPower", "odd_power", "sat", "sig", "smooth_sign"]

SignMode = Literal["sign", "sat", "tanh"]


def sig(x: ArrayLike, p: float) -> NDArray[np.float64]:
    r"""Element-wise :math:`\mathrm{sig}(x)^p = \mathrm{sgn}(x)|x|^p` (spec §1).

    NaN-safe at zero: ``sig(0, p) = 0`` for every ``p > 0``.
    """
    x = np.asarray(x, dtype=float)
    return np.sign(x) * np.abs(x) ** p


class OddPower:
    r"""The map :math:`x \mapsto x^{num/den}` with the parity rule of spec §1.

    Parameters
    ----------
    num, den : int
        Positive integers; after reduction the denominator must be odd (a real odd root).

    Attributes
    ----------
    exponent : float
        ``num/den`` after reduction.
    signed : bool
        True when the reduced numerator is odd (sign-preserving), False when even (``|x|^p``).
    """

    __slots__ = ("den", "exponent", "num", "signed")

    def __init__(self, num: int | Fraction, den: int = 1) -> None:
        frac = Fraction(num) / Fraction(den)
        if frac <= 0:
            raise ConfigError(f"odd power: exponent {num}/{den} must be positive")
        if frac.denominator % 2 == 0:
            raise ConfigError(
                f"odd power: exponent {frac} has an even denominator after reduction; the real odd "
                "root needs an odd denominator (use sig() for signed fractional powers)"
            )
        self.num, self.den = frac.numerator, frac.denominator
        self.exponent = float(frac)
        self.signed = bool(self.num % 2 == 1)

    def __call__(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        ax = np.abs(x) ** self.exponent
        return np.sign(x) * ax if self.signed else ax

    def __repr__(self) -> str:
        kind = "sig" if self.signed else "abs"
        return f"OddPower({self.num}/{self.den}, {kind})"


def odd_power(x: ArrayLike, num: int, den: int = 1) -> NDArray[np.float64]:
    """Element-wise ``x^{num/den}`` with the parity rule of spec §1 (see :class:`OddPower`)."""
    return OddPower(num, den)(np.asarray(x, dtype=float))


def sat(x: ArrayLike, width: float) -> NDArray[np.float64]:
    """Saturation ``clip(x/width, -1, 1)``: the linear boundary-layer sign (spec §6.4, §10)."""
    return np.clip(np.asarray(x, dtype=float) / width, -1.0, 1.0)


def smooth_sign(x: ArrayLike, mode: SignMode = "tanh", width: float = 0.05) -> NDArray[np.float64]:
    r"""Implementation of :math:`\mathrm{sgn}(\hat s)` in :math:`\tau_{i,1}` (spec §6.4).

    Parameters
    ----------
    x : array_like
        Argument (the sliding vector).
    mode : {"tanh", "sat", "sign"}
        ``tanh(x/width)`` (default, spec §10), ``sat(x/width)``, or the exact sign (chattering).
    width : float
        Boundary-layer width :math:`\epsilon_b` (ignored by ``"sign"``).
    """
    x = np.asarray(x, dtype=float)
    if mode == "tanh":
        return np.tanh(x / width)
    if mode == "sat":
        return sat(x, width)
    if mode == "sign":
        return np.sign(x)
    raise ConfigError(f"sign mode: {mode!r} is not one of 'tanh', 'sat', 'sign'")
