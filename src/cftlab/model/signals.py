r"""What a run records, and how a result describes it: the engine's generic signals and those a controller declares.

The loop computes a fixed set of signals per robot and record (:data:`cftlab.engine.assemble.SIGNALS`). Most are
the engine's own, the same for every controller (:data:`GENERIC`: the local errors, the torque before and after
the actuator, the lumped uncertainty F, the tracking and observer errors). Four come from the controller's law:
``s``, ``tau1`` and ``tau2`` (written into ``out.s``, ``out.tau1``, ``out.tau2``) and ``eps = F - out.net``
(:data:`CONTROLLER_SIGNALS`). A controller class says which of these four it produces, with a long name and
units, in a class attribute ``signals``; the result file carries the generic signals and the declared ones only.
Its state blocks are described the same way (``state``, keyed by the recorded variable: ``Khat``, ``Khat_norm``,
``varpi`` for HFNA), with the dimensions of a block after ``(time, robot)`` when they are not ``axis``.

A controller without a ``signals`` attribute records ``s``, ``tau1`` and ``tau2`` (every law writes them), with
the generic long names of :data:`DEFAULT`, and no ``eps``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

__all__ = ["CONTROLLER_SIGNALS", "DEFAULT", "GENERIC", "Recorded", "recorded_signals", "state_descriptions",
           "unit_of"]


class Recorded(NamedTuple):
    """The description of a recorded variable: its ``long_name`` attribute, its units and, for a state block
    with more than one axis, its dimensions after ``(time, robot)``.

    ``units`` is ``"position"``, ``"velocity"`` or ``"force"`` (resolved per the robot's joints: rad or m, rad/s
    or m/s, N m or N), any other unit string as it is, or ``""`` for none."""

    long_name: str
    units: str = ""
    dims: tuple[str, ...] | None = None


#: the signals of every run, whatever the controller
GENERIC: dict[str, Recorded] = {
    "e_hat": Recorded("local error e_hat_i = q_i - r_i - x_hat_i on the observer's estimates, eq. (5)", "position"),
    "ed_hat": Recorded("its derivative ed_hat_i = qd_i - v_hat_i", "velocity"),
    "tau": Recorded("control torque tau_i that the controller commands", "force"),
    "psi": Recorded("torque psi(tau_i) the actuator applies (deadzone, saturation)", "force"),
    "F": Recorded("lumped uncertainty F_i = M_i0 qdd_i + h_i0 - tau_i (the nominal model plus F reproduces the "
                  "plant)", "force"),
    "e": Recorded("tracking error e_i = q_i - r_i - x_0k of the true leader state", "position"),
    "ed": Recorded("its derivative ed_i = qd_i - v_0k", "velocity"),
    "xtilde": Recorded("observer position error x_hat_i - x_0k", "position"),
    "vtilde": Recorded("observer velocity error v_hat_i - v_0k", "velocity"),
    "atilde": Recorded("observer acceleration error a_hat_i - a_0k"),
}

#: the signals that the controller's law gives (``eps`` = F - out.net)
CONTROLLER_SIGNALS = ("s", "tau1", "tau2", "eps")

#: the descriptions used for a controller that declares no ``signals``
DEFAULT: dict[str, Recorded] = {
    "s": Recorded("the controller's sliding or error variable (out.s)"),
    "tau1": Recorded("first part of the torque, tau_i = tau1 + tau2 (out.tau1)", "force"),
    "tau2": Recorded("second part of the torque (out.tau2)", "force"),
}


def recorded_signals(controller: Any) -> dict[str, Recorded]:
    """The controller's recorded signals, in the engine's order.

    Parameters
    ----------
    controller : Part or type
        A controller part or its class.

    Returns
    -------
    dict
        ``{name: Recorded}`` for the names of :data:`CONTROLLER_SIGNALS` it declares in ``signals``
        (:data:`DEFAULT` without a declaration).

    Raises
    ------
    ConfigError
        When ``signals`` names a signal that is not a controller's, or a value is not a :class:`Recorded`.
    """
    from ..errors import ConfigError

    decl = getattr(controller, "signals", None)
    if decl is None:
        return dict(DEFAULT)
    name = getattr(controller, "__name__", type(controller).__name__)
    for k, v in dict(decl).items():
        if k not in CONTROLLER_SIGNALS:
            raise ConfigError(f"controller {name}: signals names {k!r}; expected some of "
                              f"{', '.join(CONTROLLER_SIGNALS)} (the others are the engine's, recorded for every "
                              "controller)")
        if not isinstance(v, Recorded):
            raise ConfigError(f"controller {name}: signals[{k!r}] = {v!r}: expected a cftlab.model.signals.Recorded")
    return {k: decl[k] for k in CONTROLLER_SIGNALS if k in decl}


def state_descriptions(controller: Any) -> dict[str, Recorded]:
    """The controller's descriptions of its recorded state variables.

    Parameters
    ----------
    controller : Part or type
        A controller part or its class.

    Returns
    -------
    dict
        ``{recorded variable: Recorded}`` from its ``state`` attribute (empty without one).
    """
    return dict(getattr(controller, "state", None) or {})


def unit_of(rec: Recorded, pos: str, vel: str, force: str) -> str:
    """The units string of ``rec`` for the run's joints.

    Parameters
    ----------
    rec : Recorded
        The description.
    pos, vel, force : str
        The run's position, velocity and force units as the result writes them (``"rad"``, ``"rad/s"``,
        ``"N m"``; mixed joints: a sentence naming ``joint_units``).

    Returns
    -------
    str
        ``pos``, ``vel`` or ``force`` for ``"position"``, ``"velocity"``, ``"force"``; else ``rec.units``.
    """
    return {"position": pos, "velocity": vel, "force": force}.get(rec.units, rec.units)
