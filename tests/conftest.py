"""Shared fixtures. The full-horizon paper runs are computed once per session (batched over seeds)."""

from __future__ import annotations

import os

import pytest

# no test's output may depend on which test compiled a kernel first (tests/test_kernel_cache.py turns the
# compile notice back on for its own processes)
os.environ["CFTLAB_COMPILE_NOTICE"] = "0"

import cftlab as cft

PAPER_SEEDS = [0, 1, 2, 3, 4]


@pytest.fixture(scope="session")
def paper():
    return cft.load_scenario("paper")


@pytest.fixture(scope="session")
def paper_runs(paper):
    """The paper scenario, seeds 0-4, 15 s, RK4, dt = 5e-4 s (one batched integration)."""
    return cft.simulate_batch(paper, PAPER_SEEDS, progress=False)


@pytest.fixture(scope="session")
def paper_fine_short():
    """Fine fixed-step RK4 (dt = 1e-5) of the paper's first 0.3 s (records every 0.01 s): the reference of the
    error-controlled integrators (tests marked ``xdist_group("fine-rk4")`` share one worker, so it runs once)."""
    sc = cft.load_scenario("paper", {"simulation.t_end": 0.3, "simulation.record_every": 0.01,
                                     "simulation.dt": 1e-5})
    return cft.simulate(sc, seed=0, progress=False).ds


@pytest.fixture(scope="session")
def paper_run0(paper_runs):
    return paper_runs[0]
