"""``cftlab study sampling`` (docs/howto/sampled.md): the controller period against the continuous baseline on the
paper scenario, in miniature (3 s, 2 seeds): the outputs' shape, the baseline equal to a plain simulation of each
seed, the error growing with the period, resumability, the study's step, and the command line's one-line errors."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import cftlab as cft
from cftlab.errors import ConfigError
from cftlab.sampling_study import METRICS, sample_metrics, sampling_study, study_dt
from cftlab.sweep import sample_seeds

from .clitools import cli

T_END = 3.0          # s: the continuous paper loop is inside ±0.1 from 2.2 s (seed 0)
PERIODS = (5e-4, 1e-3, 2e-3)
KW = {"samples": 2, "seed": 5, "delay": True, "t_end": T_END, "progress": False}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("sampling")
    return out, sampling_study(cft.load_scenario("paper"), PERIODS, out=out, **KW)


def test_outputs_have_one_row_per_period_and_delay(study):
    out, res = study
    keys = [(r["period_ms"], r["delay"]) for r in res["table"]]
    assert keys == [(0.0, False), (0.5, False), (1.0, False), (2.0, False), (0.5, True), (1.0, True), (2.0, True)]
    assert res["dt"] == 5e-4 and res["integrator"] == "rkc10" and res["after"] == T_END / 2
    assert res["record_every"] == 1e-3   # the paper's 10 ms made shorter: the chattering of a 1 ms hold is exact
    assert res["seeds"] == sample_seeds(5, 2) and res["periods"] == list(PERIODS)
    with (out / "sampling.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["period_ms", "delay", "samples", "failed", *METRICS, "settled"]
    assert len(rows) == len(res["table"])
    assert json.loads((out / "sampling.json").read_text())["table"] == res["table"]
    for f in ("sampling.png", "sampling.pdf"):
        assert (out / f).stat().st_size > 10_000
    assert all(r["failed"] == 0 and r["samples"] == 2 for r in res["table"])


def test_the_baseline_is_a_plain_simulation_of_each_seed(study):
    """The continuous row is the mean over the seeds of :func:`sample_metrics` of ``cft.simulate`` at the study's
    step and record interval; each sample's stored metrics are that run's."""
    out, res = study
    sc = cft.load_scenario("paper", [f"simulation.t_end={T_END}", "simulation.record_every=0.001",
                                     "simulation.stability_check=false"])
    per = []
    for k, s in enumerate(res["seeds"]):
        m = sample_metrics(cft.simulate(sc, seed=s, progress=False).ds)
        stored = json.loads((out / "continuous" / "samples" / f"{k:06d}.json").read_text())
        assert stored == pytest.approx(m, rel=1e-6)
        per.append(m)
    base = res["table"][0]
    for key in METRICS:
        assert base[key] == pytest.approx(np.mean([m[key] for m in per]), rel=1e-6)


def test_the_error_grows_with_the_period(study):
    """Measured (2 seeds of root 5, 3 s, records of 1 ms): the final max |e| grows with the period, 0.0172 rad
    continuous, 0.0212 / 0.0785 / 0.167 rad at 0.5 / 1 / 2 ms; one period of delay doubles it at 0.5 ms (0.0429);
    the hold of 0.5 ms already chatters at 3 s (TV(τ) 1.2e4 N·m/s after 1.5 s against 6.7 continuous); the
    commanded peak torque grows with the period and with the delay."""
    _, res = study
    row = {(r["period_ms"], r["delay"]): r for r in res["table"]}
    e = [row[(p, False)]["final_max_abs_e"] for p in (0.0, 0.5, 1.0, 2.0)]
    assert e[0] < e[1] < e[2] < e[3] and e[3] > 5 * e[0]
    assert row[(0.5, True)]["final_max_abs_e"] > 1.5 * e[1]
    assert row[(0.5, False)]["chattering"] > 100 * row[(0.0, False)]["chattering"]
    tau = [row[(p, False)]["peak_torque"] for p in (0.0, 0.5, 1.0, 2.0)]
    assert tau == sorted(tau)
    for p in (0.5, 1.0, 2.0):
        assert row[(p, True)]["peak_torque"] > row[(p, False)]["peak_torque"]


def test_a_second_call_reuses_the_sweeps(study):
    out, res = study
    again = sampling_study(cft.load_scenario("paper"), PERIODS, out=out, **KW)
    assert all(v["computed"] == 0 and v["skipped"] == v["total"] == 2 for v in again["sweeps"].values())
    assert again["table"] == res["table"]


def test_the_study_step_divides_every_period_and_the_record_interval():
    assert study_dt(5e-4, [1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2], 0.01) == 1e-4
    assert study_dt(5e-4, [1e-3, 2e-3], 0.01) == 5e-4
    assert study_dt(1e-3, [2e-4, 5e-4], 0.01) == 1e-4
    assert study_dt(5e-4, [3e-4], 0.01) == 1e-4
    with pytest.raises(ConfigError, match=r"^--periods = 0\.000123457 ms: the largest step .* \(at most 100x\)"):
        study_dt(5e-4, [1.234567e-7], 0.01)


@pytest.mark.parametrize("periods, message", [
    ("0,1", "error: --periods = '0,1': 0 is not a period > 0 (in ms; the continuous baseline is always run)"),
    ("1,-2", "error: --periods = '1,-2': -2 is not a period > 0 (in ms; the continuous baseline is always run)"),
    ("1,x", "error: --periods = '1,x': 'x' is not a number (expected numbers with commas, e.g. 1,10,100)"),
    ("1,1", "error: --periods = 1, 1 ms: a period is given twice"),
])
def test_bad_periods_are_one_line_errors(tmp_path, periods, message):
    r = cli(["study", "sampling", "paper", "--periods", periods, "--out", str(tmp_path / "s")])
    assert r.code == 2
    assert r.one_line_error() == message
    assert not (tmp_path / "s").exists()
