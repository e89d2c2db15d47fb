"""A controller and a robot written outside the package against the documented contract (docs/howto/extending.md):
a Slotine–Li passivity-based controller, which needs the nominal model's C0 and g0 apart, and a one-joint
pendulum. :func:`register` makes their kinds known, :func:`unregister` removes them again (tests/test_contract.py
does both around its tests, so that no other test sees the two kinds)."""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, NamedTuple

import numpy as np
from pydantic import Field

import cftlab as cft
from cftlab.engine.part import Config, Part
from cftlab.model.robots.base import Robot

Pos = Annotated[float, Field(gt=0, allow_inf_nan=False)]
PosList = list[Annotated[float, Field(gt=0, allow_inf_nan=False)]]


# ------------------------------------------------------------------------------------------------ Slotine–Li
class SlotineLiConfig(Config):
    """Gains of tau = M0 qdd_r + C0 qd_r + g0 - K_D s (table ``controller.slotine_li``)."""

    lam: Pos = 5.0     # Lambda (1/s): the reference velocity qd_r = v_hat - Lambda e_hat
    kd: Pos = 50.0     # K_D (N m s/rad)


class SlotineLiParams(NamedTuple):
    lam: float
    kd: float


@cft.law
def slotine_li(P, i, t, y, est, nom, own, out):
    r"""Slotine & Li (1987), on the observer's estimates: :math:`\dot q_r=\hat v-\Lambda\hat e`,
    :math:`\ddot q_r=\hat a-\Lambda\dot{\hat e}`, :math:`s=\dot q-\dot q_r=\dot{\hat e}+\Lambda\hat e`,
    :math:`\tau=M_0\ddot q_r+C_0(q,\dot q)\dot q_r+g_0-K_Ds` (tau2: the model part, tau1: -K_D s)."""
    d = y.q.shape[0]
    qr_d = own.work[:d]
    qr_dd = own.work[d:2 * d]
    for k in range(d):
        qr_d[k] = est.v[k] - P.lam * y.e[k]
        qr_dd[k] = est.a[k] - P.lam * y.ed[k]
        out.s[k] = y.ed[k] + P.lam * y.e[k]
        out.net[k] = 0.0
    for k in range(d):
        acc = nom.g[k]
        for j in range(d):
            acc += nom.M[k, j] * qr_dd[j] + nom.C[k, j] * qr_d[j]
        out.tau2[k] = acc
        out.tau1[k] = -P.kd * out.s[k]


class SlotineLi(Part):
    """No state; C0 and g0 of the nominal model apart (``nominal_terms``)."""

    Config = SlotineLiConfig
    laws: ClassVar[dict[str, Any]] = {"control": slotine_li}
    nominal_terms = ("M", "C", "g")

    def __init__(self, cfg: SlotineLiConfig, *, n_robots: int, dof: int) -> None:
        self.cfg, self.work_size = cfg, 2 * dof

    def params(self) -> SlotineLiParams:
        return SlotineLiParams(float(self.cfg.lam), float(self.cfg.kd))


# ------------------------------------------------------------------------------------------------ a pendulum
class PendulumConfig(Config):
    m: PosList          # kg
    lc: PosList         # m, pivot to the centre of mass
    Ic: PosList = Field(default_factory=lambda: [0.01])   # kg m^2 about the centre of mass


class PendulumParams(NamedTuple):
    m: np.ndarray
    lc: np.ndarray
    Ic: np.ndarray
    g: float


@cft.law
def pendulum_mass(P, i, q, M):
    """M = m l_c^2 + I_c."""
    M[0, 0] = P.m[i] * P.lc[i] ** 2 + P.Ic[i]


@cft.law
def pendulum_coriolis(P, i, q, qd, C):
    """C = 0 (one joint)."""
    C[0, 0] = 0.0


@cft.law
def pendulum_gravity(P, i, q, G):
    """g(q) = m g l_c sin q."""
    G[0] = P.m[i] * P.g * P.lc[i] * math.sin(q[0])


class Pendulum(Robot):
    kind = "contract-pendulum"
    dof = 1
    joint_types = ("revolute",)
    Config = PendulumConfig
    laws: ClassVar[dict[str, Any]] = {"mass": pendulum_mass, "coriolis": pendulum_coriolis,
                                      "gravity": pendulum_gravity}

    def __init__(self, m: Any, lc: Any, Ic: Any, g: float) -> None:
        self.m, self.lc, self.Ic = (np.ascontiguousarray(v, dtype=float) for v in (m, lc, Ic))
        self.g, self.n_robots = float(g), len(self.m)

    @classmethod
    def from_config(cls, cfg: PendulumConfig, n_robots: int, g: float) -> Pendulum:
        def col(v: Any) -> np.ndarray:
            return np.broadcast_to(np.asarray(v, float), (n_robots,))
        return cls(col(cfg.m), col(cfg.lc), col(cfg.Ic), g)

    def params(self) -> PendulumParams:
        return PendulumParams(self.m, self.lc, self.Ic, self.g)


def register() -> None:
    cft.register_controller("slotine-li", SlotineLi, table="slotine_li")
    cft.register_robot(Pendulum)


def unregister() -> None:
    from cftlab import registry

    registry.CONTROLLERS.pop("slotine-li", None)
    registry.ROBOTS.pop(Pendulum.kind, None)
    registry._VERSION[0] += 1
