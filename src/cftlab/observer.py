r"""Distributed fixed-time observer layer, paper eq. (7) (spec §6.5, Theorem 1 in §7).

For robot :math:`i\in\mathscr V_k` with the locally computable neighbourhood errors
:math:`\Phi^x_i=\sum_j a_{ij}(\hat x_i-\hat x_j)+b_i(\hat x_i-x_{0,k})` (and :math:`\Phi^v,\Phi^a` alike):

.. math::
    \dot{\hat x}_i&=\hat v_i-\sigma_1\mathrm{sig}(\Phi^x_i)^{m_1/n_1}-\eta_1\mathrm{sig}(\Phi^x_i)^{m_2/n_2}\\
    \dot{\hat v}_i&=\hat a_i-\sigma_2\mathrm{sig}(\Phi^v_i)^{m_1/n_1}-\eta_2\mathrm{sig}(\Phi^v_i)^{m_2/n_2}\\
    \dot{\hat a}_i&=-\sigma_3\mathrm{sig}(\Phi^a_i)^{m_1/n_1}-\eta_3\mathrm{sig}(\Phi^a_i)^{m_2/n_2}
        -\varsigma\,\mathrm{sgn}(\Phi^a_i)

The exponents are applied with ``sig`` (not the odd-power rule): ``m1/n1 = 2`` and ``m2/n2 = 1/2`` are not
odd ratios and a plain square would destroy the observer (spec §1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .errors import ConfigError

__all__ = ["FixedTimeObserver", "graph_apply"]

Arr = NDArray[np.float64]


def graph_apply(M: sp.csr_matrix, X: Arr) -> Arr:
    """``(M kron I) X`` for X of shape ``(..., N, d)``: sparse product over the robot axis."""
    if X.ndim == 2:
        return M @ X
    lead = X.shape[:-2]
    N, d = X.shape[-2:]
    Y = np.moveaxis(X, -2, 0).reshape(N, -1)
    return np.moveaxis((M @ Y).reshape((N, *lead, d)), 0, -2)


def _fast_sig(x: Arr, p: float) -> Arr:
    if p == 2.0:
        return x * np.abs(x)
    if p == 0.5:
        return np.sign(x) * np.sqrt(np.abs(x))
    if p == 1.0:
        return x
    return np.sign(x) * np.abs(x) ** p


class FixedTimeObserver:
    """Gains and exponents of eq. (7).

    Parameters
    ----------
    sigma, eta : sequence of 3 floats
        ``(sigma_1, sigma_2, sigma_3)`` and ``(eta_1, eta_2, eta_3)``, all > 0.
    m1, n1, m2, n2 : float
        Exponents with ``m1/n1 > 1`` and ``0 < m2/n2 < 1`` (conditions (8)-(9), spec §7).
    varsigma : float
        Optional sign term on the acceleration estimate (0 disables it; exact convergence of
        ``a_hat`` needs it above the leader jerk bound, spec §6.5).
    """

    def __init__(self, sigma: Sequence[float] = (8.0, 9.0, 10.0), eta: Sequence[float] = (8.0, 9.0, 10.0),
                 m1: float = 2, n1: float = 1, m2: float = 1, n2: float = 2, varsigma: float = 0.0) -> None:
        sigma, eta = tuple(float(s) for s in sigma), tuple(float(e) for e in eta)
        for name, g in (("sigma", sigma), ("eta", eta)):
            if len(g) != 3 or not all(math.isfinite(v) and v > 0 for v in g):
                raise ConfigError(f"observer.{name} = {list(g)}: expected three positive gains")
        for name, v in (("m1", m1), ("n1", n1), ("m2", m2), ("n2", n2)):
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"observer.{name} = {v}: expected a positive number")
        if not m1 / n1 > 1:
            raise ConfigError(f"observer: m1/n1 = {m1}/{n1} must be > 1 (condition (8))")
        if not m2 / n2 < 1:
            raise ConfigError(f"observer: m2/n2 = {m2}/{n2} must be < 1 (condition (8))")
        if not (math.isfinite(varsigma) and varsigma >= 0):
            raise ConfigError(f"observer.varsigma = {varsigma}: expected >= 0")
        self.sigma, self.eta = sigma, eta
        self.m1, self.n1, self.m2, self.n2 = m1, n1, m2, n2
        self.p_hi, self.p_lo = m1 / n1, m2 / n2
        self.varsigma = float(varsigma)
        self._sig_gain = np.asarray(sigma)[:, None]
        self._eta_gain = np.asarray(eta)[:, None]

    @property
    def sigma_min(self) -> float:
        return min(self.sigma)

    @property
    def eta_min(self) -> float:
        return min(self.eta)

    def derivatives(self, L: sp.csr_matrix, b: Arr, xi: Arr, gamma: Arr) -> Arr:
        """Right-hand side of eq. (7) in stacked form.

        Parameters
        ----------
        L : scipy.sparse.csr_matrix
            Laplacian (spec §2.1).
        b : ndarray, shape (N, 1, 1)
            Pinning gains.
        xi : ndarray, shape (..., N, 3, d)
            ``col(x_hat, v_hat, a_hat)`` per robot.
        gamma : ndarray, shape (N, 3, d)
            ``col(x0, v0, a0)`` of each robot's *own* leader (only used where ``b_i > 0``).

        Returns
        -------
        ndarray, shape (..., N, 3, d)
        """
        shp = xi.shape
        flat = xi.reshape(*shp[:-2], shp[-2] * shp[-1])
        phi = graph_apply(L, flat).reshape(shp) + b * (xi - gamma)
        law = self._sig_gain * _fast_sig(phi, self.p_hi) + self._eta_gain * _fast_sig(phi, self.p_lo)
        out = -law
        out[..., 0:2, :] += xi[..., 1:3, :]
        if self.varsigma:
            out[..., 2, :] -= self.varsigma * np.sign(phi[..., 2, :])
        return out
