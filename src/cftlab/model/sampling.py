r"""Sampled-data control: the controller and observer layers as digital loops (docs/model.md §13).

A controller with a ``period`` :math:`T_c` is evaluated only at the sample instants :math:`t_k=kT_c`, on the
measurements sampled there, and its outputs are held (zero-order hold) while the plant integrates continuously:

.. math::
    \tau_i(t)=\tau_i(t_k)\ \ (t_k\le t<t_{k+1}),\qquad
    \chi_i(t_{k+1})=\chi_i(t_k)+T_c\,\dot\chi_i(t_k)

(:math:`\chi_i`: the controller's own state, e.g. HFNA's :math:`\hat K_i,\hat\varpi_i`, advanced by one
forward-Euler step of the period, as a digital controller computes it). With ``delay = true`` the outputs
computed at :math:`t_k` are applied from :math:`t_{k+1}` (one period of computation delay; zero torque over the
first period). An observer layer with a ``period`` :math:`T_o` is the forward-Euler recursion of eq. (7) at
its samples, its estimates held between them.

Sensors (``[sensors]``): at a controller sample each joint's position is quantised to its encoder resolution
:math:`\Delta_k`, :math:`q_m=\Delta_k\lfloor q/\Delta_k+1/2\rceil`; with ``velocity = "difference"`` the measured
velocity is the backward difference :math:`(q_m(t_k)-q_m(t_{k-1}))/T_c` of the quantised positions (zero at
the first sample), otherwise the plant's :math:`\dot q` (a tachometer).

This module holds the configuration, its rules (checked here only: the scenario's cross-table check builds a
:class:`Sampling`), the encoder's law :func:`quantise`, the state the loop adds (the hold blocks) and the
parameters the loop receives; the loop's own pieces are ``sampled_measurement``, ``hold_outputs`` and the
observer's samples in :mod:`cftlab.engine.loop`.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from ..engine.part import Config, law
from ..errors import RuleError

__all__ = ["Sampling", "SamplingParams", "SensorsConfig", "quantise", "whole_steps"]

PosFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]


class SensorsConfig(Config):
    """``[sensors]``: the encoders' resolution (rad or m per count; one value, or one per joint; 0 = exact) and
    how the controller's velocity is measured (``"exact"``: the plant's q̇; ``"difference"``: the backward
    difference of the quantised positions over the controller's period)."""

    resolution: Annotated[float, Field(ge=0, allow_inf_nan=False)] | list[Annotated[float, Field(
        ge=0, allow_inf_nan=False)]] | None = None
    velocity: Literal["exact", "difference"] = "exact"


class SamplingParams(NamedTuple):
    """What the loop reads (``PS``): the periods (s; 0 = continuous), in steps of the integrator, the
    resolution per joint (0: exact), the delay and the velocity by difference."""

    period: float
    kc: int
    obs_period: float
    ko: int
    res: NDArray[np.float64]
    delay: bool
    diff: bool


@law
def quantise(q, res):
    r"""One joint's position as its encoder reads it, :math:`\Delta\lfloor q/\Delta+1/2\rceil` (``res`` = Δ;
    0: exact)."""
    return res * math.floor(q / res + 0.5) if res > 0.0 else q


def whole_steps(span: float, step: float) -> int | None:
    """``span`` in whole steps of ``step`` (at least one, within 1e-9 relative), or None when it is not."""
    k = round(span / step)
    return int(k) if k >= 1 and abs(k * step - span) <= 1e-9 * span else None


def _steps(what: str, period: float, h: float) -> int:
    """The period in whole steps of h (a one-line error otherwise)."""
    k = whole_steps(period, h)
    if k is None:
        raise RuleError(what, f"= {period:g}: expected a whole multiple of simulation.dt = {h:g} (the samples fall "
                        "on steps)")
    return k


