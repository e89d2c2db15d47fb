r"""Actuator: input deadzone :math:`\psi(\tau)` with optional saturation (paper eq. (2), docs/model.md §5.3).

Per component,

.. math::
    \psi(\tau)=\begin{cases} g_r(\tau)(\tau-\delta_h), & \tau\ge\delta_h\\ 0, & \delta_l<\tau<\delta_h\\
    g_l(\tau)(\tau-\delta_l), & \tau\le\delta_l\end{cases},\qquad g(\tau)=c_0+c_s\sin\tau+c_c\cos\tau,

then clipped per joint to ``[-u_k, u_k]`` when a saturation is given: one limit for every joint, one per joint,
or ``"effort_limits"``, the robot model's effort limits (a URDF's ``<limit effort>``). The paper scenario is
:math:`\delta_h=0.5`, :math:`\delta_l=-0.5`, :math:`g_r=1-0.3\sin\tau`, :math:`g_l=0.8-0.2\cos\tau`; constant slopes
give the classical linear deadzone, ``kind = "none"`` the ideal actuator.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from ..engine.part import Config, Part, law
from ..errors import RuleError
from .trig import in_lane_range, lane_sincos, libm_sincos

__all__ = ["Actuator", "ActuatorConfig"]

Finite = Annotated[float, Field(allow_inf_nan=False)]
Slope = Annotated[list[Finite], Field(min_length=3, max_length=3)]


class ActuatorConfig(Config):
    """Deadzone breakpoints and slope functions ``(c0, c_sin, c_cos)``, optional saturation."""

    kind: Literal["deadzone", "none"] = "deadzone"
    delta_h: Finite = 0.5
    delta_l: Finite = -0.5
    right: Slope = Field(default_factory=lambda: [1.0, -0.3, 0.0])
    left: Slope = Field(default_factory=lambda: [0.8, 0.0, -0.2])
    saturation: (Annotated[float, Field(gt=0, allow_inf_nan=False)] | list[Annotated[float, Field(
        gt=0, allow_inf_nan=False)]] | Literal["effort_limits"] | None) = None

    @model_validator(mode="after")
    def _rules(self) -> ActuatorConfig:
        if self.delta_l > self.delta_h:
            raise RuleError("delta_l", f"= {self.delta_l}: expected delta_l <= delta_h = {self.delta_h}")
        for name in ("right", "left"):
            c = getattr(self, name)
            if c[0] - abs(c[1]) - abs(c[2]) <= 0:
                raise RuleError(name, f"= {c}: the slope can reach zero or below; expected c0 > |c_sin| + |c_cos| "
                                "(a sign-preserving deadzone)")
        return self


class ActuatorParams(NamedTuple):
    deadzone: bool
    delta_h: float
    delta_l: float
    right: NDArray[np.float64]   # (c0, c_sin, c_cos)
    left: NDArray[np.float64]
    saturates: bool
    limit: NDArray[np.float64]   # (d,): each joint's saturation (inf: none)


@law
def deadzone(P, tau, sc):
    r""":math:`\psi(\tau)` of one torque component, without branches (selects), with the slope
    :math:`g(\tau)=c_0+c_s\sin\tau+c_c\cos\tau` of the side it is on; ``sc`` gives sine and cosine
    (:func:`~cftlab.model.trig.lane_sincos` or :func:`~cftlab.model.trig.libm_sincos`)."""
    out = tau
    if P.deadzone:
        right = tau - P.delta_h >= 0.0
        left = tau - P.delta_l <= 0.0
        sn, cs = sc(tau)
        c0 = P.right[0] if right else P.left[0]
        c1 = P.right[1] if right else P.left[1]
        c2 = P.right[2] if right else P.left[2]
        v = (c0 + c1 * sn + c2 * cs) * (tau - (P.delta_h if right else P.delta_l))
        out = v if (right or left) else 0.0 * tau   # 0 inside the deadzone; a NaN torque stays NaN (and is reported)
    return out


@law
def saturate(u, out):
    """``out`` clipped to ``[-u, u]`` (a NaN stays NaN)."""
    out = u if out > u else out
    return -u if out < -u else out


@law(inline=False, nrt=False)
def actuate(P, T, OUT, n):
    r""":math:`\psi` of the n torque components ``T[:n]`` into ``OUT[:n]`` (a block of robots' torques, one
    vectorised loop with :func:`~cftlab.model.trig.lane_sincos`; then, for the rare torque beyond
    :data:`~cftlab.model.trig.LANE_TRIG_RANGE` in modulus or not finite, again with glibc's sine and cosine).
    Against a scalar law per torque: the paper run 6 %, N = 10,000 10 % faster (docs/design.md, "The actuator
    over a block of robots")."""
    big = 0
    for j in range(n):
        OUT[j] = deadzone(P, T[j], lane_sincos)
        big += 0 if in_lane_range(T, j, 1) else 1
    if big:
        for j in range(n):
            if not in_lane_range(T, j, 1):
                OUT[j] = deadzone(P, T[j], libm_sincos)
    if P.saturates:   # robot-major torques: joint k of each robot
        d = P.limit.shape[0]
        for r in range(n // d):
            for k in range(d):
                OUT[r * d + k] = saturate(P.limit[k], OUT[r * d + k])


class Actuator(Part):
    """The actuator part (same law on every robot and joint)."""

    Config = ActuatorConfig
    laws: ClassVar[dict[str, Any]] = {"actuate": actuate}

    def __init__(self, cfg: ActuatorConfig | None = None, *, dof: int = 1, effort: Any = None, robot: str = "",
                 **kw: Any) -> None:
        """``dof``: the joints; ``effort``: the robot model's effort limits (d,), for ``"effort_limits"``
        (``robot``: its kind, for the error when it has none)."""
        self.cfg = cfg if cfg is not None else ActuatorConfig(**kw)
        sat = self.cfg.saturation
        if sat is None:
            lim = np.full(dof, math.inf)
        elif sat == "effort_limits":
            lim = None if effort is None else np.asarray(effort, float)
            if lim is None or lim.shape != (dof,) or not (np.isfinite(lim).all() and (lim > 0).all()):
                raise RuleError("saturation", f'= "effort_limits": robots.model = {robot!r} gives no effort limit '
                                "for every joint (a URDF's <limit effort=...>); give the limits as numbers")
        else:
            lim = np.broadcast_to(np.asarray(sat, float), (dof,)).copy() if np.ndim(sat) == 0 or \
                len(sat) == dof else None   # type: ignore[arg-type]
            if lim is None:
                raise RuleError("saturation", f"= {sat}: expected one limit or d = {dof} limits (one per joint)")
        self.limit = lim

    def params(self) -> ActuatorParams:
        c = self.cfg
        return ActuatorParams(c.kind == "deadzone", float(c.delta_h), float(c.delta_l), np.array(c.right, float),
                              np.array(c.left, float), bool(np.isfinite(self.limit).any()),
                              np.ascontiguousarray(self.limit, dtype=float))
