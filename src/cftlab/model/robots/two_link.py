r"""Two-link planar arm in a vertical plane, in the paper's :math:`\lambda` parameters (docs/model.md §5.1).

.. math::
    M=\begin{bmatrix}\lambda_1+2\lambda_2c_2&\lambda_3+\lambda_2c_2\\ \lambda_3+\lambda_2c_2&\lambda_3\end{bmatrix},\;
    C=\begin{bmatrix}-\lambda_2s_2\dot q_2&-\lambda_2s_2(\dot q_1+\dot q_2)\\ \lambda_2s_2\dot q_1&0\end{bmatrix},\;
    g=g_0\begin{bmatrix}\lambda_4c_1+\lambda_5c_{12}\\ \lambda_5c_{12}\end{bmatrix}

The model is the *corrected* one (every trigonometric argument a joint angle, :math:`M_{12}=M_{21}=\lambda_3+
\lambda_2\cos q_2`, :math:`M_{22}=\lambda_3`, :math:`C_{21}=+\lambda_2\sin q_2\,\dot q_1`, :math:`g_1` with
:math:`\lambda_5`); docs/model.md lists the printed typos it does not reproduce.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field

from ...engine.part import Config, law
from ...errors import ConfigError, RuleError
from ..trig import lane_features
from .base import Robot

__all__ = ["TwoLinkArm", "TwoLinkConfig", "paper_parameters"]

PHYSICAL_KEYS = ("m1", "m2", "l1", "l2", "chi1", "chi2")
PosList = list[Annotated[float, Field(allow_inf_nan=False)]]   # > 0: checked once, in from_physical


class TwoLinkConfig(Config):
    """Physical parameters per robot (1 value for all robots, or N values)."""

    m1: PosList
    m2: PosList
    l1: PosList
    l2: PosList
    chi1: PosList
    chi2: PosList


class TwoLinkParams(NamedTuple):
    lam: NDArray[np.float64]   # (N, 5): lambda_1..lambda_5 per robot
    g: float                   # gravitational acceleration g_0 (m/s^2)


@law
def arm_trig(Q, o, F, j, sincos):
    r""":math:`\cos q_1, \sin q_2, \cos q_2, \cos(q_1+q_2)` of one arm into ``F[:, j]``, with ``sincos``
    (:func:`~cftlab.model.trig.lane_sincos` or :func:`~cftlab.model.trig.libm_sincos`)."""
    q1 = Q[o]
    q2 = Q[o + 1]
    F[0, j] = sincos(q1)[1]
    s2, c2 = sincos(q2)
    F[1, j] = s2
    F[2, j] = c2
    F[3, j] = sincos(q1 + q2)[1]


@law
def features(Q, lo, n, F):
    r"""The trigonometry (:func:`arm_trig`) of n arms, arm j's angles at ``Q[lo + 2 j : lo + 2 j + 2]``, into
    ``F[:, j]``, by :func:`~cftlab.model.trig.lane_features` (vectorised; glibc's beyond its range)."""
    lane_features(Q, lo, n, 2, F, arm_trig)


@law
def mass(P, i, q, M, f):
    """Mass matrix of robot i (docs/model.md eq. (5.1)); ``f``: its :func:`features`."""
    c2 = f[2]
    h12 = P.lam[i, 2] + P.lam[i, 1] * c2
    M[0, 0] = P.lam[i, 0] + 2.0 * P.lam[i, 1] * c2
    M[0, 1] = h12
    M[1, 0] = h12
    M[1, 1] = P.lam[i, 2]


@law
def coriolis(P, i, q, qd, C, f):
    """Coriolis matrix of robot i (docs/model.md eq. (5.1))."""
    hs = P.lam[i, 1] * f[1]
    C[0, 0] = -hs * qd[1]
    C[0, 1] = -hs * (qd[0] + qd[1])
    C[1, 0] = hs * qd[0]
    C[1, 1] = 0.0


@law
def gravity(P, i, q, G, f):
    """Gravity vector of robot i (docs/model.md eq. (5.1))."""
    g2 = P.g * P.lam[i, 4] * f[3]
    G[0] = P.g * P.lam[i, 3] * f[0] + g2
    G[1] = g2


@law
def solve(P, i, M, b, x):
    """Closed-form 2 x 2 solve."""
    inv_det = 1.0 / (M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0])
    x[0] = (M[1, 1] * b[0] - M[0, 1] * b[1]) * inv_det
    x[1] = (M[0, 0] * b[1] - M[1, 0] * b[0]) * inv_det


def paper_parameters(kind: str = "true", n: int = 10) -> dict[str, NDArray[np.float64]]:
    r"""Physical parameters of the paper scenario (Table 1 "true", Table 2 "nominal", docs/model.md §9).

    True: :math:`m_{i1}=1+0.05(i-1)`, :math:`m_{i2}=0.8+0.04(i-1)`, :math:`l_{i1}=0.6+0.02(i-1)`,
    :math:`l_{i2}=0.5+0.02(i-1)`, :math:`\chi=l/2`. Nominal: :math:`\bar m=0.8m`, :math:`\bar l=l`,
    :math:`\bar\chi=0.9\chi`.
    """
    if kind not in ("true", "nominal"):
        raise ConfigError(f"paper_parameters: kind = {kind!r}, expected 'true' or 'nominal'")
    i = np.arange(n, dtype=float)
    m1, m2 = 1.0 + 0.05 * i, 0.8 + 0.04 * i
    l1, l2 = 0.6 + 0.02 * i, 0.5 + 0.02 * i
    chi1, chi2 = l1 / 2, l2 / 2
    if kind == "nominal":
        m1, m2, chi1, chi2 = 0.8 * m1, 0.8 * m2, 0.9 * chi1, 0.9 * chi2
    return {"m1": m1, "m2": m2, "l1": l1, "l2": l2, "chi1": chi1, "chi2": chi2}


