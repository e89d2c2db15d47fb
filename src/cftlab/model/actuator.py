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
from .trig import sincos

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
def slope(c, tau):
    r"""Slope function :math:`g(\tau)=c_0+c_s\sin\tau+c_c\cos\tau`, with both from one
    :func:`~cftlab.model.trig.sincos` (branch-free up to :math:`|\tau|=10^5`, glibc's beyond).
    At N = 10,000 this is 10 % faster than glibc's sin or cos of the non-zero terms (docs/design.md, Speed)."""
    sn, cs = sincos(tau)
    return c[0] + c[1] * sn + c[2] * cs


@law
def actuate(P, tau):
    r""":math:`\psi(\tau)` of one torque component."""
    out = tau
    if P.deadzone:
        right = tau - P.delta_h >= 0.0
        if right or tau - P.delta_l <= 0.0:   # one slope in the code: it is inlined at every robot loop
            out = slope(P.right if right else P.left, tau) * (tau - (P.delta_h if right else P.delta_l))
        else:
            out = 0.0 * tau  # 0 inside the deadzone; a NaN torque stays NaN (and is reported, not hidden)
    if out > P.limit:
        out = P.limit
    elif out < -P.limit:
        out = -P.limit
    return out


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