class Sampling:
    """The sampled-data configuration of a closed loop: controller period and delay, observer period, sensors.

    Parameters
    ----------
    period : float or None
        :math:`T_c` (s); None: the controller is continuous.
    delay : bool
        One period of computation delay.
    obs_period : float or None
        :math:`T_o` (s); None: the observer layer is continuous.
    sensors : SensorsConfig or None
    dof : int
    """

    def __init__(self, period: float | None = None, delay: bool = False, obs_period: float | None = None,
                 sensors: SensorsConfig | None = None, dof: int = 1) -> None:
        self.period, self.delay, self.obs_period = period, bool(delay), obs_period
        self.sensors = sensors or SensorsConfig()
        self.dof = int(dof)
        res = self.sensors.resolution
        r = np.zeros(self.dof) if res is None else np.broadcast_to(np.asarray(res, float), (self.dof,)).copy() \
            if np.ndim(res) == 0 or len(res) in (1, self.dof) else None
        if period is None:
            if delay:
                raise RuleError("controller.delay", "= true: a computation delay needs a sampled controller "
                                "(controller.period)")
            if res is not None or self.sensors.velocity != "exact":
                raise RuleError("sensors", "encoders are read at the controller's samples: set controller.period "
                                "(a continuous controller sees the exact state)")
        if r is None:
            raise RuleError("sensors.resolution", f"= {res}: expected one value or d = {self.dof} values (one per "
                            "joint)")
        self.resolution = r

    law = staticmethod(quantise)   # the encoder's law, as the loop binds it

    @property
    def controller(self) -> bool:
        """True when the controller is sampled."""
        return self.period is not None

    @property
    def observer(self) -> bool:
        """True when the observer layer is sampled."""
        return self.obs_period is not None

    @property
    def quantises(self) -> bool:
        return bool(np.any(self.resolution > 0))

    @property
    def differences(self) -> bool:
        return self.sensors.velocity == "difference"

    def blocks(self, dof: int) -> tuple[tuple[str, tuple[int, ...]], ...]:
        """The state the sampled controller adds per robot (after its own blocks; never recorded): the held
        outputs (tau1, tau2, s, net), the pending ones (used with a delay), the last sampled positions (for a
        difference). One layout for every option, so that the options are parameters of one kernel."""
        if not self.controller:
            return ()
        return (("hold", (4, dof)), ("pending", (4, dof)), ("q_sampled", (dof,)))

    def quantise(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """``q`` (..., d) as the encoders read it (the law :func:`quantise`, for the initial state)."""
        law = np.vectorize(getattr(quantise, "py_func", quantise), otypes=[float])   # plain Python under DISABLE_JIT
        return law(np.asarray(q, float), self.resolution)

    def params(self, h: float | None) -> SamplingParams:
        """The loop's parameters for steps of ``h`` (None: an evaluation, which does not sample)."""
        kc = ko = 1
        if h is not None:
            if self.controller:
                kc = _steps("controller.period", float(self.period), h)   # type: ignore[arg-type]
            if self.observer:
                ko = _steps("observer.period", float(self.obs_period), h)   # type: ignore[arg-type]
        return SamplingParams(float(self.period or 0.0), kc, float(self.obs_period or 0.0), ko,
                              np.ascontiguousarray(self.resolution, dtype=float), self.delay, self.differences)

    def describe(self) -> str:
        """One line for the summary, e.g. ``controller 1 ms (ZOH, delay), observer 1 ms, encoders 1e-4 rad``."""
        if not self.controller and not self.observer:
            return "continuous"
        parts = []
        if self.controller:
            parts.append(f"controller {_ms(self.period)} (ZOH{', one-period delay' if self.delay else ''})")
        if self.observer:
            parts.append(f"observer {_ms(self.obs_period)}")
        if self.quantises:
            parts.append("encoders " + ", ".join(f"{v:g}" for v in dict.fromkeys(self.resolution.tolist())))
        if self.differences:
            parts.append("velocity by difference")
        return ", ".join(parts)


def _ms(t: float | None) -> str:
    return "-" if t is None else f"{t * 1e3:g} ms" if t < 1 else f"{t:g} s"

