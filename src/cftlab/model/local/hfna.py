r"""HFNA local control layer, paper eq. (6) (docs/model.md §6.2-6.4).

With :math:`a=m_3/n_3-m_4/n_4` and every power taken with the parity rule (docs/model.md §1):

.. math::
    D_i&=\eta_0+\sigma_0|\hat e_i|^{a},\quad w_i=D_i^{-1}\circ\dot{\hat e}_i,\quad
    \hat s_i=\hat e_i+\mathrm{sig}(w_i)^{n_4/m_4},\quad \Gamma_i=-\sigma_0 a\,\mathrm{sig}(\hat e_i)^{a-1}\\
    \delta_i&=\sigma_4\mathrm{sig}(\hat s_i)^{m_3/n_3}+\eta_4\mathrm{sig}(\hat s_i)^{m_4/n_4}\\
    \tau_{i,2}&=C_{i0}\dot q_i+g_{i0}+M_{i0}\big[\hat a_i-D_i^{-1}\circ\Gamma_i\circ\dot{\hat e}_i^{\circ2}
        -\tfrac{m_4}{n_4}D_i^{\circ2}\circ\mathrm{sig}(w_i)^{(2m_4-n_4)/m_4}-\delta_i\big]\\
    \tau_{i,1}&=-\hat K_i^{\mathsf T}\varphi_i(z_i)-(\beta_i+\hat\varpi_i)\,\mathrm{sgn}(\hat s_i),\qquad
    \tau_i=\tau_{i,1}+\tau_{i,2}\\
    \dot{\hat K}_i&=\alpha_1\varphi_i y_i^{\mathsf T}-\lambda\hat K_i,\qquad
    \dot{\hat\varpi}_i=\alpha_2\|y_i\|_1-\lambda\hat\varpi_i

(:math:`\lambda` = ``leakage``, 0 in the paper). The adaptation variable :math:`y_i` is :math:`\hat s_i` for
``update_law = "paper"`` and :math:`y_i=H_{i0}^{-1}(N_i\circ\hat s_i)`,
:math:`N_i=\tfrac{n_4}{m_4}|w_i|^{(n_4-m_4)/m_4}\circ D_i^{-1}`, for ``"lyapunov"``, which then also replaces
:math:`\mathrm{sgn}(\hat s_i)` by :math:`\mathrm{sgn}(y_i)` in :math:`\tau_{i,1}` (docs/model.md §6.7). Options
(docs/model.md §6.7): adaptation frozen for :math:`t<t_a` (``adapt_start``, a time or ``"Te"``), and the
projection of :math:`\hat K_i` onto :math:`\|\hat K_i\|_F\le K_{\max}` and of :math:`\hat\varpi_i` onto
:math:`\hat\varpi_i\le\varpi_{\max}`. The projection of :math:`\dot{\hat K}_i` acts when
:math:`\|\hat K_i\|_F^2\ge(1-\epsilon_K)K_{\max}^2` and :math:`\langle\hat K_i,\dot{\hat K}_i\rangle>0`
(``khat_boundary_tol`` :math:`=\epsilon_K`, default 1e-9): the post-step projection leaves
:math:`\|\hat K_i\|_F` at :math:`K_{\max}` to round-off, and with the exact test (:math:`\epsilon_K=0`)
round-off decided at every stage whether the projection acted. For positive odd integers the parities are fixed:
:math:`a` has an even reduced numerator (:math:`|\hat e|^a`, so :math:`D_i>0`), :math:`a-1`, :math:`n_4/m_4`,
:math:`(2m_4-n_4)/m_4`, :math:`m_3/n_3`, :math:`m_4/n_4` odd ones (``sig``), and :math:`(n_4-m_4)/m_4` an even
one; the law uses :math:`\mathrm{sig}(w)^{n_4/m_4}=w|w|^{(n_4-m_4)/m_4}` and
:math:`\mathrm{sig}(w)^{(2m_4-n_4)/m_4}=w/|w|^{(n_4-m_4)/m_4}` (one ``pow`` for both).

The kinds ``ft-no-compensation`` (Fig. 11a: no neural/adaptive part, :math:`\hat K\equiv0`,
:math:`\hat\varpi\equiv0`) and ``smc-sign`` (the exact sign in :math:`\tau_{i,1}`) are this controller with
``compensation = false`` and ``sign = "sign"``.
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Annotated, Any, ClassVar, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, field_validator, model_validator

from ...engine.linalg import computed_torque, spd_solve
from ...engine.part import Config, Part, law
from ...errors import RuleError
from ..powers import MODES, lane_absp, lane_sigp2, smooth
from ..signals import Recorded
from .rbf import RBFConfig, RBFNetwork, RBFParams, features

__all__ = ["HFNAConfig", "HFNAController"]

PosFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0, allow_inf_nan=False)]
PosInt = Annotated[int, Field(gt=0)]


class HFNAConfig(Config):
    """Gains of eq. (6) and the rules they obey (checked here only)."""

    sigma0: PosFloat = 1.0
    eta0: PosFloat = 1.0
    sigma4: PosFloat = 1.0
    eta4: PosFloat = 1.0
    m3: PosInt = 9
    n3: PosInt = 5
    m4: PosInt = 7
    n4: PosInt = 9
    beta: NonNeg | list[NonNeg] = 50.0
    alpha1: NonNeg = 0.1
    alpha2: NonNeg = 1.01
    sign: Literal["tanh", "sat", "sign"] = "tanh"
    boundary_layer: PosFloat = 0.05
    leakage: NonNeg = 0.0
    update_law: Literal["paper", "lyapunov"] = "paper"
    adapt_start: NonNeg | Literal["Te"] = 0.0
    khat_max: PosFloat | None = None
    khat_boundary_tol: Annotated[float, Field(ge=0, lt=1e-3, allow_inf_nan=False)] = 1e-9
    varpi_max: PosFloat | None = None
    rbf: RBFConfig = Field(default_factory=RBFConfig)

    @field_validator("m3", "n3", "m4", "n4")
    @classmethod
    def _odd(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError(f"= {v}: expected a positive odd integer (paper, Lemma 1)")
        return v

    @model_validator(mode="after")
    def _exponents(self) -> HFNAConfig:
        m3, n3, m4, n4 = self.m3, self.n3, self.m4, self.n4
        if not m4 < n4:
            raise RuleError("m4", f"= {m4}: expected m4 < n4 = {n4} (non-singular TSM)")
        if not n4 < 2 * m4:
            raise RuleError("n4", f"= {n4}: expected n4 < 2*m4 = {2 * m4} (non-singular TSM)")
        if Fraction(m3, n3) < 1 + Fraction(m4, n4):
            raise RuleError("m3", f"m3/n3 = {m3}/{n3}: expected m3/n3 >= 1 + m4/n4 = {1 + m4 / n4:.6g} "
                            "(Gamma_i singular at e_hat = 0 otherwise, docs/model.md §6.4)")
        return self


class HFNAParams(NamedTuple):
    sigma0: float
    eta0: float
    sigma4: float
    eta4: float
    a: float              # m3/n3 - m4/n4
    p_n: float            # (n4 - m4)/m4
    p_hi: float           # m3/n3
    p_lo: float           # m4/n4
    alpha1: float
    alpha2: float
    leakage: float
    lyapunov: bool        # update_law = "lyapunov"
    n4m4: float           # n4/m4
    t_adapt: float        # adaptation frozen for t < t_adapt
    khat_max: float       # projection bound of ||K_hat||_F (inf: off)
    khat_on: float        # (1 - khat_boundary_tol) khat_max^2: K_hat counts as on the bound from here
    varpi_max: float      # projection bound of varpi_hat (inf: off)
    mode: int             # sgn implementation: 0 tanh, 1 sat, 2 sign
    width: float          # boundary layer
    compensation: bool    # neural + adaptive part on
    beta: NDArray[np.float64]   # (N,)
    m: int                # neurons
    nk: int               # m d entries of K_hat
    rbf: RBFParams


LANE_VALUES = 4   # per joint from `lanes`: s_hat, N o s_hat, v - a_hat (tau_2's v without a_hat), sgn(s_hat)


@law
def lanes(P, E, ED, OUT, n):
    """The sliding vector and the powers of eq. (6) for n joint entries at once (entries of several robots: SIMD
    lanes). ``E``, ``ED``: e_hat and its derivative; ``OUT[0]`` s_hat (eq. (5)), ``OUT[1]`` N o s_hat,
    ``OUT[2]`` the terms of v other than a_hat, ``OUT[3]`` sgn(s_hat) of the boundary layer (:func:`smooth`).
    Branch-free powers (:func:`lane_absp`) and tanh, so the loop vectorises.
    """
    for j in range(n):
        ek = E[j]
        edk = ED[j]
        ea = lane_absp(ek, P.a)
        D = P.eta0 + P.sigma0 * ea
        w = edk / D
        tw = lane_absp(w, P.p_n)
        sk = ek + w * tw
        OUT[0, j] = sk
        OUT[1, j] = P.n4m4 * tw / D * sk
        gam = -P.sigma0 * P.a * (ea / ek if ek != 0.0 else 0.0)
        hi, lo = lane_sigp2(sk, P.p_hi, P.p_lo)
        OUT[2, j] = (-gam * edk * edk / D - P.p_lo * D * D * (w / tw if w != 0.0 else 0.0)
                     - (P.sigma4 * hi + P.eta4 * lo))
        OUT[3, j] = smooth(sk, P.mode, P.width)


@law
def control(P, i, t, y, est, nom, own, out):
    """Eq. (6) for robot i at time t (the named arguments: :mod:`cftlab.engine.contract`). State ``own.x`` =
    (K_hat row-major (m, d), varpi_hat); ``own.lane`` holds this robot's values from :func:`lanes` (s_hat,
    N o s_hat, the terms of v other than a_hat, sgn(s_hat)).

    ``own.work`` (3d + m + d^2): v of tau_2 then y_i, phi, N o s_hat, a copy of H_i0 for the Cholesky solve.
    """
    q, qd = y.q, y.qd
    c, dc, work, pre = own.x, own.dx, own.work, own.lane
    tau1, tau2, s, nn = out.tau1, out.tau2, out.s, out.net
    M0 = nom.M
    d = q.shape[0]
    m = P.m
    ns = work[d + m:d + m + d]
    for k in range(d):
        s[k] = pre[0, k]
        ns[k] = pre[1, k]
        work[k] = est.a[k] + pre[2, k]
    computed_torque(M0, nom.h, work, tau2)
    if P.compensation:
        features(P.rbf, q, qd, work, d)
        yv = work[:d]
        if P.lyapunov:  # y = H0^-1 (N o s_hat)
            Mc = work[2 * d + m:2 * d + m + d * d].reshape((d, d))
            for k in range(d):
                for j in range(d):
                    Mc[k, j] = M0[k, j]
            spd_solve(Mc, ns, yv, d)
        else:
            for k in range(d):
                yv[k] = s[k]
        vp = c[m * d]
        gain = P.beta[i] + vp
        acc = 0.0
        for k in range(d):
            tk = 0.0
            for j in range(m):
                tk += c[j * d + k] * work[d + j]
            nn[k] = tk
            tau1[k] = -tk - gain * (smooth(yv[k], P.mode, P.width) if P.lyapunov else pre[3, k])
            acc += abs(yv[k])
        if t < P.t_adapt:  # adaptation not started
            for j in range(m * d + 1):
                dc[j] = 0.0
            return
        kk = 0.0
        kd = 0.0
        for j in range(m):
            a1p = P.alpha1 * work[d + j]
            for k in range(d):
                cj = c[j * d + k]
                g = a1p * yv[k] - P.leakage * cj
                dc[j * d + k] = g
                kk += cj * cj
                kd += cj * g
        if kk >= P.khat_on and kd > 0.0:  # projection onto ||K||_F <= khat_max (on the bound to round-off)
            f = kd / kk
            for j in range(m * d):
                dc[j] -= f * c[j]
        dv = P.alpha2 * acc - P.leakage * vp
        dc[m * d] = 0.0 if (vp >= P.varpi_max and dv > 0.0) else dv
    else:
        for k in range(d):
            nn[k] = 0.0
            tau1[k] = -P.beta[i] * pre[3, k]
        for j in range(m * d + 1):
            dc[j] = 0.0


@law
def project(P, i, x, o):
    """Projection method after every step (docs/model.md §6.7): robot i's K_hat (at ``x[o:o + m d]``) back
    onto ||K_hat||_F <= khat_max and varpi_hat (at ``x[o + m d]``) onto varpi_hat <= varpi_max. Returns
    whether it changed anything."""
    nk = P.nk
    moved = False
    acc = 0.0
    for j in range(nk):
        acc += x[o + j] * x[o + j]
    if acc > P.khat_max * P.khat_max:
        f = P.khat_max / math.sqrt(acc)
        for j in range(nk):
            x[o + j] *= f
        moved = True
    if x[o + nk] > P.varpi_max:
        x[o + nk] = P.varpi_max
        moved = True
    return moved


class HFNAController(Part):
    """The paper's local layer; state blocks ``Khat`` (m, d) and ``varpi`` () per robot."""

    Config = HFNAConfig
    laws: ClassVar[dict[str, Any]] = {"control": control, "project": project, "lanes": lanes}
    lane_values = LANE_VALUES
    signals: ClassVar[dict[str, Recorded]] = {
        "s": Recorded("NTSM sliding vector s_hat_i = e_hat_i + sig(D_i^-1 o ed_hat_i)^(n4/m4), eq. (5)"),
        "tau1": Recorded("robust and neural part of the torque, tau_i1 = -K_hat_i^T phi_i - (beta_i + varpi_hat_i) "
                         "sgn(s_hat_i), eq. (6)", "force"),
        "tau2": Recorded("equivalent part of the torque on the nominal model, tau_i2, eq. (6)", "force"),
        "eps": Recorded("RBF approximation error eps_i = F_i - K_hat_i^T phi_i (Fig. 10)", "force"),
    }
    # how its blocks are recorded by default: K_hat (m x d per robot) as its Frobenius norm; simulation.record_khat
    # = true records every "norm" block in full
    record_modes: ClassVar[dict[str, str]] = {"Khat": "norm"}
    state: ClassVar[dict[str, Recorded]] = {
        "Khat": Recorded("RBF weights K_hat_i, eq. (6)", "force", ("neuron", "axis")),
        "Khat_norm": Recorded("Frobenius norm of the RBF weights K_hat (simulation.record_khat = true records K_hat "
                              "itself)", "force"),
        "varpi": Recorded("adaptive bound varpi_hat_i, eq. (6)", "force"),
    }

    def __init__(self, cfg: HFNAConfig | None = None, *, n_robots: int, dof: int, compensation: bool = True,
                 sign: str | None = None, **kw: Any) -> None:
        self.cfg = cfg if cfg is not None else HFNAConfig(**kw)
        c = self.cfg
        self.n_robots, self.dof = n_robots, dof
        self.compensation = bool(compensation)
        self.sign = sign or c.sign
        b = np.asarray(c.beta, dtype=float)
        if b.ndim and b.shape != (n_robots,):
            raise RuleError("beta", f"{b.size} values given; expected a number or {n_robots} values")
        self.beta = np.ascontiguousarray(np.broadcast_to(b, (n_robots,)), dtype=float)
        self.rbf = RBFNetwork.from_config(c.rbf, dof)
        m = self.rbf.n_neurons
        self.blocks = (("Khat", (m, dof)), ("varpi", ()))
        self.a = float(Fraction(c.m3, c.n3) - Fraction(c.m4, c.n4))
        if c.adapt_start == "Te":  # a scenario replaces it by the observer's bound (config.build)
            raise RuleError("adapt_start", '= "Te" needs the observer settling bound T_e: build the controller from '
                            "a scenario, or give a time")
        self.t_adapt = float(c.adapt_start)
        self.projects = self.compensation and (c.khat_max is not None or c.varpi_max is not None)

    @property
    def n_neurons(self) -> int:
        return self.rbf.n_neurons

    def check_rows(self) -> list[tuple[str, str]]:
        """The rules of eq. (6) that ``cftlab check`` lists, with their values (checked by :class:`HFNAConfig`)."""
        c = self.cfg
        return [("controller: m4 < n4 < 2 m4", f"ok ({c.m4} < {c.n4} < {2 * c.m4})"),
                ("controller: m3/n3 >= 1 + m4/n4 (docs/model.md §11.2)",
                 f"ok ({c.m3 / c.n3:.4g} >= {1 + c.m4 / c.n4:.4g})")]

    @property
    def work_size(self) -> int:
        return 3 * self.dof + self.rbf.n_neurons + self.dof * self.dof

    def params(self) -> HFNAParams:
        c = self.cfg
        return HFNAParams(float(c.sigma0), float(c.eta0), float(c.sigma4), float(c.eta4), self.a,
                          (c.n4 - c.m4) / c.m4, c.m3 / c.n3, c.m4 / c.n4, float(c.alpha1), float(c.alpha2),
                          float(c.leakage), c.update_law == "lyapunov", c.n4 / c.m4, self.t_adapt,
                          math.inf if c.khat_max is None else float(c.khat_max),
                          math.inf if c.khat_max is None
                          else (1.0 - float(c.khat_boundary_tol)) * float(c.khat_max) ** 2,
                          math.inf if c.varpi_max is None else float(c.varpi_max), MODES[self.sign],
                          float(c.boundary_layer), self.compensation,
                          self.beta, self.rbf.n_neurons, self.rbf.n_neurons * self.dof, self.rbf.params())


def register(registry: Any) -> None:
    """The paper's controller and its two variants (``ft-no-compensation``, ``smc-sign``): one table of gains,
    :class:`HFNAConfig` (the top level of ``[controller]`` when one of them is chosen, ``[controller.hfna]``
    otherwise)."""
    def kind(compensation: bool, sign: str | None) -> Any:
        def build(common: Any, sub: HFNAConfig, n_robots: int, dof: int) -> HFNAController:
            return HFNAController(sub, n_robots=n_robots, dof=dof, compensation=compensation, sign=sign)
        return build

    for name, b, doc in (("hfna", kind(True, None), "the paper's HFNA local layer, eq. (6)"),
                         ("ft-no-compensation", kind(False, None), "HFNA without the neural/adaptive part"),
                         ("smc-sign", kind(True, "sign"), "HFNA with the exact sign")):
        registry.CONTROLLERS[name] = registry.ControllerSpec(name, b, "hfna", HFNAConfig, doc, __name__)
