r"""Comparison controllers for the local layer, selected by the scenario key ``controller.kind``.

All of them use the same distributed fixed-time observer (eq. (7)) and the same nominal model, so a
comparison isolates the local control law:

* ``"ft-no-compensation"`` — the paper's Fig. 11a comparison: the HFNA fixed-time structure without the
  neural and adaptive deadzone compensation (:math:`\hat K\equiv0`, :math:`\hat\varpi\equiv0`, spec §9.3).
  Built as :class:`~cftlab.control.hfna.HFNAController` with ``compensation=False``.
* ``"smc-sign"`` — HFNA with the exact sign in :math:`\tau_{i,1}` (the chattering case of spec §10).
* ``"pd-consensus"`` — :class:`PDController`: linear distributed PD formation tracking on the observer
  estimates, :math:`\tau_i=C_{i0}\dot q_i+G_{i0}+H_{i0}\hat a_i-k_p\hat e_i-k_d\dot{\hat e}_i`
  (e.g. Ren & Cao, *Distributed Coordination of Multi-agent Networks*, Springer 2011, ch. 5, with the
  leader-state estimator replaced by the paper's observer).
* ``"ntsm"`` — :class:`NTSMController`: the non-singular terminal sliding-mode controller of Feng, Yu & Man,
  "Non-singular terminal sliding mode control of rigid manipulators", *Automatica* 38 (2002) 2159-2167,
  applied to the observer errors: :math:`s=\hat e+\gamma^{-1}\dot{\hat e}^{p/q}` (``1 < p/q < 2``, finite
  time, no fixed-time bound) and
  :math:`\tau=C_0\dot q+G_0+H_0(\hat a-\gamma\tfrac{q}{p}\dot{\hat e}^{2-p/q})-(k+\beta)\,\mathrm{sgn}(s)`.
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..powers import OddPower, smooth_sign
from .hfna import LocalSignals, check_rbf_input
from .rbf import RBFNetwork

__all__ = ["BASELINES", "CONTROLLER_KINDS", "NTSMController", "PDController"]

Arr = NDArray[np.float64]
CONTROLLER_KINDS = ("hfna", "ft-no-compensation", "smc-sign", "pd-consensus", "ntsm")
BASELINES = CONTROLLER_KINDS[1:]


class _NoAdaptation:
    """Mixin: the RBF weights and the adaptive bound stay at zero (the state layout is unchanged)."""

    rbf: RBFNetwork
    beta: Arr = np.asarray(0.0)

    @property
    def n_neurons(self) -> int:
        return self.rbf.n_neurons

    def check_dims(self, n_robots: int, dof: int) -> None:
        check_rbf_input(self.rbf, dof)

    def adaptation(self, sig: LocalSignals, K: Arr, varpi: Arr) -> tuple[Arr, Arr]:
        return np.zeros_like(K), np.zeros_like(varpi)

    def _signals(self, e: Arr, ed: Arr, s: Arr, tau1: Arr, tau2: Arr) -> LocalSignals:
        phi = np.zeros((*e.shape[:-1], self.rbf.n_neurons))
        return LocalSignals(e, ed, s, tau1, tau2, tau1 + tau2, phi, np.zeros_like(e))


class PDController(_NoAdaptation):
    """Linear distributed PD formation tracking on the observer estimates (``pd-consensus``).

    Parameters
    ----------
    kp, kd : float
        Proportional and derivative gains (> 0).
    rbf : RBFNetwork
        Only fixes the (unused) size of the ``Khat`` state block.
    """

    def __init__(self, kp: float = 100.0, kd: float = 20.0, rbf: RBFNetwork | None = None) -> None:
        for name, v in (("kp", kp), ("kd", kd)):
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"controller.pd.{name} = {v}: expected > 0")
        self.kp, self.kd = float(kp), float(kd)
        self.rbf = rbf if rbf is not None else RBFNetwork.diagonal_grid(10, 4)

    def control(self, q: Arr, qd: Arr, xh: Arr, vh: Arr, ah: Arr, K: Arr, varpi: Arr, r: Arr,
                H0: tuple[Arr, ...], C0qd: Arr, G0: Arr, matvec) -> LocalSignals:
        e = q - r - xh
        ed = qd - vh
        tau2 = C0qd + G0 + matvec(H0, ah)
        tau1 = -self.kp * e - self.kd * ed
        return self._signals(e, ed, ed + (self.kp / self.kd) * e, tau1, tau2)


class NTSMController(_NoAdaptation):
    """Non-singular terminal sliding mode (Feng, Yu & Man 2002) on the observer errors (``ntsm``).

    Parameters
    ----------
    gamma : float
        Surface gain in ``s = e + ed^(p/q) / gamma``.
    p, q : int
        Positive odd integers with ``1 < p/q < 2``.
    k : float
        Reaching gain added to ``beta``.
    beta : float
        Robust gain (as in HFNA).
    sign, boundary_layer : as in :class:`~cftlab.control.hfna.HFNAController`.
    """

    def __init__(self, gamma: float = 1.0, p: int = 9, q: int = 7, k: float = 5.0, beta: float = 50.0,
                 sign: Literal["tanh", "sat", "sign"] = "tanh", boundary_layer: float = 0.05,
                 rbf: RBFNetwork | None = None) -> None:
        if not (math.isfinite(gamma) and gamma > 0):
            raise ConfigError(f"controller.ntsm.gamma = {gamma}: expected > 0")
        for name, v in (("p", p), ("q", q)):
            if int(v) != v or v < 1 or int(v) % 2 == 0:
                raise ConfigError(f"controller.ntsm.{name} = {v}: expected a positive odd integer")
        if not 1 < p / q < 2:
            raise ConfigError(f"controller.ntsm.p = {p}: expected 1 < p/q < 2 (q = {q}, non-singular TSM)")
        for name, v in (("k", k), ("beta", beta)):
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"controller.ntsm.{name} = {v}: expected >= 0")
        self.gamma, self.p, self.q, self.k = float(gamma), int(p), int(q), float(k)
        self.beta = np.asarray(float(beta))
        self.sign, self.boundary_layer = sign, float(boundary_layer)
        self.rbf = rbf if rbf is not None else RBFNetwork.diagonal_grid(10, 4)
        self.p_s = OddPower(Fraction(self.p, self.q))
        self.p_eq = OddPower(2 - Fraction(self.p, self.q))

    def control(self, q: Arr, qd: Arr, xh: Arr, vh: Arr, ah: Arr, K: Arr, varpi: Arr, r: Arr,
                H0: tuple[Arr, ...], C0qd: Arr, G0: Arr, matvec) -> LocalSignals:
        e = q - r - xh
        ed = qd - vh
        s = e + self.p_s(ed) / self.gamma
        tau2 = C0qd + G0 + matvec(H0, ah - self.gamma * (self.q / self.p) * self.p_eq(ed))
        tau1 = -(self.k + float(self.beta)) * smooth_sign(s, self.sign, self.boundary_layer)
        return self._signals(e, ed, s, tau1, tau2)
