r"""Actuator: input deadzone :math:`\psi(\tau)` with optional saturation (paper eq. (2), docs/model.md §5.3).

Per component,

.. math::
    \psi(\tau)=\begin{cases} g_r(\tau)(\tau-\delta_h), & \tau\ge\delta_h\\ 0, & \delta_l<\tau<\delta_h\\
    g_l(\tau)(\tau-\delta_l), & \tau\le\delta_l\end{cases},\qquad g(\tau)=c_0+c_s\sin\tau+c_c\cos\tau,

then clipped to ``[-saturation, saturation]`` when a saturation is given. The paper scenario is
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
    saturation: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None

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
    limit: float          # inf: no saturation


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
    out = P.limit if out > P.limit else out
    return -P.limit if out < -P.limit else out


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


class Actuator(Part):
    """The actuator part (same law on every robot and joint)."""

    Config = ActuatorConfig
    laws: ClassVar[dict[str, Any]] = {"actuate": actuate}

    def __init__(self, cfg: ActuatorConfig | None = None, **kw: Any) -> None:
        self.cfg = cfg if cfg is not None else ActuatorConfig(**kw)

    def params(self) -> ActuatorParams:
        c = self.cfg
        lim = math.inf if c.saturation is None else float(c.saturation)
        return ActuatorParams(c.kind == "deadzone", float(c.delta_h), float(c.delta_l), np.array(c.right, float),
                              np.array(c.left, float), lim)
