"""One exception family for cftlab.

Every message names the field (or object), the offending value and the rule that was violated,
so that a user can fix the input without reading the source.
"""

from __future__ import annotations

__all__ = [
    "CftlabError",
    "CftlabWarning",
    "ConfigError",
    "ResultError",
    "RuleError",
    "ScenarioError",
    "SimulationDiverged",
    "StepSizeTooSmall",
    "StiffnessWarning",
    "TopologyError",
]


class CftlabError(Exception):
    """Base class of every error raised on purpose by cftlab."""


class ConfigError(CftlabError, ValueError):
    """A parameter of a model part (controller, observer, leader, ...) violates its rule."""


class ScenarioError(ConfigError):
    """A scenario file or mapping is invalid; the message starts with the key path."""

    def __init__(self, key: str, message: str) -> None:
        self.key, self.message = key, message
        if not key:
            text = message
        elif message.startswith("= "):
            text = f"{key} {message}"
        else:
            text = f"{key}: {message}"
        super().__init__(text)

    def __reduce__(self) -> tuple[type, tuple[str, str]]:  # picklable across worker processes
        return (type(self), (self.key, self.message))


class RuleError(ConfigError):
    """Raised by a part's configuration validator: ``key`` is the field (relative to the part's table)
    and the message states the value and the rule. The scenario loader turns it into a
    :class:`ScenarioError` with the full key path (``controller.m4 = 9: expected m4 < n4 = 9``)."""

    def __init__(self, key: str, message: str) -> None:
        self.key, self.message = key, message
        super().__init__(f"{key} {message}" if message.startswith("= ") else f"{key}: {message}")

    def __reduce__(self) -> tuple[type, tuple[str, str]]:
        return (type(self), (self.key, self.message))


class TopologyError(ConfigError):
    """The communication graph violates a structural rule (Assumptions 1-2 of the paper)."""


class ResultError(CftlabError):
    """A result file is missing, unreadable or not a cftlab result."""


class SimulationDiverged(CftlabError, FloatingPointError):
    """The closed loop produced a NaN or Inf.

    Attributes
    ----------
    t : float
        Simulated time (s) of the first step whose state is not finite.
    robot : int
        Index of the first robot with a non-finite entry (as labelled in the scenario).
    quantity : str
        Name of the state block (``q``, ``qd``, ``xhat``, ``vhat``, ``ahat``, ``Khat``, ``varpi``).
    seed : int or None
        Seed of the sample that diverged (batched runs carry several seeds).
    """

    def __init__(self, t: float, robot: int, quantity: str, seed: int | None = None,
                 detail: str = "") -> None:
        self.t, self.robot, self.quantity, self.seed = t, robot, quantity, seed
        where = f" (seed {seed})" if seed is not None else ""
        msg = (f"simulation diverged at t = {t:.6g} s{where}: {quantity} of robot {robot} "
               f"is not finite{(' (' + detail + ')') if detail else ''}")
        self._detail = detail
        super().__init__(msg)

    def __reduce__(self) -> tuple[type, tuple[float, int, str, int | None, str]]:
        return (type(self), (self.t, self.robot, self.quantity, self.seed, self._detail))


class StepSizeTooSmall(SimulationDiverged):
    """An adaptive integrator could not meet its tolerance with any step above ``simulation.min_step``
    although the state stayed finite (a singularity or a tolerance below round-off)."""

    def __init__(self, t: float, min_step: float, seed: int | None = None) -> None:
        self.t, self.robot, self.quantity, self.seed = t, -1, "step size", seed
        self.min_step = min_step
        self._detail = ""
        where = f" (seed {seed})" if seed is not None else ""
        CftlabError.__init__(self, f"integration stalled at t = {t:.6g} s{where}: the step size fell below "
                                   f"simulation.min_step = {min_step:g} s with the error estimate above the tolerance "
                                   "(loosen simulation.rtol/atol or check the model near this time)")

    def __reduce__(self) -> tuple[type, tuple[float, float, int | None]]:  # type: ignore[override]
        return (type(self), (self.t, self.min_step, self.seed))


class CftlabWarning(UserWarning):
    """Base class of cftlab's warnings (the command line prints them as one line)."""


class StiffnessWarning(CftlabWarning):
    """The integration is limited by stability, not accuracy: a fixed step beyond the method's stability limit,
    or an adaptive method held in stiff stretches."""
