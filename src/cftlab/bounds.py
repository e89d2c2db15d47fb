r"""Settling-time bounds of fixed-time stability (docs/model.md §3, §7, §8).

All bounds are for a Lyapunov function with :math:`\dot V\le-\sigma V^{p}-\eta V^{q}`, :math:`p>1>q>0`
(Lemma 1 of the paper, after Zuo et al. 2018 / Polyakov 2012):

* ``"classical"`` (split at V = 1, [L]): :math:`T\le\frac{1}{\sigma(p-1)}+\frac{1}{\eta(1-q)}`.
* ``"theta"`` (the paper's less conservative variant for :math:`\theta=\frac{p-1}{1-q}\le1`, [R] docs/model.md §3):
  :math:`T\le\frac{1}{\sigma(p-1)}+\frac{\arctan\sqrt{\sigma/\eta}}{(1-q)\sqrt{\sigma\eta}}`.
* ``"exact"`` (least upper bound, Aldana-López et al. 2019, [L]):
  :math:`T^*=\int_0^\infty\frac{dV}{\sigma V^p+\eta V^q}=\frac{1}{\eta}\big(\frac{\eta}{\sigma}\big)^{\mu}
  \frac{\pi}{(p-q)\sin(\pi\mu)}`, :math:`\mu=\frac{1-q}{p-q}`.

The paper's numbers: :math:`T_e=0.38` s (eq. (15)), :math:`T_l=9.36` s (eq. (26)), :math:`T_f=9.74` s. The
value 9.36 s is reproduced only by keeping the :math:`\eta` (low-power) term of each phase of the local
layer (docs/model.md §8.1) — the ``"paper"`` convention below; the ``"classical"`` convention adds both terms of
each phase and gives 11.56 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from .errors import ConfigError

__all__ = ["Phase", "local_phases", "local_time", "observer_phase", "observer_time", "paper_times",
           "settling_time"]

Method = Literal["classical", "theta", "exact"]


def _check(sigma: float, eta: float, p: float, q: float) -> None:
    for name, v in (("sigma", sigma), ("eta", eta)):
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"settling_time: {name} = {v}, expected > 0")
    if not (math.isfinite(p) and p > 1):
        raise ConfigError(f"settling_time: p = {p}, expected p > 1")
    if not (math.isfinite(q) and 0 < q < 1):
        raise ConfigError(f"settling_time: q = {q}, expected 0 < q < 1")


def theta(p: float, q: float) -> float:
    r""":math:`\theta=\frac{p-1}{1-q}`, the paper's
    :math:`\frac{\gamma_2(\ell_1-\gamma_1)}{\gamma_1(\gamma_2-\ell_2)}`."""
    return (p - 1.0) / (1.0 - q)


def settling_time(sigma: float, eta: float, p: float, q: float, method: Method = "classical") -> float:
    r"""Upper bound of the settling time for :math:`\dot V\le-\sigma V^p-\eta V^q` (docs/model.md §3).

    Parameters
    ----------
    sigma, eta : float
        Gains > 0 of the high (``p > 1``) and low (``0 < q < 1``) power.
    p, q : float
        Exponents (``l1/g1`` and ``l2/g2`` in Lemma 1).
    method : {"classical", "theta", "exact"}
        ``"classical"``: :math:`1/(\sigma(p-1))+1/(\eta(1-q))` (Lemma 1, [L]).
        ``"theta"``: :math:`1/(\sigma(p-1))+\arctan(\sqrt{\sigma/\eta})/((1-q)\sqrt{\sigma\eta})`, valid
        only for :math:`\theta=(p-1)/(1-q)\le1` (docs/model.md §3, [R]); raises otherwise.
        ``"exact"``: the least upper bound :math:`\int_0^\infty dV/(\sigma V^p+\eta V^q)` in closed form
        (Aldana-López et al. 2019).

    Examples
    --------
    >>> settling_time(1, 1, 1.5, 0.5), round(settling_time(1, 1, 1.5, 0.5, "exact"), 6)
    (4.0, 3.141593)
    """
    _check(sigma, eta, p, q)
    if method == "classical":
        return 1.0 / (sigma * (p - 1.0)) + 1.0 / (eta * (1.0 - q))
    if method == "theta":
        th = theta(p, q)
        if th > 1.0 + 1e-12:
            raise ConfigError(f"settling_time(method='theta'): theta = (p-1)/(1-q) = {th:.6g} > 1; "
                              "the arctan bound needs theta <= 1 (use 'classical' or 'exact')")
        return 1.0 / (sigma * (p - 1.0)) + math.atan(math.sqrt(sigma / eta)) / ((1.0 - q) * math.sqrt(sigma * eta))
    if method == "exact":
        mu = (1.0 - q) / (p - q)
        return (1.0 / eta) * (eta / sigma) ** mu * math.pi / ((p - q) * math.sin(math.pi * mu))
    raise ConfigError(f"settling_time: method = {method!r}, expected 'classical', 'theta' or 'exact'")


@dataclass(frozen=True)
class Phase:
    r"""One fixed-time phase :math:`\dot V\le-\sigma V^p-\eta V^q` with the terms of its classical bound."""

    name: str
    sigma: float
    eta: float
    p: float
    q: float
    source: str

    @property
    def high_term(self) -> float:
        """:math:`1/(\\sigma(p-1))`: time from V = infinity to V = 1."""
        return 1.0 / (self.sigma * (self.p - 1.0))

    @property
    def low_term(self) -> float:
        """:math:`1/(\\eta(1-q))`: time from V = 1 to V = 0."""
        return 1.0 / (self.eta * (1.0 - self.q))

    @property
    def theta(self) -> float:
        return theta(self.p, self.q)

    def bound(self, method: Method = "classical") -> float:
        return settling_time(self.sigma, self.eta, self.p, self.q, method)


def observer_phase(scenario: Any) -> Phase:
    r"""Observer layer, eqs. (13)-(15): :math:`\dot V\le-\sigma_{\min}V^{m_1/n_1}-\eta_{\min}V^{m_2/n_2}`."""
    o = scenario.observer
    return Phase("observer", min(o.sigma), min(o.eta), o.m1 / o.n1, o.m2 / o.n2,
                 "eq. (15): T_e = n1/(sigma_min (m1 - n1)) + n2/(eta_min (n2 - m2))")


def observer_time(scenario: Any, method: Method = "classical") -> float:
    r""":math:`\mathscr T_e=\frac{n_1}{\sigma_{\min}(m_1-n_1)}+\frac{n_2}{\eta_{\min}(n_2-m_2)}` (eq. (15); 0.375 s)."""
    return observer_phase(scenario).bound(method)


def local_phases(scenario: Any) -> tuple[Phase, Phase]:
    r"""Reaching (eq. (24)-(25)) and sliding (docs/model.md §6.2) phases of the local layer.

    Reaching: :math:`\dot V\le-\sigma_4 2^{\frac{m_3+n_3}{2n_3}}V^{\frac{m_3+n_3}{2n_3}}
    -\eta_4 2^{\frac{m_4+n_4}{2n_4}}V^{\frac{m_4+n_4}{2n_4}}` (paper, scalar-type); sliding:
    :math:`\dot{\hat e}=-\sigma_0\hat e^{m_3/n_3}-\eta_0\hat e^{m_4/n_4}` (direct exponents).
    """
    c = scenario.controller
    need = ("sigma0", "eta0", "sigma4", "eta4", "m3", "n3", "m4", "n4")
    if not all(hasattr(c, k) for k in need):
        raise ConfigError(f"controller.kind = {c.kind!r}: the local layer's settling-time bounds are those of the "
                          "HFNA law, eq. (24)-(26) (kinds hfna, ft-no-compensation, smc-sign); this controller has no "
                          f"{', '.join(k for k in need if not hasattr(c, k))}")
    p_r = (c.m3 + c.n3) / (2 * c.n3)
    q_r = (c.m4 + c.n4) / (2 * c.n4)
    reach = Phase("reaching", c.sigma4 * 2**p_r, c.eta4 * 2**q_r, p_r, q_r,
                  "eq. (24)-(25): 2n3/(sigma4 2^((m3+n3)/(2n3)) (m3-n3)) + 2n4/(eta4 2^((m4+n4)/(2n4)) (n4-m4))")
    slide = Phase("sliding", c.sigma0, c.eta0, c.m3 / c.n3, c.m4 / c.n4,
                  "docs/model.md §6.2: n3/(sigma0 (m3-n3)) + n4/(eta0 (n4-m4))")
    return reach, slide


def local_time(scenario: Any, convention: Literal["paper", "classical"] = "paper") -> float:
    r"""Settling-time bound :math:`\mathscr T_l` of the local layer (eq. (26), docs/model.md §8.1).

    ``"paper"``: only the :math:`\eta` (low-power, larger) term of each phase,
    :math:`\frac{n_4}{\eta_0(n_4-m_4)}+\frac{2n_4}{\eta_4 2^{(m_4+n_4)/(2n_4)}(n_4-m_4)}` = 9.3603 s, the one
    decomposition that reproduces the printed 9.36 s. ``"classical"``: both terms of both phases
    (= 11.558 s for the paper's gains), the bound that the reconstructed design supports.
    """
    reach, slide = local_phases(scenario)
    if convention == "paper":
        return reach.low_term + slide.low_term
    if convention == "classical":
        return reach.bound("classical") + slide.bound("classical")
    raise ConfigError(f"local_time: convention = {convention!r}, expected 'paper' or 'classical'")


def paper_times(scenario: Any) -> dict[str, dict[str, float]]:
    r""":math:`\mathscr T_e,\mathscr T_l,\mathscr T_f=\mathscr T_e+\mathscr T_l` (Remark 8) under both conventions.

    Also the least upper bounds (``"exact"``) of each phase for reference.
    """
    te = observer_time(scenario, "classical")
    out = {}
    for conv in ("paper", "classical"):
        tl = local_time(scenario, conv)  # type: ignore[arg-type]
        out[conv] = {"T_e": te, "T_l": tl, "T_f": te + tl}
    reach, slide = local_phases(scenario)
    te_x = observer_phase(scenario).bound("exact")
    tl_x = reach.bound("exact") + slide.bound("exact")
    out["exact"] = {"T_e": te_x, "T_l": tl_x, "T_f": te_x + tl_x}
    return out
