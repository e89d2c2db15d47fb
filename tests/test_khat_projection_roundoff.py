"""The K-hat projection's boundary test (controller.khat_boundary_tol, issue 29 item 3).

The post-step projection leaves ||K_hat||_F at khat_max to round-off; with the exact test ``kk >= khat_max^2``
round-off decided at every stage whether the derivative was projected, so a 1e-12 change of q(0) moved e(t) by
about 1e-4 within 50 ms in paper-learning (and 4.6e-3 over the run). With the tolerance the loop is
well-conditioned again: the change stays at the size of the perturbation.
"""

from __future__ import annotations

import numpy as np
import pytest

import cftlab as cft


def _delta_e(tol: float, dq: float) -> float:
    sc = cft.load_scenario("paper-learning", ["simulation.t_end=0.05", "simulation.record_every=0.001",
                                              'simulation.integrator="rk4"', "simulation.dt=5e-4",
                                              f"controller.khat_boundary_tol={tol}"])
    q0, qd0 = sc.sample_initial(0)
    sign = np.random.default_rng(1).choice([-1.0, 1.0], size=q0.shape)
    a, b = cft.simulate_batch(sc, [0], initial=lambda s: (q0, qd0))[0], \
        cft.simulate_batch(sc, [0], initial=lambda s: (q0 + dq * sign, qd0))[0]
    assert float(a.ds["Khat_norm"].isel(time=-1).max()) == pytest.approx(5.0)   # on the bound: the case at issue
    return float(np.abs(a.ds["e"].values.astype(float) - b.ds["e"].values.astype(float)).max())


def test_a_round_off_perturbation_stays_round_off():
    assert _delta_e(1e-9, 1e-12) < 1e-9


def test_the_exact_test_was_round_off_sensitive():
    """The defect the option removes, kept measurable (khat_boundary_tol = 0 is the former law)."""
    assert _delta_e(0.0, 1e-12) > 1e-6


def test_the_tolerance_is_validated():
    with pytest.raises(cft.errors.ScenarioError, match=r"controller\.khat_boundary_tol"):
        cft.load_scenario("paper-learning", ["controller.khat_boundary_tol=0.5"])
