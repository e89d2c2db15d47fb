r"""Actuator input deadzone :math:`\psi(\tau)` (paper eq. (2), spec §5 and §9.3).

The generic deadzone is, per component,

.. math::
    \psi(\tau)=\begin{cases} g_r(\tau)(\tau-\delta_h), & \tau\ge\delta_h\\ 0, & \delta_l<\tau<\delta_h\\
    g_l(\tau)(\tau-\delta_l), & \tau\le\delta_l\end{cases}

with slope functions :math:`g(\tau)=c_0+c_s\sin\tau+c_c\cos\tau`. The paper scenario (spec §9.3) is
:math:`\delta_h=0.5`, :math:`\delta_l=-0.5`, :math:`g_r=1-0.3\sin\tau`, :math:`g_l=0.8-0.2\cos\tau`; constant
slopes give the classical linear deadzone.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigError

__all__ = ["Deadzone", "NoDeadzone", "Saturation"]


class Deadzone:
    """Generic deadzone with breakpoints ``delta_l < 0 < delta_h`` and trigonometric slopes.

    Parameters
    ----------
    delta_h, delta_l : float
        Right and left breakpoints (``delta_l <= delta_h``).
    right, left : sequence of 3 floats
        ``(c0, c_sin, c_cos)`` of the right and left slope functions.
    """

    def __init__(self, delta_h: float = 0.5, delta_l: float = -0.5,
                 right: Sequence[float] = (1.0, -0.3, 0.0), left: Sequence[float] = (0.8, 0.0, -0.2)) -> None:
        if not (math.isfinite(delta_h) and math.isfinite(delta_l)) or delta_l > delta_h:
            raise ConfigError(f"deadzone: breakpoints delta_l = {delta_l}, delta_h = {delta_h}; "
                              "expected finite numbers with delta_l <= delta_h")
        self.delta_h, self.delta_l = float(delta_h), float(delta_l)
        self.right = tuple(float(c) for c in right)
        self.left = tuple(float(c) for c in left)
        for name, c in (("right", self.right), ("left", self.left)):
            if len(c) != 3:
                raise ConfigError(f"deadzone: {name} slope must be (c0, c_sin, c_cos), got {c}")
            if c[0] - abs(c[1]) - abs(c[2]) <= 0:
                raise ConfigError(f"deadzone: {name} slope {c} can reach zero or below; expected "
                                  "c0 > |c_sin| + |c_cos| (a sign-preserving deadzone)")

    @classmethod
    def linear(cls, delta_h: float, delta_l: float, slope_right: float, slope_left: float) -> Deadzone:
        """Classical linear deadzone with constant slopes."""
        return cls(delta_h, delta_l, (slope_right, 0.0, 0.0), (slope_left, 0.0, 0.0))

    @staticmethod
    def _slope(c: tuple[float, ...], tau: NDArray[np.float64]) -> NDArray[np.float64] | float:
        out: NDArray[np.float64] | float = c[0]
        if c[1]:
            out = out + c[1] * np.sin(tau)
        if c[2]:
            out = out + c[2] * np.cos(tau)
        return out

    def __call__(self, tau: NDArray[np.float64]) -> NDArray[np.float64]:
        tau = np.asarray(tau, dtype=float)
        up = tau - self.delta_h
        lo = tau - self.delta_l
        return np.where(up >= 0, self._slope(self.right, tau) * up,
                        np.where(lo <= 0, self._slope(self.left, tau) * lo, 0.0))

    def __repr__(self) -> str:
        return f"Deadzone(delta_h={self.delta_h}, delta_l={self.delta_l}, right={self.right}, left={self.left})"


class NoDeadzone:
    """Ideal actuator ``psi(tau) = tau``."""

    def __call__(self, tau: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(tau, dtype=float)


class Saturation:
    """Symmetric torque saturation ``psi(tau) = clip(tau, -limit, limit)``, optionally after a deadzone."""

    def __init__(self, limit: float, inner: Deadzone | NoDeadzone | None = None) -> None:
        if not (math.isfinite(limit) and limit > 0):
            raise ConfigError(f"saturation: limit = {limit}, expected > 0")
        self.limit = float(limit)
        self.inner = inner or NoDeadzone()

    def __call__(self, tau: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.clip(self.inner(tau), -self.limit, self.limit)
