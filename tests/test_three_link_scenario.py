"""The paper's controllers on planar three-link arms (d = 3): the packaged ``three_link`` scenario converges,
and every controller kind runs on it (nothing in the engine assumes two joints)."""

import numpy as np
import pytest

import cftlab as cft


@pytest.fixture(scope="module")
def runs():
    return cft.simulate_batch(cft.load_scenario("three_link"), [0, 1, 2], progress=False)


def test_three_link_formation_converges(runs):
    for r in runs:
        ds = r.ds
        assert ds.sizes["axis"] == 3 and ds.attrs["dof"] == 3 and ds.attrs["robot_model"] == "three_link"
        s = r.summary()
        assert s["observer_time"] is not None and s["observer_time"] < 0.5
        assert s["tracking_time"] is not None and s["tracking_time"] < 4.0
        assert s["final_max_abs_e"] < 0.03


@pytest.mark.parametrize("kind", ["ft-no-compensation", "smc-sign", "pd-consensus", "ntsm"])
def test_every_controller_runs_on_three_joints(kind):
    sc = cft.load_scenario("three_link", [f"controller.kind={kind}", "simulation.t_end=0.5"])
    r = cft.simulate(sc, seed=0, progress=False)
    assert r.ds["tau"].shape == (51, 6, 3) and np.isfinite(r.ds["tau"].values).all()


def test_offsets_must_have_d_values():
    with pytest.raises(cft.errors.ScenarioError, match=r"^formation\.offsets\.0 = \[0\.0, 0\.2\]: expected d = 3"):
        cft.load_scenario("three_link", ["formation.offsets.0=[0.0, 0.2]"])
