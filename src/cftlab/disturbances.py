r"""External disturbances :math:`d_i(t)` (paper eq. (2), spec §9.3).

The paper's disturbance is :math:`d_i(t)=-0.1\,\mathrm{col}(\cos t,\sin t)` for every robot, written here as
per-axis sinusoids :math:`d_k(t)=A_k\cos(\omega_k t+\phi_k)` with :math:`A=(-0.1,-0.1)`, :math:`\omega=(1,1)`,
:math:`\phi=(0,-\pi/2)`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ConfigError

__all__ = ["NoDisturbance", "SinusoidalDisturbance"]


class SinusoidalDisturbance:
    """Same per-axis sinusoid on every robot: ``d_k(t) = A_k cos(w_k t + phi_k)``; ``__call__`` gives shape (d,)."""

    def __init__(self, amplitude: ArrayLike, omega: ArrayLike, phase: ArrayLike) -> None:
        A, w, p = np.broadcast_arrays(*(np.atleast_1d(np.asarray(a, dtype=float))
                                        for a in (amplitude, omega, phase)))
        for name, a in (("amplitude", A), ("omega", w), ("phase", p)):
            if not np.all(np.isfinite(a)):
                raise ConfigError(f"disturbance: {name} = {a.tolist()} is not finite")
        self.amplitude, self.omega, self.phase = A.copy(), w.copy(), p.copy()

    @classmethod
    def paper(cls) -> SinusoidalDisturbance:
        """``d_i(t) = -0.1 col(cos t, sin t)`` (spec §9.3)."""
        return cls([-0.1, -0.1], [1.0, 1.0], [0.0, -np.pi / 2])

    def __call__(self, t: float) -> NDArray[np.float64]:
        return self.amplitude * np.cos(self.omega * t + self.phase)

    def many(self, ts: NDArray[np.float64]) -> NDArray[np.float64]:
        """``d(t)`` at many times, shape (T, d)."""
        return self.amplitude * np.cos(np.asarray(ts, float)[:, None] * self.omega + self.phase)

    def bound(self) -> float:
        return float(np.linalg.norm(self.amplitude))


class NoDisturbance:
    """``d_i(t) = 0``."""

    def __init__(self, dim: int = 2) -> None:
        self.dim = dim

    def __call__(self, t: float) -> NDArray[np.float64]:
        return np.zeros(self.dim)

    def many(self, ts: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.zeros((len(ts), self.dim))

    def bound(self) -> float:
        return 0.0
