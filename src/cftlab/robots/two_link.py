"""Two-link planar arm in a vertical plane, in the paper's lambda parameters (spec §9.1).

The model is the *corrected* one: every trigonometric argument is a joint angle, ``H_12 = H_21 =
lambda_3 + lambda_2 cos q_2``, ``H_22 = lambda_3``, ``C_21 = +lambda_2 sin(q_2) q'_1`` and ``G_1``
uses ``lambda_5`` (the six typos listed in spec §9.1 are not reproduced).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError

__all__ = ["TwoLinkArm", "paper_parameters"]

PHYSICAL_KEYS = ("m1", "m2", "l1", "l2", "chi1", "chi2")


def paper_parameters(kind: str = "true", n: int = 10) -> dict[str, NDArray[np.float64]]:
    r"""Physical parameters of spec §9.2 (Table 1 "true", Table 2 "nominal").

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


class TwoLinkArm:
    r"""N two-link arms, batched (spec §9.1).

    .. math::
        H=\begin{bmatrix}\lambda_1+2\lambda_2c_2&\lambda_3+\lambda_2c_2\\
          \lambda_3+\lambda_2c_2&\lambda_3\end{bmatrix},\;
        C=\begin{bmatrix}-\lambda_2s_2\dot q_2&-\lambda_2s_2(\dot q_1+\dot q_2)\\ \lambda_2s_2\dot q_1&0\end{bmatrix},\;
        G=g\begin{bmatrix}\lambda_4c_1+\lambda_5c_{12}\\ \lambda_5c_{12}\end{bmatrix}

    Parameters
    ----------
    lam : array_like, shape (N, 5)
        :math:`\lambda_1..\lambda_5` per robot.
    g : float
        Gravitational acceleration (m/s^2); the paper's "gravitational torque g" is this constant.
    """

    dof = 2

    def __init__(self, lam: ArrayLike, g: float = 9.8) -> None:
        lam = np.atleast_2d(np.asarray(lam, dtype=float))
        if lam.ndim != 2 or lam.shape[1] != 5:
            raise ConfigError(f"TwoLinkArm: lam must have shape (N, 5), got {lam.shape}")
        if not np.all(np.isfinite(lam)):
            raise ConfigError("TwoLinkArm: lam contains a non-finite value")
        # Property 1: det H = l1 l3 - l3^2 - l2^2 cos^2 q2 > 0 for all q2, and H_22 = l3 > 0
        det_min = lam[:, 0] * lam[:, 2] - lam[:, 2] ** 2 - lam[:, 1] ** 2
        bad = np.flatnonzero((det_min <= 0) | (lam[:, 2] <= 0))
        if bad.size:
            i = int(bad[0])
            raise ConfigError(
                f"TwoLinkArm: robot {i} has lambda = {lam[i].tolist()}, for which H(q) is not positive "
                f"definite for every q (need lambda3 > 0 and lambda1*lambda3 - lambda3^2 - lambda2^2 > 0, "
                f"got {det_min[i]:.4g})")
        self.lam = lam
        self.g = float(g)
        self.n_robots = lam.shape[0]
        self.l1, self.l2, self.l3, self.l4, self.l5 = (lam[:, k].copy() for k in range(5))
        self._gl4, self._gl5 = self.g * self.l4, self.g * self.l5

    @classmethod
    def from_physical(cls, m1: ArrayLike, m2: ArrayLike, l1: ArrayLike, l2: ArrayLike,
                      chi1: ArrayLike, chi2: ArrayLike, g: float = 9.8) -> TwoLinkArm:
        r"""Build from masses ``m``, lengths ``l`` and centre-of-mass distances ``chi`` (spec §9.1).

        :math:`\lambda_1=m_1\chi_1^2+m_2(l_1^2+\chi_2^2)+I_1+I_2`, :math:`\lambda_2=m_2l_1\chi_2`,
        :math:`\lambda_3=m_2\chi_2^2+I_2`, :math:`\lambda_4=m_1\chi_1+m_2l_1`, :math:`\lambda_5=m_2\chi_2`,
        :math:`I_k=\tfrac13m_kl_k^2` (the paper's formula, kept for fidelity).
        Scalars or arrays of length N.
        """
        arrs = np.broadcast_arrays(*(np.atleast_1d(np.asarray(a, dtype=float))
                                     for a in (m1, m2, l1, l2, chi1, chi2)))
        m1_, m2_, l1_, l2_, c1, c2 = arrs
        for name, a in zip(PHYSICAL_KEYS, arrs, strict=True):
            bad = np.flatnonzero(~np.isfinite(a) | (a <= 0))
            if bad.size:
                raise ConfigError(f"TwoLinkArm.from_physical: {name}[{bad[0]}] = {a[bad[0]]}, expected > 0")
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
    def from_table(cls, table: dict[str, Sequence[float]], g: float = 9.8) -> TwoLinkArm:
        """Build from a mapping with the keys ``m1 m2 l1 l2 chi1 chi2`` (lists of length N)."""
        return cls.from_physical(*(table[k] for k in PHYSICAL_KEYS), g=g)

    # ------------------------------------------------------------------ model
    def inertia(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Inertia matrix H(q), shape ``(..., N, 2, 2)``."""
        c2 = np.cos(q[..., 1])
        h11 = self.l1 + 2 * self.l2 * c2
        h12 = self.l3 + self.l2 * c2
        h22 = np.broadcast_to(self.l3, h11.shape)
        return np.stack([np.stack([h11, h12], -1), np.stack([h12, h22], -1)], -2)

    def coriolis(self, q: NDArray[np.float64], qd: NDArray[np.float64]) -> NDArray[np.float64]:
        """Coriolis/centrifugal matrix C(q, q'), shape ``(..., N, 2, 2)``."""
        hs = self.l2 * np.sin(q[..., 1])
        c11 = -hs * qd[..., 1]
        c12 = -hs * (qd[..., 0] + qd[..., 1])
        c21 = hs * qd[..., 0]
        c22 = np.zeros_like(c11)
        return np.stack([np.stack([c11, c12], -1), np.stack([c21, c22], -1)], -2)

    def gravity(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gravity vector G(q), shape ``(..., N, 2)``."""
        c12 = np.cos(q[..., 0] + q[..., 1])
        g2 = self.g * self.l5 * c12
        g1 = self.g * self.l4 * np.cos(q[..., 0]) + g2
        return np.stack([g1, g2], -1)

    def terms(self, q: NDArray[np.float64], qd: NDArray[np.float64]
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(H as (h11, h12, h22), C q', G)`` without building 2x2 arrays (hot path)."""
        q1, q2 = q[..., 0], q[..., 1]
        qd1, qd2 = qd[..., 0], qd[..., 1]
        c2, s2 = np.cos(q2), np.sin(q2)
        h12 = self.l3 + self.l2 * c2
        H = (self.l1 + 2 * self.l2 * c2, h12, self.l3)
        hs = self.l2 * s2
        Cq = np.empty(q.shape)
        Cq[..., 0] = -hs * qd2 * (2 * qd1 + qd2)
        Cq[..., 1] = hs * qd1 * qd1
        G = np.empty(q.shape)
        G[..., 1] = self._gl5 * np.cos(q1 + q2)
        G[..., 0] = self._gl4 * np.cos(q1) + G[..., 1]
        return H, Cq, G

    @staticmethod
    def solve(H: tuple[NDArray[np.float64], ...], b: NDArray[np.float64]) -> NDArray[np.float64]:
        """``H^{-1} b`` for H given as ``(h11, h12, h22)`` from :meth:`terms` (closed-form 2x2)."""
        h11, h12, h22 = H
        inv_det = 1.0 / (h11 * h22 - h12 * h12)
        out = np.empty(b.shape)
        out[..., 0] = (h22 * b[..., 0] - h12 * b[..., 1]) * inv_det
        out[..., 1] = (h11 * b[..., 1] - h12 * b[..., 0]) * inv_det
        return out

    @staticmethod
    def matvec(H: tuple[NDArray[np.float64], ...], b: NDArray[np.float64]) -> NDArray[np.float64]:
        """``H b`` for H given as ``(h11, h12, h22)``."""
        h11, h12, h22 = H
        out = np.empty(b.shape)
        out[..., 0] = h11 * b[..., 0] + h12 * b[..., 1]
        out[..., 1] = h12 * b[..., 0] + h22 * b[..., 1]
        return out

    def __repr__(self) -> str:
        return f"TwoLinkArm(n_robots={self.n_robots}, g={self.g})"
