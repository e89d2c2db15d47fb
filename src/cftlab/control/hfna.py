r"""HFNA local control layer, paper eq. (6) (spec §6.2-6.4).

With :math:`a=m_3/n_3-m_4/n_4` and every power taken with the parity rule of spec §1:

.. math::
    D_i&=\eta_0+\sigma_0\hat e_i^{\,a},\quad w_i=D_i^{-1}\circ\dot{\hat e}_i,\quad
    \hat s_i=\hat e_i+w_i^{\,n_4/m_4},\quad \Gamma_i=-\sigma_0 a\,\hat e_i^{\,a-1}\\
    \delta_i&=\sigma_4\hat s_i^{\,m_3/n_3}+\eta_4\hat s_i^{\,m_4/n_4}\\
    \tau_{i,2}&=C_{i0}\dot q_i+G_{i0}+H_{i0}\big[\hat a_i-D_i^{-1}\circ\Gamma_i\circ\dot{\hat e}_i^{\circ2}
        -\tfrac{m_4}{n_4}D_i^{\circ2}\circ w_i^{(2m_4-n_4)/m_4}-\delta_i\big]\\
    \tau_{i,1}&=-\hat K_i^{\mathsf T}\varphi_i(z_i)-(\beta_i+\hat\varpi_i)\,\mathrm{sgn}(\hat s_i),\qquad
    \tau_i=\tau_{i,1}+\tau_{i,2}\\
    \dot{\hat K}_i&=\alpha_1\varphi_i\hat s_i^{\mathsf T},\qquad \dot{\hat\varpi}_i=\alpha_2\|\hat s_i\|_1

Errors (spec §6.1): :math:`\hat e_i=q_i-r_i-\hat x_i`, :math:`\dot{\hat e}_i=\dot q_i-\hat v_i`; NN input
:math:`z_i=\mathrm{col}(q_i,\dot q_i)`. ``sgn`` is ``tanh(s/0.05)`` by default (spec §10).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError
from ..powers import OddPower, smooth_sign
from .rbf import RBFNetwork

__all__ = ["HFNAController", "LocalSignals"]

Arr = NDArray[np.float64]


@dataclass
class LocalSignals:
    """Internal signals of the local layer for one evaluation (all shape ``(..., N, d)`` unless noted)."""

    e_hat: Arr
    ed_hat: Arr
    s: Arr
    tau1: Arr
    tau2: Arr
    tau: Arr
    phi: Arr      # (..., N, m)
    nn: Arr       # K_hat^T phi


def check_rbf_input(rbf: RBFNetwork, dof: int) -> None:
    """The NN input is z = col(q, qd): the RBF network must take 2 d inputs."""
    if rbf.n_inputs != 2 * dof:
        raise ConfigError(f"controller.rbf: input size {rbf.n_inputs} != 2*d = {2 * dof} (z = col(q, qd))")


def _odd_int(name: str, v: object) -> int:
    if isinstance(v, bool) or not isinstance(v, int | float) or float(v) != int(v) or int(v) < 1 or int(v) % 2 == 0:
        raise ConfigError(f"controller.{name} = {v!r}: expected a positive odd integer (paper, Lemma 1)")
    return int(v)


class HFNAController:
    """Gains of eq. (6); checks the conditions of spec §6.2 and the singularity condition of §11.2 on build.

    Parameters
    ----------
    sigma0, eta0, sigma4, eta4 : float
        Sliding-surface and reaching gains (> 0).
    m3, n3, m4, n4 : int
        Positive odd integers with ``m4 < n4 < 2 m4`` (non-singular TSM) and
        ``m3/n3 >= 1 + m4/n4`` (so that ``Gamma_i`` is not singular at ``e_hat = 0``, spec §11.2).
    beta : float or array_like (N,)
        Robust gain ``beta_i`` (condition (16)).
    alpha1, alpha2 : float
        Adaptation rates of ``K_hat`` and ``varpi_hat`` (>= 0; 0 freezes the law).
    rbf : RBFNetwork
        The network; its input dimension must be ``2 d`` (``z = col(q, qd)``).
    sign : {"tanh", "sat", "sign"}
        Implementation of ``sgn(s_hat)`` in ``tau_1``.
    boundary_layer : float
        Width of the tanh/sat boundary layer.
    leakage : float
        Optional sigma-modification ``-leakage * (K_hat, varpi_hat)`` in the update laws (0 = paper).
    compensation : bool
        False disables the neural and adaptive part (``K_hat = 0``, ``varpi_hat = 0``): the
        ``ft-no-compensation`` comparison of Fig. 11a (spec §9.3).
    """

    def __init__(self, *, sigma0: float = 1.0, eta0: float = 1.0, sigma4: float = 1.0, eta4: float = 1.0,
                 m3: int = 9, n3: int = 5, m4: int = 7, n4: int = 9, beta: float | ArrayLike = 50.0,
                 alpha1: float = 0.1, alpha2: float = 1.01, rbf: RBFNetwork | None = None,
                 sign: Literal["tanh", "sat", "sign"] = "tanh", boundary_layer: float = 0.05,
                 leakage: float = 0.0, compensation: bool = True) -> None:
        for name, v in (("sigma0", sigma0), ("eta0", eta0), ("sigma4", sigma4), ("eta4", eta4)):
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"controller.{name} = {v}: expected > 0")
        for name, v in (("alpha1", alpha1), ("alpha2", alpha2), ("leakage", leakage)):
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"controller.{name} = {v}: expected >= 0")
        m3, n3, m4, n4 = (_odd_int(k, v) for k, v in (("m3", m3), ("n3", n3), ("m4", m4), ("n4", n4)))
        if not m4 < n4:
            raise ConfigError(f"controller.m4 = {m4}: expected m4 < n4 = {n4} (non-singular TSM, spec §6.2)")
        if not n4 < 2 * m4:
            raise ConfigError(f"controller.n4 = {n4}: expected n4 < 2*m4 = {2 * m4} (non-singular TSM, spec §6.3)")
        if not m3 > n3:
            raise ConfigError(f"controller.m3 = {m3}: expected m3 > n3 = {n3} (spec §6.4)")
        a = Fraction(m3, n3) - Fraction(m4, n4)
        if a < 1:
            raise ConfigError(
                f"controller.m3/n3 = {m3}/{n3}: expected m3/n3 >= 1 + m4/n4 = {1 + Fraction(m4, n4)} so that "
                f"Gamma_i = -sigma0*a*e^(a-1) is not singular at e_hat = 0 (a = {a}, spec §11.2)")
        if sign not in ("tanh", "sat", "sign"):
            raise ConfigError(f"controller.sign = {sign!r}: expected 'tanh', 'sat' or 'sign'")
        if not (math.isfinite(boundary_layer) and boundary_layer > 0):
            raise ConfigError(f"controller.boundary_layer = {boundary_layer}: expected > 0")
        b = np.asarray(beta, dtype=float)
        if not np.all(np.isfinite(b) & (b >= 0)):
            raise ConfigError(f"controller.beta = {b.tolist()}: expected >= 0")
        self.sigma0, self.eta0, self.sigma4, self.eta4 = map(float, (sigma0, eta0, sigma4, eta4))
        self.m3, self.n3, self.m4, self.n4 = m3, n3, m4, n4
        self.beta = b
        self.alpha1, self.alpha2, self.leakage = float(alpha1), float(alpha2), float(leakage)
        self.rbf = rbf if rbf is not None else RBFNetwork.diagonal_grid(10, 4)
        self.sign, self.boundary_layer, self.compensation = sign, float(boundary_layer), bool(compensation)
        # parity-rule powers (spec §1)
        self.a = float(a)
        self.p_a = OddPower(a)                                   # 46/45: even numerator -> |e|^a
        self.p_a1 = OddPower(a - 1)                              # 1/45: sig
        self.p_w = OddPower(Fraction(n4, m4))                    # 9/7: sig
        self.p_N = OddPower(Fraction(n4 - m4, m4))               # 2/7: even -> |w|^(2/7)
        self.p_eq = OddPower(Fraction(2 * m4 - n4, m4))          # 5/7: sig
        self.p_hi = OddPower(Fraction(m3, n3))                   # 9/5
        self.p_lo = OddPower(Fraction(m4, n4))                   # 7/9
        if self.p_a.signed:  # cannot happen for odd integers; kept as a guard for the D_i > 0 argument
            raise ConfigError(f"controller: a = {a} has an odd numerator, so D_i = eta0 + sigma0*e^a can vanish")

    @property
    def n_neurons(self) -> int:
        return self.rbf.n_neurons

    def check_dims(self, n_robots: int, dof: int) -> None:
        """Raise if the RBF input size or the per-robot ``beta`` do not fit N robots with d joints."""
        check_rbf_input(self.rbf, dof)
        if self.beta.ndim and self.beta.shape != (n_robots,):
            raise ConfigError(f"controller.beta: expected a scalar or {n_robots} values, got {self.beta.shape}")

    def sliding(self, e: Arr, ed: Arr) -> tuple[Arr, Arr, Arr]:
        """``(s_hat, D, w)`` of spec §6.2."""
        D = self.eta0 + self.sigma0 * self.p_a(e)
        w = ed / D
        return e + self.p_w(w), D, w

    def control(self, q: Arr, qd: Arr, xh: Arr, vh: Arr, ah: Arr, K: Arr, varpi: Arr, r: Arr,
                H0: tuple[Arr, ...], C0qd: Arr, G0: Arr, matvec) -> LocalSignals:
        """Torque of eq. (6) from the measured state, the estimates and the nominal model terms."""
        e = q - r - xh
        ed = qd - vh
        s, D, w = self.sliding(e, ed)
        Gam = -self.sigma0 * self.a * self.p_a1(e)
        delta = self.sigma4 * self.p_hi(s) + self.eta4 * self.p_lo(s)
        inner = ah - Gam * ed * ed / D - (self.m4 / self.n4) * D * D * self.p_eq(w) - delta
        tau2 = C0qd + G0 + matvec(H0, inner)
        z = np.concatenate([q, qd], axis=-1)
        phi = self.rbf.features(z)
        sg = smooth_sign(s, self.sign, self.boundary_layer)
        beta = self.beta if self.beta.ndim == 0 else self.beta[:, None]
        if self.compensation:
            nn = self.rbf.output(K, phi)
            tau1 = -nn - (beta + varpi[..., None]) * sg
        else:
            nn = np.zeros_like(s)
            tau1 = -beta * sg
        return LocalSignals(e, ed, s, tau1, tau2, tau1 + tau2, phi, nn)

    def adaptation(self, sig: LocalSignals, K: Arr, varpi: Arr) -> tuple[Arr, Arr]:
        """``(dK_hat, dvarpi_hat)``: the update laws of eq. (6)."""
        if not self.compensation:
            return np.zeros_like(K), np.zeros_like(varpi)
        dK = self.alpha1 * sig.phi[..., :, None] * sig.s[..., None, :]
        dv = self.alpha2 * np.abs(sig.s).sum(-1)
        if self.leakage:
            dK = dK - self.leakage * K
            dv = dv - self.leakage * varpi
        return dK, dv
