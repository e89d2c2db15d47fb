r"""External disturbance :math:`d_i(t)` (paper eq. (2), docs/model.md §5.2).

The same per-axis sinusoid on every robot, :math:`d_k(t)=A_k\cos(\omega_kt+\phi_k)`; the paper's
:math:`d_i(t)=-0.1\,\mathrm{col}(\cos t,\sin t)` is :math:`A=(-0.1,-0.1)`, :math:`\omega=(1,1)`,
:math:`\phi=(0,-\pi/2)`.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from ..engine.part import Config, Part, law
from ..errors import RuleError

__all__ = ["Disturbance", "DisturbanceConfig"]

Finite = Annotated[float, Field(allow_inf_nan=False)]


class DisturbanceConfig(Config):
    """Per-axis amplitude, frequency and phase (one value per joint), or ``kind = "none"``."""

    kind: Literal["sinusoid", "none"] = "sinusoid"
    amplitude: list[Finite] = Field(default_factory=lambda: [-0.1, -0.1])
    omega: list[Finite] = Field(default_factory=lambda: [1.0, 1.0])
    phase: list[Finite] = Field(default_factory=lambda: [0.0, -math.pi / 2])


class DisturbanceParams(NamedTuple):
    amplitude: NDArray[np.float64]   # (d,)
    omega: NDArray[np.float64]
    phase: NDArray[np.float64]


@law
def disturb(P, t, out):
    r""":math:`d(t)` (shape (d,)), the same on every robot."""
    for k in range(out.shape[0]):
        out[k] = P.amplitude[k] * math.cos(P.omega[k] * t + P.phase[k])


class Disturbance(Part):
    """The disturbance part; ``kind = "none"`` is the zero amplitude."""

    Config = DisturbanceConfig
    laws: ClassVar[dict[str, Any]] = {"disturb": disturb}

    def __init__(self, cfg: DisturbanceConfig | None = None, *, dof: int, **kw: Any) -> None:
        self.cfg = cfg if cfg is not None else DisturbanceConfig(**kw)
        c = self.cfg
        if c.kind == "none":
            self.amplitude = self.omega = self.phase = np.zeros(dof)
        else:
            if not (len(c.amplitude) == len(c.omega) == len(c.phase) == dof):
                raise RuleError("amplitude", f"amplitude, omega and phase need {dof} values each (one per joint), "
                                f"got {len(c.amplitude)}, {len(c.omega)}, {len(c.phase)}")
            self.amplitude, self.omega, self.phase = (np.asarray(v, float) for v in (c.amplitude, c.omega, c.phase))

    def params(self) -> DisturbanceParams:
        return DisturbanceParams(self.amplitude, self.omega, self.phase)
