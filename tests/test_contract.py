"""The controller contract (cftlab.engine.contract, docs/howto/extending.md): a Slotine–Li controller and a
one-joint pendulum written outside the package (tests/contract_parts.py) run compiled, against independent
references: the torque of the first record against the nominal model's M0, C0 and g0 evaluated by numpy, and the
closed loop's tracking."""

from __future__ import annotations

import numpy as np
import pytest

import cftlab as cft
from tests import contract_parts


@pytest.fixture(autouse=True, scope="module")
def _parts():
    """The two kinds exist for this module's tests only (the registry is per process: other tests list the kinds)."""
    contract_parts.register()
    yield
    contract_parts.unregister()


def _slotine(extra: list[str] | None = None) -> cft.Scenario:
    return cft.load_scenario("paper", ["controller.kind=slotine-li", "controller.slotine_li.lam=5.0",
                                       "controller.slotine_li.kd=50.0", *(extra or [])])


def test_slotine_li_torque_is_m0_qddr_plus_c0_qdr_plus_g0_minus_kd_s():
    """The first record's torque, against the nominal model's terms from its numpy methods at the initial state
    (observer estimates 0 at t = 0, so qd_r = -Lambda e_hat and qdd_r = -Lambda ed_hat)."""
    sc = _slotine(["simulation.t_end=0.01", "simulation.record_every=0.005"])
    res = cft.simulate(sc, seed=0, progress=False)
    model = sc.build()
    q0, qd0 = sc.sample_initial(0)[:2]
    r = model.offsets
    e, ed = q0 - r, qd0            # x_hat = v_hat = a_hat = 0 at t = 0
    lam, kd = 5.0, 50.0
    qr_d, qr_dd, s = -lam * e, -lam * ed, ed + lam * e
    nom = model.nominal
    M0, C0, g0 = nom.inertia(q0), nom.coriolis(q0, qd0), nom.gravity(q0)
    tau = (np.einsum("nij,nj->ni", M0, qr_dd) + np.einsum("nij,nj->ni", C0, qr_d) + g0 - kd * s)
    got = res.ds["tau"].isel(time=0).values.astype(float)
    np.testing.assert_allclose(got, tau, rtol=2e-6, atol=2e-5)   # float32 records
    np.testing.assert_allclose(res.ds["s"].isel(time=0).values, s, rtol=2e-6, atol=1e-6)


def test_slotine_li_tracks_the_paper_network():
    """Computed torque with the passivity-based reference: the formation error shrinks twenty-fold in 6 s despite
    the 20 % model error, the deadzone and the disturbance (no network, no adaptation)."""
    res = cft.simulate(_slotine(["simulation.t_end=6.0"]), seed=0, progress=False)
    e = np.abs(res.ds["e"].values)
    assert e[-1].max() < 0.05 * e[0].max()


def test_a_controller_that_needs_c0_on_a_model_without_a_coriolis_law_is_one_line():
    with pytest.raises(cft.errors.ConfigError, match=r"^controller\.kind = 'slotine-li' needs the nominal model's "
                       r"Coriolis matrix C0, and robots\.model = 'urdf' gives only h0 = C0 q' \+ g0 \(no coriolis "
                       r"law\)$"):
        cft.load_scenario("panda", ["controller.kind=slotine-li"]).build()


def test_a_one_joint_pendulum_from_outside_the_package_runs_compiled_under_slotine_li():
    topo = cft.Topology.from_edges(4, edges=[(1, 2, 1.0), (2, 3, 1.0), (3, 4, 1.0), (1, 4, 1.0)],
                                   pinned={1: 1.0}, clusters=[[1, 2, 3, 4]], index_base=1)
    data = _slotine().with_topology(topo).to_dict()
    data.pop("disturbance")
    data.pop("uncertainty", None)   # the paper's ranges name the two-link arm's parameters
    data["robots"] = {"model": "contract-pendulum", "g": 9.8, "true": {"m": [1.0, 1.1, 1.2, 1.3], "lc": [0.5]},
                      "nominal": {"m": [0.9], "lc": [0.5]}}
    data["leaders"] = [{"kind": "sinusoid", "amplitude": [0.8], "omega": [0.5]}]
    data["formation"]["offsets"] = [[0.15], [0.05], [-0.05], [-0.15]]
    data["initial"] = {"q": [-1.0, 1.0], "qd": [-0.2, 0.2]}
    data["simulation"].update(t_end=4.0)
    sc = cft.Scenario.from_dict(data)
    assert sc.dof == 1
    res = cft.simulate(sc, seed=0, progress=False)
    e = np.abs(res.ds["e"].values)
    assert res.ds.sizes["robot"] == 4 and e[-1].max() < 0.05 * e[0].max()
