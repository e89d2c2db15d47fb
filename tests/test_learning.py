"""The learning claims of Figs. 9-11 in the packaged ``paper-learning`` regime (issue: learning claims).

Acceptance, averaged over seeds 0-4, recorded at every step (dt = 5e-4 s) so that the transient's torque peak
is not missed: hfna's RMS e after 5 s <= 0.2 x ft-no-compensation's; peak |tau| <= 150 N m; RMS eps after 5 s
<= 0.3 x RMS F; varpi_hat grows by < 1 % over the last 5 s. The options of docs/model.md §6.7 are checked on
their defining properties (frozen adaptation, the projection bound, the Lyapunov law's dissipation).
"""

import numpy as np
import pytest

import cftlab as cft
from cftlab.metrics import learning_metrics

pytestmark = pytest.mark.xdist_group("learning")   # its module fixtures are computed once (pyproject)

SEEDS = [0, 1, 2, 3, 4]


@pytest.fixture(scope="module")
def runs():
    sc = cft.load_scenario("paper-learning")
    out = {}
    for kind in ("hfna", "ft-no-compensation"):
        rs = cft.simulate_batch(sc.with_overrides({"controller.kind": kind}), SEEDS, record_every=5e-4,
                                progress=False)
        out[kind] = [learning_metrics(r.ds) for r in rs]
    return out


def _mean(rows, key):
    return float(np.mean([r[key] for r in rows]))


def test_compensation_cuts_the_error_five_fold(runs):
    h, f = _mean(runs["hfna"], "rms_error_after"), _mean(runs["ft-no-compensation"], "rms_error_after")
    assert h <= 0.2 * f, (h, f)
    assert f > 0.05 and all(r["tracking_time"] is None for r in runs["ft-no-compensation"])  # beta = 5 alone fails
    assert all(r["tracking_time"] is not None and r["tracking_time"] < 4.5 for r in runs["hfna"])


def test_peak_torque_including_the_transient(runs):
    assert _mean(runs["hfna"], "peak_torque") <= 150.0
    assert max(r["peak_torque"] for r in runs["hfna"]) <= 150.0


def test_the_network_learns_most_of_F(runs):
    eps, F = _mean(runs["hfna"], "rms_eps_after"), _mean(runs["hfna"], "rms_F_after")
    assert eps <= 0.3 * F, (eps, F)
    assert all(r["eps_ratio"] == pytest.approx(1.0) for r in runs["ft-no-compensation"])  # eps = F without NN
    assert max(r["khat_final_max"] for r in runs["hfna"]) <= 5.0 * (1 + 1e-3)  # projection bound


def test_varpi_stays_bounded(runs):
    assert _mean(runs["hfna"], "varpi_growth") < 0.01
    assert max(r["varpi_growth"] for r in runs["hfna"]) < 0.01


def _short(**over):
    sc = cft.load_scenario("paper-learning").with_overrides({f"controller.{k}": v for k, v in over.items()})
    return cft.simulate(sc, seed=0, t_end=1.5, record_every=5e-4, progress=False).ds


def test_adaptation_is_frozen_before_adapt_start():
    ds = _short(adapt_start=0.8)
    t = ds.time.values
    k, v = ds["Khat_norm"].values, ds["varpi"].values
    assert np.all(k[t < 0.8] == 0.0) and np.all(v[t < 0.8] == 0.0)
    assert k[-1].min() > 0.0 and v[-1].min() > 0.0


def test_adapt_start_te_is_the_observer_bound():
    from cftlab.bounds import observer_time

    sc = cft.load_scenario("paper-learning")
    te = observer_time(sc)
    assert te == pytest.approx(0.375)
    ds = _short(adapt_start="Te")
    t, v = ds.time.values, ds["varpi"].values
    assert np.all(v[t < te - 1e-9] == 0.0)
    assert v[(t > te + 0.01)].min() > 0.0


def test_projection_bounds_khat_and_varpi():
    ds = _short(khat_max=0.5, varpi_max=0.05, leakage=0.0)
    k, v = ds["Khat_norm"].values, ds["varpi"].values
    assert k.max() <= 0.5 * (1 + 1e-3) and k.max() > 0.49   # reaches the ball, stays in it (RK4 error only)
    assert v.max() <= 0.05 * (1 + 1e-3) and v.max() > 0.049
    free = _short(leakage=0.0)
    assert free["Khat_norm"].values.max() > 0.6             # the bound is active


def test_lyapunov_law_runs_and_tracks():
    """``update_law = "lyapunov"``: K_hat' = alpha1 phi y^T with y = H0^-1 (N o s_hat) (docs/model.md §6.7)."""
    sc = cft.load_scenario("paper-learning").with_overrides({"controller.update_law": "lyapunov"})
    r = cft.simulate(sc, seed=0, progress=False)
    m = learning_metrics(r.ds)
    assert m["tracking_time"] is not None and m["rms_error_after"] < 0.01


def test_projection_is_the_same_in_every_threading_mode():
    sc = cft.load_scenario("paper-learning").with_overrides({"controller.khat_max": 0.5, "controller.varpi_max": 0.05})
    a = cft.simulate_batch(sc, [0], t_end=0.3, mode="serial", progress=False)[0].ds
    b = cft.simulate_batch(sc, [0], t_end=0.3, mode="robots", progress=False)[0].ds
    assert float(a["Khat_norm"].max()) <= 0.5 * (1 + 1e-12)
    np.testing.assert_array_equal(a["q"].values, b["q"].values)
    np.testing.assert_array_equal(a["Khat_norm"].values, b["Khat_norm"].values)
