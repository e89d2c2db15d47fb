"""The paper's headline claims on the packaged scenario (full 15 s horizon, RK4, dt = 5e-4 s).

Tolerances are those of the foundation issue; spec §10 lists what a faithful implementation shows
(observer < 1e-2 after 0.42 s, |e| < 0.1 after 2.1-2.3 s, final ~0.006).
"""

import numpy as np
import pytest

import cftlab as cft
from cftlab.metrics import settle_time

from .conftest import PAPER_SEEDS

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("k", range(len(PAPER_SEEDS)))
def test_headline_claims(paper_runs, k):
    res = paper_runs[k]
    ds = res.ds
    assert res.seed == PAPER_SEEDS[k]
    for name in ds.data_vars:
        if np.issubdtype(ds[name].dtype, np.floating):
            assert np.isfinite(ds[name].values).all(), name
    s = res.summary()
    # observer layer: max|x~|, |v~| below 1e-2 by t = 0.5 s (Theorem 1, T_e = 0.38 s printed)
    assert s["observer_time_x"] is not None and s["observer_time_x"] <= 0.5
    assert s["observer_time_v"] is not None and s["observer_time_v"] <= 0.5
    late = ds.sel(time=slice(0.5, None))
    assert float(np.abs(late["xtilde"]).max()) < 1e-2 and float(np.abs(late["vtilde"]).max()) < 1e-2
    # local layer: all |e_i| within ±0.1 from some t <= 4.5 s until the end (paper: ≈ 4.5 s)
    assert s["tracking_time"] is not None and s["tracking_time"] <= 4.5
    assert s["final_max_abs_e"] <= 0.02
    # the adaptive laws stay bounded
    assert float(ds["varpi"].max()) < 10 and float(ds["Khat_norm"].max()) < 10


def test_seeds_differ(paper_runs):
    q0 = [r.ds["q"].values[0] for r in paper_runs]
    assert all(not np.array_equal(q0[0], q) for q in q0[1:])


def test_matches_spec_section_10(paper_run0):
    """Seed 0 against the numbers of spec §10 (a reference implementation of the same spec)."""
    ds = paper_run0.ds
    obs = np.maximum(np.abs(ds["xtilde"]).max(["robot", "axis"]), np.abs(ds["vtilde"]).max(["robot", "axis"]))
    at = {t: float(obs.sel(time=t, method="nearest")) for t in (0.1, 0.2, 0.3)}
    assert at[0.1] == pytest.approx(1.01, abs=0.05)
    assert at[0.2] == pytest.approx(0.54, abs=0.05)
    assert at[0.3] == pytest.approx(0.18, abs=0.03)
    s = paper_run0.summary()
    assert 0.38 <= s["observer_time_x"] <= 0.46
    assert 1.9 <= s["tracking_time"] <= 2.6
    assert s["tracking_time_fine"] is not None and s["tracking_time_fine"] <= 4.0
    assert 60 <= s["peak_abs_tau"] <= 90 and s["peak_abs_tau_after"] <= 17


def test_halving_the_step(paper, paper_run0):
    fine = cft.simulate(paper, seed=0, dt=2.5e-4, progress=False)
    a, b = paper_run0.summary(), fine.summary()
    assert abs(a["final_max_abs_e"] - b["final_max_abs_e"]) < 1e-3
    assert abs(a["final_max_abs_ed"] - b["final_max_abs_ed"]) < 1e-3
    e_a = paper_run0.ds["e"].isel(time=-1).values
    e_b = fine.ds["e"].isel(time=-1).values
    assert np.abs(e_a - e_b).max() < 1e-3


def test_settle_time_definition():
    t = np.arange(6.0)
    assert settle_time(t, np.array([5, 3, 0.5, 2, 0.5, 0.1]), 1.0) == 4.0
    assert settle_time(t, np.zeros(6), 1.0) == 0.0
    assert settle_time(t, np.array([0, 0, 0, 0, 0, 2.0]), 1.0) is None
