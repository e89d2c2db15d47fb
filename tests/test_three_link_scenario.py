"""The paper's controllers on planar three-link arms (d = 3): the packaged ``three_link`` scenario converges,
and every controller kind runs on it (nothing in the engine assumes two joints)."""

import numpy as np
import pytest

import cftlab as cft

pytestmark = pytest.mark.xdist_group("three_link_scenario")   # its module fixtures are computed once (pyproject)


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
def test_every_controller_evaluates_on_three_joints(kind):
    """Every controller kind builds and evaluates on d = 3 (regression check: finite values, right shapes, and
    the plant equation M qdd = psi - h - d holds for the recorded signals)."""
    sc = cft.load_scenario("three_link", [f"controller.kind={kind}"])
    model = sc.build()
    rng = np.random.default_rng(0)
    x = model.initial_state(rng.uniform(-1, 1, (6, 3)), rng.uniform(-1, 1, (6, 3)))
    sig = model.signals(0.3, x)
    assert sig["tau"].shape == (1, 6, 3) and all(np.isfinite(v).all() for v in sig.values())
    q, qd = model.layout.unpack(x)["q"], model.layout.unpack(x)["qd"]
    M = model.plant.inertia(q)
    lhs = np.einsum("nij,nj->ni", M, sig["qdd"][0])
    dist = np.array([-0.1 * np.cos(0.3), -0.1 * np.sin(0.3), -0.1 * np.cos(0.3)])
    np.testing.assert_allclose(lhs, sig["psi"][0] - model.plant.bias(q, qd) - dist, atol=1e-10)


def test_offsets_must_have_d_values():
    with pytest.raises(cft.errors.ScenarioError, match=r"^formation\.offsets\.0 = \[0\.0, 0\.2\]: expected d = 3"):
        cft.load_scenario("three_link", ["formation.offsets.0=[0.0, 0.2]"])
