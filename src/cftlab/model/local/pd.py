r"""``pd-consensus``: linear distributed PD formation tracking on the observer estimates (docs/model.md §6.6).

:math:`\tau_i=C_{i0}\dot q_i+g_{i0}+M_{i0}\hat a_i-k_p\hat e_i-k_d\dot{\hat e}_i` (e.g. Ren & Cao, *Distributed
Coordination of Multi-agent Networks*, Springer 2011, ch. 5, with the leader-state estimator replaced by the
paper's observer); its reported "sliding variable" is :math:`\dot{\hat e}_i+(k_p/k_d)\hat e_i`.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, NamedTuple

from pydantic import Field

from ...engine.linalg import computed_torque
from ...engine.part import Config, Part, law
from ..signals import Recorded

__all__ = ["PDConfig", "PDController"]

PosFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]


class PDConfig(Config):
    """Gains (table ``controller.pd``)."""

    kp: PosFloat = 100.0
    kd: PosFloat = 20.0


class PDParams(NamedTuple):
    kp: float
    kd: float


@law
def control(P, i, t, y, est, nom, own, out):
    """PD law for robot i (no controller state; the named arguments: :mod:`cftlab.engine.contract`)."""
    d = y.q.shape[0]
    computed_torque(nom.M, nom.h, est.a, out.tau2)
    for k in range(d):
        out.tau1[k] = -P.kp * y.e[k] - P.kd * y.ed[k]
        out.s[k] = y.ed[k] + (P.kp / P.kd) * y.e[k]
        out.net[k] = 0.0


class PDController(Part):
    """Linear PD on the observer errors; no state, no network."""

    Config = PDConfig
    laws: ClassVar[dict[str, Any]] = {"control": control}
    work_size = 1
    signals: ClassVar[dict[str, Recorded]] = {   # no learned part: no eps
        "s": Recorded("PD error variable s_i = ed_hat_i + (kp/kd) e_hat_i", "velocity"),
        "tau1": Recorded("PD part of the torque, -kp e_hat_i - kd ed_hat_i", "force"),
        "tau2": Recorded("computed-torque part on the nominal model, C_i0 qd_i + g_i0 + M_i0 a_hat_i", "force"),
    }

    def __init__(self, cfg: PDConfig | None = None, *, n_robots: int, dof: int, **kw: Any) -> None:
        self.cfg = cfg if cfg is not None else PDConfig(**kw)
        self.n_robots, self.dof = n_robots, dof

    def params(self) -> PDParams:
        return PDParams(float(self.cfg.kp), float(self.cfg.kd))


def register(registry: Any) -> None:
    registry.register_controller("pd-consensus", PDController, table="pd", doc="linear distributed PD")