class TwoLinkArm(Robot):
    r"""N two-link arms in the :math:`\lambda` parameters.

    Parameters
    ----------
    lam : array_like, shape (N, 5)
        :math:`\lambda_1..\lambda_5` per robot.
    g : float
        Gravitational acceleration (m/s^2); the paper's "gravitational torque g" is this constant.
    """

    kind = "two_link"
    dof = 2
    n_features = 4
    Config = TwoLinkConfig
    laws: ClassVar[dict[str, Any]] = {"features": features, "mass": mass, "coriolis": coriolis, "gravity": gravity,
                                      "solve": solve}

    def __init__(self, lam: ArrayLike, g: float = 9.8) -> None:
        lam = np.atleast_2d(np.asarray(lam, dtype=float))
        if lam.ndim != 2 or lam.shape[1] != 5:
            raise ConfigError(f"TwoLinkArm: lam must have shape (N, 5), got {lam.shape}")
        if not np.all(np.isfinite(lam)):
            raise ConfigError("TwoLinkArm: lam contains a non-finite value")
        # Property 1: det M = l1 l3 - l3^2 - l2^2 cos^2 q2 > 0 for all q2, and M_22 = l3 > 0
        det_min = lam[:, 0] * lam[:, 2] - lam[:, 2] ** 2 - lam[:, 1] ** 2
        bad = np.flatnonzero((det_min <= 0) | (lam[:, 2] <= 0))
        if bad.size:
            i = int(bad[0])
            raise ConfigError(
                f"TwoLinkArm: robot {i} has lambda = {lam[i].tolist()}, for which M(q) is not positive "
                f"definite for every q (need lambda3 > 0 and lambda1*lambda3 - lambda3^2 - lambda2^2 > 0, "
                f"got {det_min[i]:.4g})")
        self.lam = np.ascontiguousarray(lam)
        self.g = float(g)
        self.n_robots = lam.shape[0]

    def params(self) -> TwoLinkParams:
        return TwoLinkParams(self.lam, self.g)

    @classmethod
    def from_physical(cls, m1: ArrayLike, m2: ArrayLike, l1: ArrayLike, l2: ArrayLike,
                      chi1: ArrayLike, chi2: ArrayLike, g: float = 9.8) -> TwoLinkArm:
        r"""Build from masses ``m``, lengths ``l`` and centre-of-mass distances ``chi`` (docs/model.md §5.1).

        :math:`\lambda_1=m_1\chi_1^2+m_2(l_1^2+\chi_2^2)+I_1+I_2`, :math:`\lambda_2=m_2l_1\chi_2`,
        :math:`\lambda_3=m_2\chi_2^2+I_2`, :math:`\lambda_4=m_1\chi_1+m_2l_1`, :math:`\lambda_5=m_2\chi_2`,
        :math:`I_k=\tfrac13m_kl_k^2` (the paper's formula, kept for fidelity). Scalars or arrays of length N.
        """
        arrs = np.broadcast_arrays(*(np.atleast_1d(np.asarray(a, dtype=float))
                                     for a in (m1, m2, l1, l2, chi1, chi2)))
        m1_, m2_, l1_, l2_, c1, c2 = arrs
        for name, a in zip(PHYSICAL_KEYS, arrs, strict=True):
            bad = np.flatnonzero(~np.isfinite(a) | (a <= 0))
            if bad.size:
                raise RuleError(name, f"= {a[bad[0]]} for robot {bad[0] + 1}: expected a finite value > 0")
        I1, I2 = m1_ * l1_**2 / 3.0, m2_ * l2_**2 / 3.0
        lam = np.stack([
            m1_ * c1**2 + m2_ * (l1_**2 + c2**2) + I1 + I2,
            m2_ * l1_ * c2,
            m2_ * c2**2 + I2,
            m1_ * c1 + m2_ * l1_,
            m2_ * c2,
        ], axis=-1)
        return cls(lam, g=g)

    @classmethod
    def from_config(cls, cfg: TwoLinkConfig, n_robots: int, g: float) -> TwoLinkArm:
        """Build N arms from a validated table (each key: 1 or N values)."""
        cols = [np.broadcast_to(np.asarray(getattr(cfg, k), float), (n_robots,)) for k in PHYSICAL_KEYS]
        return cls.from_physical(*cols, g=g)

    @classmethod
    def from_table(cls, table: dict[str, Sequence[float]], g: float = 9.8) -> TwoLinkArm:
        """Build from a mapping with the keys ``m1 m2 l1 l2 chi1 chi2`` (lists of length N)."""
        return cls.from_physical(*(table[k] for k in PHYSICAL_KEYS), g=g)

    def __repr__(self) -> str:
        return f"TwoLinkArm(n_robots={self.n_robots}, g={self.g})"


def register(registry: Any) -> None:
    registry.register_robot(TwoLinkArm)
