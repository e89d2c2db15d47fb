r"""Explicit Runge-Kutta tableaux (Butcher tables): fixed-step methods and embedded pairs with dense output.

A step is :math:`Y_s=x+h\sum_{p<s}a_{sp}k_p`, :math:`k_s=f(t+c_sh,Y_s)`, :math:`x\leftarrow x+h\sum_sb_sk_s`;
the generated kernel runs this loop for any table here. Stage times :math:`c_s\in\{0,\tfrac12,1\}` for all
three (``python`` leaders are tabulated on the half-step grid for this reason).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["ADAPTIVE", "TABLEAUX", "EmbeddedTableau", "Tableau", "n_steps", "stability_function", "stability_limit"]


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


@dataclass(frozen=True)
class EmbeddedTableau:
    r"""An explicit embedded pair with the FSAL property and a continuous extension (docs/model.md, Integration).

    ``A`` is :math:`(S+1)\times(S+1)`: its last row is ``b``, so stage :math:`S` (0-based) is the new state
    and its derivative is the next step's first stage. The error estimate is :math:`h\sum_s e_sk_s`, and
    the dense output is :math:`y(t+\theta h)=y+h\sum_sk_s\sum_mP_{sm}\theta^{m+1}`. ``stiff_stage``
    names a stage with :math:`c=1` besides the last (Hairer's stiffness test), or is -1.
    """

    name: str
    A: NDArray[np.float64]
    b: NDArray[np.float64]
    e: NDArray[np.float64]
    c: NDArray[np.float64]
    P: NDArray[np.float64]
    order: int            # order of the propagated solution
    error_order: int      # order of the embedded one (the step-size exponent is 1 / (error_order + 1))
    stiff_stage: int
    stability_limit: float   # |h lambda| on the negative real axis

    @property
    def stages(self) -> int:
        return len(self.b) - 1


def _dopri5() -> EmbeddedTableau:
    """Dormand & Prince (1980), RK5(4)7FM, with Shampine's dense output (the coefficients of scipy's RK45)."""
    A = np.zeros((7, 7))
    A[1, :1] = [1 / 5]
    A[2, :2] = [3 / 40, 9 / 40]
    A[3, :3] = [44 / 45, -56 / 15, 32 / 9]
    A[4, :4] = [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729]
    A[5, :5] = [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]
    b = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0])
    A[6] = b
    e = np.array([-71 / 57600, 0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
    c = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1, 1])
    P = np.array([
        [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
        [0, 0, 0, 0],
        [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
        [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
        [0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
        [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
        [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423]])
    return EmbeddedTableau("dopri5", A, b, e, c, P, 5, 4, 5, 3.3066)


def _bs3() -> EmbeddedTableau:
    """Bogacki & Shampine (1989), RK3(2)4FSAL, with its cubic Hermite dense output (scipy's RK23)."""
    A = np.zeros((4, 4))
    A[1, :1] = [1 / 2]
    A[2, :2] = [0, 3 / 4]
    b = np.array([2 / 9, 1 / 3, 4 / 9, 0])
    A[3] = b
    e = np.array([5 / 72, -1 / 12, -1 / 9, 1 / 8])
    c = np.array([0, 1 / 2, 3 / 4, 1])
    P = np.array([[1, -4 / 3, 5 / 9], [0, 1, -2 / 3], [0, 4 / 3, -8 / 9], [0, -1, 1]])
    return EmbeddedTableau("bs3", A, b, e, c, P, 3, 2, -1, 2.5127)


ADAPTIVE = {"dopri5": _dopri5(), "bs3": _bs3()}


def stability_limit(name: str) -> float:
    r"""Largest :math:`|h\lambda|` on the negative real axis inside the method's stability region."""
    if name in ADAPTIVE:
        return ADAPTIVE[name].stability_limit
    return {"rk4": 2.7853, "heun": 2.0, "euler": 2.0}[name]


def stability_function(name: str, z: complex | NDArray[np.complex128]) -> NDArray[np.complex128]:
    r""":math:`R(z)=1+z\,b^{\mathsf T}(I-zA)^{-1}\mathbf 1` of a method: a step of size h is stable for the mode
    :math:`\lambda` when :math:`|R(h\lambda)|\le1`."""
    if name in ADAPTIVE:
        t = ADAPTIVE[name]
        S = t.stages
        A, b = t.A[:S, :S], t.b[:S]
    else:
        A, b = TABLEAUX[name].A, TABLEAUX[name].b
        S = len(b)
    zs = np.atleast_1d(np.asarray(z, dtype=complex))
    one = np.ones(S)
    out = np.array([1 + zz * (b @ np.linalg.solve(np.eye(S) - zz * A, one)) for zz in zs])
    return out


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
