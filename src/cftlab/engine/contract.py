r"""The named arguments of a controller law: ``control(P, i, t, y, est, nom, own, out)`` (docs/howto/extending.md).

The loop (:func:`cftlab.engine.loop.local_stage`) calls a controller's ``control`` law once per robot and stage
with these NamedTuples of arrays; a law reads and writes them by field name (``y.q``, ``nom.C``, ``out.tau1``).
They are views of the loop's per-robot scratch: a law writes only into ``own.dx``, ``own.work`` and ``out``.

============  ==============================================================================================
``P``         the controller's parameters (its ``params()``)
``i``         the robot, 0-based
``t``         the time of the stage (s)
``y``         :class:`Measured`: what robot i measures and its local errors
``est``       :class:`Estimates`: robot i's observer estimates of its cluster leader's state
``nom``       :class:`Nominal`: the nominal model's terms at the measured state
``own``       :class:`Own`: the controller's state of robot i, its derivative, scratch, lane values
``out``       :class:`Output`: the torque and the parts the results record
============  ==============================================================================================
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["CONTROL_ARGS", "Estimates", "Measured", "Nominal", "Output", "Own"]

Arr = NDArray[np.float64]

CONTROL_ARGS = ("P", "i", "t", "y", "est", "nom", "own", "out")   # the parameters of every controller law


class Measured(NamedTuple):
    r"""Robot i's measurements, shape (d,) each (with sensor-noise events, the noisy values)."""

    q: Arr     # joint positions q_i
    qd: Arr    # joint velocities q̇_i
    e: Arr     # local error ê_i = q_i - r_i - x̂_i (r_i: the robot's formation offset), eq. (5)
    ed: Arr    # its derivative ė̂_i = q̇_i - v̂_i


class Estimates(NamedTuple):
    r"""Robot i's observer estimates of its cluster leader's state (eq. (7)), shape (d,) each."""

    x: Arr     # x̂_i
    v: Arr     # v̂_i
    a: Arr     # â_i


class Nominal(NamedTuple):
    r"""The nominal model (the controller's model of its robot) at the measured state: M_0(q) q̈ + C_0(q, q̇) q̇ +
    g_0(q). ``M`` and ``h`` always; ``C`` and ``g`` when the robot model computes them (a model with ``coriolis``
    and ``gravity`` laws), or when the controller asks for them (``nominal_terms``); otherwise NaN."""

    M: Arr     # M_0(q), (d, d)
    C: Arr     # C_0(q, q̇), (d, d)
    g: Arr     # g_0(q), (d,)
    h: Arr     # h_0 = C_0 q̇ + g_0, (d,)


class Own(NamedTuple):
    """The controller's own arrays for robot i."""

    x: Arr     # its state (the declared blocks, flat, robot-major), (n_c,)
    dx: Arr    # its time derivative, written by the law, (n_c,)
    work: Arr  # scratch, (work_size,): a law must not allocate arrays
    lane: Arr  # robot i's values from the controller's lane law, (lane_values, d); no rows without one


class Output(NamedTuple):
    r"""What the law writes, shape (d,) each: the torque τ_i = τ_1 + τ_2 and the parts recorded beside it."""

    tau1: Arr  # the first part of the torque (recorded as tau1)
    tau2: Arr  # the second part (recorded as tau2)
    s: Arr     # the controller's sliding or error variable (recorded as s)
    net: Arr   # the part of the torque that a learned model gives (recorded: eps = F - net); zeros without one
