r"""Explicit Runge-Kutta tableaux (Butcher tables) of the fixed-step integrators.

A step is :math:`Y_s=x+h\sum_{p<s}a_{sp}k_p`, :math:`k_s=f(t+c_sh,Y_s)`, :math:`x\leftarrow x+h\sum_sb_sk_s`;
the generated kernel runs this loop for any table here. Stage times :math:`c_s\in\{0,\tfrac12,1\}` for all
three (``python`` leaders are tabulated on the half-step grid for this reason).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["TABLEAUX", "Tableau", "n_steps"]


@dataclass(frozen=True)
class Tableau:
    """Butcher table ``(A, b, c)`` and the classical order."""

    name: str
    A: NDArray[np.float64]
    b: NDArray[np.float64]
    c: NDArray[np.float64]
    order: int

    @property
    def stages(self) -> int:
        return len(self.b)


def _t(name: str, A: list[list[float]], b: list[float], c: list[float], order: int) -> Tableau:
    return Tableau(name, np.asarray(A, float), np.asarray(b, float), np.asarray(c, float), order)


TABLEAUX = {
    "rk4": _t("rk4", [[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1, 0]], [1 / 6, 1 / 3, 1 / 3, 1 / 6],
              [0, 0.5, 0.5, 1], 4),
    "heun": _t("heun", [[0, 0], [1, 0]], [0.5, 0.5], [0, 1], 2),
    "euler": _t("euler", [[0]], [1], [0], 1),
}


def n_steps(span: float, dt: float, what: str = "t_end") -> int:
    """Number of steps of size ``dt`` in ``span``; raises ``ValueError`` unless ``span`` is a multiple of ``dt``."""
    import math

    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt = {dt}: expected a positive step")
    if not (math.isfinite(span) and span >= 0):
        raise ValueError(f"{what} = {span}: expected a non-negative duration")
    k = round(span / dt)
    if abs(k * dt - span) > 1e-9 * max(1.0, span):
        raise ValueError(f"{what} = {span}: expected a whole multiple of dt = {dt}")
    return int(k)
