"""``cftlab converge``'s criteria include e(t) (issue 29, item 3): max |Δe(t)| < 1e-3 rad against a 10x finer run,
and the command prints "passed" or every reason it failed."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

import cftlab as cft
from cftlab import convergence as cv
from cftlab.cli import app


class _Run:
    """A stand-in result: constant metrics, e(t) offset by ``de``."""

    def __init__(self, de: float) -> None:
        import xarray as xr

        t = np.linspace(0, 1, 5)
        e = np.zeros((5, 1, 2))
        e[2, 0, 1] = de
        self.ds = xr.Dataset({"e": (("time", "robot", "axis"), e)}, coords={"time": t}, attrs={"wall_time_s": 0.1})

    def summary(self):
        return {"observer_time": 0.42, "tracking_time": 2.2, "final_max_abs_e": 6.4e-3}


@pytest.mark.parametrize("de,ok", [(0.0, True), (9.9e-4, True), (1.0e-3, False), (0.3, False)])
def test_e_of_t_is_a_criterion(monkeypatch, de, ok):
    """Regression check of the rule on stand-in runs: every metric equal, only e(t) differs (at t = 0.5 s)."""
    runs = iter([_Run(0.0), _Run(de)])
    monkeypatch.setattr("cftlab.simulation.simulate", lambda *a, **k: next(runs))
    res = cv.convergence(cft.load_scenario("paper"), 0)
    assert res["passed"] is ok
    assert res["factor"] == 10.0 and res["refinement"]["refined"]["dt"] == pytest.approx(5e-5)   # 10x finer
    if not ok:
        assert res["reasons"] == [f"max |Δe(t)| = {de:.3g} rad at t = 0.5 s (limit 0.001 rad)"]
    else:
        assert res["reasons"] == []


def test_the_command_prints_passed_or_the_reasons():
    """paper-learning's shipped RK4 at 5e-4 s against 5e-5 s over its first 0.5 s: e(t) differs by far more than
    1e-3 rad (the K-hat projection's switching makes RK4 first order there), and the command says so; bs3 at
    rtol 1e-6 against 1e-7 passes."""
    r = CliRunner().invoke(app, ["converge", "paper-learning", "--set", "simulation.t_end=0.5", "--no-progress"],
                           env={"COLUMNS": "400"})
    assert r.exit_code == 0, r.output
    last = r.output.strip().splitlines()[-1]
    assert last.startswith("FAILED: ") and "max |Δe(t)| = " in last and "(limit 0.001 rad)" in last, last
    r = CliRunner().invoke(app, ["converge", "paper-learning", "--set", "simulation.t_end=0.5", "--set",
                                 'simulation.integrator="bs3"', "--set", "simulation.rtol=1e-6", "--set",
                                 "simulation.atol=1e-8", "--no-progress"], env={"COLUMNS": "400"})
    assert r.exit_code == 0, r.output
    assert r.output.strip().splitlines()[-1] == "passed", r.output
