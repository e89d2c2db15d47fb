r"""Distributed fixed-time observer layer, paper eq. (7) (docs/model.md §6.5, Theorem 1).

For robot :math:`i\in\mathscr V_k` the engine forms the locally computable neighbourhood errors
:math:`\Phi^{(r)}_i=\sum_j l_{ij}\xi^{(r)}_j+b_i(\xi^{(r)}_i-\gamma^{(r)}_{0,k})` of the three estimates
:math:`\xi=(\hat x,\hat v,\hat a)` (one sparse product serves all three); this part's law is then, per
component,

.. math::
    \dot\xi^{(r)}_i=\xi^{(r+1)}_i-\sigma_{r+1}\mathrm{sig}(\Phi^{(r)}_i)^{m_1/n_1}
        -\eta_{r+1}\mathrm{sig}(\Phi^{(r)}_i)^{m_2/n_2}\quad(r=0,1),\qquad
    \dot\xi^{(2)}_i=-\sigma_3\mathrm{sig}(\Phi^{(2)}_i)^{m_1/n_1}-\eta_3\mathrm{sig}(\Phi^{(2)}_i)^{m_2/n_2}
        -\varsigma\,\mathrm{sgn}(\Phi^{(2)}_i)

The exponents use ``sig`` (not the odd-power rule): ``m1/n1 = 2`` and ``m2/n2 = 1/2`` are not odd ratios,
and a plain square would destroy the observer (docs/model.md §1).
"""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from ..engine.part import Config, Part, law
from ..errors import RuleError
from .powers import sgn, sigp

__all__ = ["FixedTimeObserver", "ObserverConfig"]

PosFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Gains = Annotated[list[PosFloat], Field(min_length=3, max_length=3)]


class ObserverConfig(Config):
    """Gains and exponents of eq. (7); rules: ``m1/n1 > 1`` and ``0 < m2/n2 < 1`` (condition (8))."""

    sigma: Gains = Field(default_factory=lambda: [8.0, 9.0, 10.0])
    eta: Gains = Field(default_factory=lambda: [8.0, 9.0, 10.0])
    m1: PosFloat = 2
    n1: PosFloat = 1
    m2: PosFloat = 1
    n2: PosFloat = 2
    varsigma: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.0
    period: PosFloat | None = None   # s: the layer runs at these samples (forward Euler; None: continuous, §13)

    @model_validator(mode="after")
    def _exponents(self) -> ObserverConfig:
        if not self.m1 > self.n1:
            raise RuleError("m1", f"m1/n1 = {self.m1}/{self.n1}: expected m1 > n1 (condition (8))")
        if not self.m2 < self.n2:
            raise RuleError("m2", f"m2/n2 = {self.m2}/{self.n2}: expected m2 < n2 (condition (8))")
        return self


class ObserverParams(NamedTuple):
    sigma: NDArray[np.float64]          # sigma_1..3
    eta: NDArray[np.float64]            # eta_1..3
    p_hi: float                         # m1/n1
    p_lo: float                         # m2/n2
    varsigma: float                     # sign-term gain on a_hat (0: off, as in the paper)
    paper_exponents: bool               # p_hi = 2 and p_lo = 1/2: x|x| and sgn(x)sqrt|x|, no pow


@law
def observer_law(P, r, nxt, phi):
    """Derivative of estimate level ``r`` (0: x_hat, 1: v_hat, 2: a_hat) of one component, eq. (7).

    ``nxt`` is the next estimate level (unused for r = 2), ``phi`` the neighbourhood error.
    """
    if P.paper_exponents:
        sq = math.sqrt(abs(phi))
        u = P.sigma[r] * phi * abs(phi) + P.eta[r] * (sq if phi > 0.0 else -sq)
    else:
        u = P.sigma[r] * sigp(phi, P.p_hi) + P.eta[r] * sigp(phi, P.p_lo)
    if r == 2:
        return -u - P.varsigma * sgn(phi)
    return nxt - u


class FixedTimeObserver(Part):
    """The observer layer of eq. (7): state block ``xi`` = col(x_hat, v_hat, a_hat) of shape (3, d) per robot."""

    Config = ObserverConfig
    laws: ClassVar[dict[str, Any]] = {"observer": observer_law}

    def __init__(self, cfg: ObserverConfig | None = None, **kw: Any) -> None:
        self.cfg = cfg if cfg is not None else ObserverConfig(**kw)
        c = self.cfg
        self.sigma, self.eta = tuple(c.sigma), tuple(c.eta)
        self.p_hi, self.p_lo, self.varsigma = c.m1 / c.n1, c.m2 / c.n2, float(c.varsigma)

    def params(self) -> ObserverParams:
        return ObserverParams(np.array(self.sigma, float), np.array(self.eta, float), float(self.p_hi),
                              float(self.p_lo), self.varsigma, self.p_hi == 2.0 and self.p_lo == 0.5)
