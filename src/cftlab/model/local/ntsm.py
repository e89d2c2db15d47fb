r"""``ntsm``: non-singular terminal sliding mode on the observer errors (docs/model.md §6.6).

Feng, Yu & Man, "Non-singular terminal sliding mode control of rigid manipulators", *Automatica* 38 (2002)
2159-2167: :math:`s=\hat e+\gamma^{-1}\mathrm{sig}(\dot{\hat e})^{p/q}` (``1 < p/q < 2``, finite time, no
fixed-time bound) and
:math:`\tau=C_0\dot q+g_0+M_0(\hat a-\gamma\tfrac{q}{p}\mathrm{sig}(\dot{\hat e})^{2-p/q})-(k+\beta)\,\mathrm{sgn}(s)`.
For odd p, q both powers are sign-preserving. Its table (the top level of ``[controller]`` when chosen,
``[controller.ntsm]`` otherwise) holds ``gamma``, ``p``, ``q``, ``k`` and the reaching law's ``beta``, ``sign`` and
``boundary_layer``; switching a scenario from HFNA to ``ntsm`` carries HFNA's values of these three over
(:func:`cftlab.config.schema.switch_controller`).
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal, NamedTuple

from pydantic import Field, field_validator, model_validator

from ...engine.linalg import computed_torque
from ...engine.part import Config, Part, law
from ...errors import RuleError
from ..powers import MODES, sigp, smooth
from ..signals import Recorded

__all__ = ["NTSMConfig", "NTSMController"]

NonNeg = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class NTSMConfig(Config):
    """Surface and reaching gains (table ``ntsm``): the reaching gain is ``k + beta``."""

    gamma: Annotated[float, Field(gt=0, allow_inf_nan=False)] = 1.0
    p: Annotated[int, Field(gt=0)] = 9
    q: Annotated[int, Field(gt=0)] = 7
    k: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 5.0
    beta: NonNeg | list[NonNeg] = 50.0   # one value (a list is refused when built, naming the key)
    sign: Literal["tanh", "sat", "sign"] = "tanh"
    boundary_layer: Annotated[float, Field(gt=0, allow_inf_nan=False)] = 0.05

    @field_validator("p", "q")
    @classmethod
    def _odd(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError(f"= {v}: expected a positive odd integer")
        return v

    @model_validator(mode="after")
    def _ratio(self) -> NTSMConfig:
        if not 1 < self.p / self.q < 2:
            raise RuleError("p", f"= {self.p}: expected 1 < p/q < 2 (q = {self.q}, non-singular TSM)")
        return self


class NTSMParams(NamedTuple):
    gamma: float
    p_s: float        # p/q
    p_eq: float       # 2 - p/q
    q_over_p: float
    gain: float       # k + beta
    mode: int
    width: float


@law
def control(P, i, t, y, est, nom, own, out):
    """NTSM law for robot i (no controller state; the named arguments: :mod:`cftlab.engine.contract`);
    ``own.work`` holds d scratch."""
    d = y.q.shape[0]
    s, work = out.s, own.work
    for k in range(d):
        s[k] = y.e[k] + sigp(y.ed[k], P.p_s) / P.gamma
        work[k] = est.a[k] - P.gamma * P.q_over_p * sigp(y.ed[k], P.p_eq)
        out.net[k] = 0.0
    computed_torque(nom.M, nom.h, work, out.tau2)
    for k in range(d):
        out.tau1[k] = -P.gain * smooth(s[k], P.mode, P.width)


class NTSMController(Part):
    """Feng-Yu-Man NTSM; no state, no network."""

    Config = NTSMConfig
    laws: ClassVar[dict[str, Any]] = {"control": control}
    signals: ClassVar[dict[str, Recorded]] = {   # no learned part: no eps
        "s": Recorded("NTSM surface s_i = e_hat_i + sig(ed_hat_i)^(p/q) / gamma (Feng, Yu & Man 2002)"),
        "tau1": Recorded("reaching part of the torque, -(k + beta) sgn(s_i)", "force"),
        "tau2": Recorded("equivalent part of the torque on the nominal model", "force"),
    }

    def __init__(self, cfg: NTSMConfig | None = None, *, n_robots: int, dof: int, **kw: Any) -> None:
        self.cfg = c = cfg if cfg is not None else NTSMConfig(**kw)
        self.n_robots, self.dof = n_robots, dof
        if isinstance(c.beta, list):
            raise RuleError("beta", "the ntsm baseline takes one beta for all robots")
        self.beta, self.sign, self.boundary_layer = float(c.beta), c.sign, float(c.boundary_layer)
        self.work_size = dof

    def params(self) -> NTSMParams:
        c = self.cfg
        return NTSMParams(float(c.gamma), c.p / c.q, 2.0 - c.p / c.q, c.q / c.p, c.k + self.beta, MODES[self.sign],
                          self.boundary_layer)


def register(registry: Any) -> None:
    registry.register_controller("ntsm", NTSMController, table="ntsm", doc="Feng, Yu & Man (2002) NTSM")
