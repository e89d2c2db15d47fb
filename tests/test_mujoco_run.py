"""MuJoCo as the true plant of a run (``robots.true.model = "mujoco"``, docs/howto/mujoco.md): the engine's loop with
an external plant equals its own loop when the two plants are the same, the packaged ``panda-mujoco`` scenario
runs, and its errors are one line.

The equality test is the oracle of the wiring: with MuJoCo's passive terms, contacts and limit constraints off,
its RK4 at the engine's step, and no disturbance (MuJoCo holds the disturbance of a sample, cftlab's plant
evaluates it at every stage), MuJoCo and cftlab's rigid-body model integrate the same ODE under the same held
torques, so the two runs differ by round-off only. That round-off stays invisible in float32 records for about
30 ms, then grows about fivefold every 5 ms: the 1 kHz hold of HFNA's boundary layer (modes near -1e4 1/s on the
Panda) chatters and amplifies any difference (measured: 0 up to 30 ms, 6e-8 at 35 ms, 7e-5 at 50 ms).
"""

from __future__ import annotations

import numpy as np
import pytest

import cftlab as cft
from cftlab.errors import RuleError, ScenarioError

from .clitools import cli

pytestmark = pytest.mark.xdist_group("mujoco-run")

SAME = {"simulation.t_end": 0.03, "simulation.record_every": 0.001, "disturbance.kind": "none",
        "robots.true.mujoco.integrator": "RK4", "robots.true.mujoco.damping": 0.0,
        "robots.true.mujoco.armature": 0.0, "robots.true.mujoco.contacts": False,
        "robots.true.mujoco.joint_limits": False}


def test_the_external_plant_loop_equals_the_engines_own_when_the_plants_agree():
    mj = cft.load_scenario("panda-mujoco", SAME)
    own = mj.with_overrides({"robots.true.model": None, "robots.true.mujoco": None})
    a = cft.simulate(mj, progress=False).ds
    b = cft.simulate(own, progress=False).ds
    assert a.attrs["plant"].startswith("MuJoCo RK4") and b.attrs["plant"] == "cftlab"
    for k in ("q", "qd", "xhat", "tau", "s"):
        np.testing.assert_allclose(a[k].values, b[k].values, rtol=1e-6, atol=1e-6, err_msg=k)   # float32 records
    for k in ("F", "eps"):   # the lumped uncertainty from MuJoCo's acceleration (a difference of terms ~ 10 N m)
        np.testing.assert_allclose(a[k].values, b[k].values, rtol=0, atol=1e-4, err_msg=k)


def test_panda_mujoco_runs_and_tracks():
    """A short run of the packaged scenario: MuJoCo's plant with damping, armature, contacts, limits; the torque
    within the Panda's effort limits."""
    ds = cft.simulate(cft.load_scenario("panda-mujoco", ["simulation.t_end=0.3"]), progress=False).ds
    assert ds.attrs["sampling"] == "controller 1 ms (ZOH)"
    assert np.isfinite(ds["q"].values).all()
    lim = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
    assert (np.abs(ds["psi"].values) <= lim + 1e-4).all()


def test_missing_extra_and_scenario_rules(monkeypatch, tmp_path):
    import cftlab.plants.mujoco as pm

    def absent():
        raise RuleError("robots.true.model", f"= 'mujoco' needs the mujoco extra: {pm.MUJOCO_EXTRA}")

    monkeypatch.setattr(pm, "require_mujoco", absent)
    r = cli(["check", "panda-mujoco"], cwd=tmp_path)
    assert r.code == 2
    assert r.one_line_error() == ("error: robots.true.model = 'mujoco' needs the mujoco extra: pip install "
                                  "'cftlab[mujoco]'")
    monkeypatch.undo()
    for over, frag in [({"controller.period": None}, "robots.true.model = 'mujoco' steps MuJoCo between"),
                       ({"robots.true.mujoco.timestep": 3e-4}, "robots.true.mujoco.timestep = 0.0003: expected a "
                                                              "divisor of simulation.dt = 0.001"),
                       ({"robots.nominal.model": "mujoco"}, "robots.nominal.model = 'mujoco': the controller's")]:
        with pytest.raises(ScenarioError, match=frag.replace("(", r"\(").replace(")", r"\)")):
            cft.load_scenario("panda-mujoco").with_overrides(over)
