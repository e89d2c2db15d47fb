"""Sampled-data control (docs/model.md §13): the zero-order hold, the computation delay, the encoders and a sampled
observer against the plain-numpy reference (tests/reference/paper_loop.py, ``integrate_sampled``, written apart
from the engine); the hold's convergence to the continuous loop at first order in the period; the actuator's
per-joint saturation; the continuous default untouched."""

from __future__ import annotations

import tomllib
from importlib import resources

import numpy as np
import pytest

import cftlab as cft
from cftlab.config import apply_overrides
from cftlab.errors import ConfigError
from cftlab.model import actuator as act

from .reference.paper_loop import ReferenceLoop

PAPER = tomllib.loads((resources.files("cftlab") / "scenarios" / "paper.toml").read_text())
DT = 1e-4


def _raw(t_end: float, **over: object) -> dict:
    return apply_overrides(PAPER, {"simulation.t_end": t_end, "simulation.dt": DT, "simulation.record_every": t_end,
                                   **over})


@pytest.mark.parametrize("t_end, over", [
    # a hold of 0.2 ms over the transient (its modes reach |lambda| ~ 1.3e4 1/s, 2/|lambda| ~ 0.15 ms) chatters
    # and amplifies round-off; 0.01 s keeps the two implementations' round-off below the tolerance
    (0.01, {"controller.period": 2e-4}),
    (0.05, {"controller.period": 5e-4, "controller.delay": True, "observer.period": 2e-4,
            "sensors.resolution": 1e-3, "sensors.velocity": "difference"}),
], ids=["hold", "delay-observer-encoders"])
def test_sampled_loop_matches_the_numpy_reference(t_end, over):
    """Engine (rkc10, the paper's method) and the reference agree to float32 record precision at t_end: the law at
    the samples on the quantised positions and differenced velocities, its adaptive state advanced by T times its
    derivative, its torque held (one period late with the delay), the observer's forward-Euler recursion."""
    raw = _raw(t_end, **over)
    ref = ReferenceLoop(raw)
    st0 = ref.initial(0)
    fin = ref.integrate_sampled(st0, t_end, DT, over["controller.period"], delay=over.get("controller.delay", False),
                                obs_period=over.get("observer.period"), resolution=over.get("sensors.resolution"),
                                velocity=over.get("sensors.velocity", "exact"), method="rkc10")
    ds = cft.simulate(cft.Scenario.from_dict(raw), seed=0, progress=False).ds
    last = ds.isel(time=-1)
    assert np.abs(last["q"].values - fin["q"]).max() < 2e-6       # float32 records of |q| <= 5
    assert np.abs(last["qd"].values - fin["qd"]).max() < 2e-5
    assert np.abs(last["xhat"].values - fin["xi"][:, 0]).max() < 2e-6
    assert np.abs(last["varpi"].values - fin["varpi"]).max() < 2e-6
    # the records carry no engine state: the hold blocks are not results
    assert not {"hold", "pending", "q_sampled"} & set(ds.data_vars)


def test_the_hold_converges_to_the_continuous_loop_at_first_order():
    """max |q̇_T(t_end) - q̇(t_end)| over the robots for T = 1, 2, 4, 8 steps of 1e-5 s: halves with T (measured
    ratios 0.50 each; order 1, the order of a zero-order hold and of the forward-Euler update)."""
    sc = cft.load_scenario("paper", ["simulation.t_end=0.05", "simulation.dt=1e-5", "simulation.record_every=0.05"])
    cont = cft.simulate(sc, progress=False).ds.isel(time=-1)
    errs = []
    for k in (1, 2, 4, 8):
        ds = cft.simulate(sc.with_overrides({"controller.period": k * 1e-5}), progress=False).ds.isel(time=-1)
        errs.append(float(np.abs(ds["qd"].values.astype(float) - cont["qd"].values).max()))
    ratios = np.array(errs[1:]) / np.array(errs[:-1])
    order = np.log2(ratios)
    assert np.all(np.abs(order - 1.0) < 0.1), (errs, order)


def test_a_controller_period_leaves_other_layers_and_the_layout_of_results_alone():
    """The continuous default adds no state; a sampled controller adds its hold blocks to the engine's state only."""
    sc = cft.load_scenario("paper")
    cont = sc.build()
    samp = sc.with_overrides({"controller.period": 1e-3}).build()
    assert [b.name for b in cont.layout.ctrl_blocks] == ["Khat", "varpi"]
    assert [b.name for b in samp.layout.ctrl_blocks] == ["Khat", "varpi", "hold", "pending", "q_sampled"]
    assert cont.layout.rec_fields == samp.layout.rec_fields
    assert samp.sampling.params(5e-4).kc == 2
    with pytest.raises(ConfigError, match="whole multiple"):
        samp.sampling.params(3e-4)


def _call_act(P, tau):
    out = np.empty_like(tau)
    act.actuate(P, tau, out, len(tau))   # the lane law on the whole array: one block
    return out


def test_per_joint_saturation_and_effort_limits():
    """``saturation = [u_1, ..., u_d]`` clips joint k of every robot to [-u_k, u_k] after the deadzone;
    ``"effort_limits"`` takes u from the URDF's <limit effort> (the Panda's 87 and 12 N m)."""
    a = act.Actuator(act.ActuatorConfig(kind="none", saturation=[1.0, 5.0]), dof=2)
    tau = np.array([3.0, -7.0, -0.5, 4.0, np.nan, 6.0])       # three robots of two joints
    got = _call_act(a.params(), tau)
    np.testing.assert_array_equal(got[[0, 1, 2, 3, 5]], [1.0, -5.0, -0.5, 4.0, 5.0])
    assert np.isnan(got[4])
    sc = cft.load_scenario("panda", ['actuator.saturation="effort_limits"'])
    lim = sc.build().actuator.limit
    np.testing.assert_array_equal(lim, [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
