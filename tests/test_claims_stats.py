"""``cftlab claims`` as statistics (issue 29, items 1-2): the intervals against scipy, the verdict rule, the
uncertainty draw against Assumptions 1-2 and Table 2, the task sweep (seeded, resumable), the labels, and the
command's bad input. Short horizons and a few samples only; the full run is in docs/claims.json.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import binomtest
from typer.testing import CliRunner

import cftlab as cft
from cftlab import claims
from cftlab.cli import app

pytestmark = pytest.mark.xdist_group("claims")


@pytest.mark.parametrize("k,n", [(0, 1), (1, 1), (0, 20), (3, 20), (19, 20), (20, 20), (180, 200), (200, 200),
                                 (57, 113)])
def test_intervals_against_scipy(k, n):
    lo, hi = claims.wilson(k, n)
    ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert (lo, hi) == pytest.approx((ref.low, ref.high), abs=1e-12)
    lo, hi = claims.clopper_pearson(k, n)
    ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    assert (lo, hi) == pytest.approx((ref.low, ref.high), abs=1e-9)


def test_verdict_rule():
    """Reproduced when the lower end clears 0.9, not reproduced when the upper end is below it; 200/200, 190/200,
    170/200 and 150/200 fall on the three sides."""
    assert claims.verdict(*claims.wilson(200, 200)) == "reproduced"
    assert claims.verdict(*claims.wilson(190, 200)) == "reproduced"      # Wilson lower end 0.910
    assert claims.verdict(*claims.wilson(176, 200)) == "inconclusive"
    assert claims.verdict(*claims.wilson(150, 200)) == "not reproduced"
    assert claims.verdict(0.9, 0.95) == "reproduced" and claims.verdict(0.5, 0.8999) == "not reproduced"
    with pytest.raises(ValueError):
        claims.wilson(3, 2)


def _inter_cluster_sums(sc):
    cl = {i: k for k, c in enumerate(sc.graph.clusters) for i in c}
    sums: dict[tuple[int, int], float] = {}
    for j, i, a in sc.graph.edges:
        if cl[j] != cl[i]:
            sums[(i, cl[j])] = sums.get((i, cl[j]), 0.0) + a
    return sums


def test_the_draw_keeps_assumptions_1_2_and_its_ranges():
    sc = cft.load_scenario("paper")
    base = {(j, i): a for j, i, a in sc.graph.edges}
    for seed in (0, 1, 2**62):
        over, drawn = claims.perturbation(sc, seed)
        p = sc.with_overrides(over)
        p.topology().check()                                       # Assumptions 1-2 (raises otherwise)
        assert max(abs(v) for v in _inter_cluster_sums(p).values()) < 1e-12
        for j, i, a in p.graph.edges:
            f = a / base[(j, i)]
            assert 0.5 <= f <= 1.5
        for key in ("m1", "m2", "chi1", "chi2"):
            r = np.array(getattr(p.robots.nominal, key)) / np.array(getattr(p.robots.true, key))
            lo, hi = (0.7, 0.9) if key.startswith("m") else (0.8, 1.0)
            assert (r >= lo - 1e-12).all() and (r <= hi + 1e-12).all() and np.ptp(r) > 0
        assert p.robots.nominal.l1 == sc.robots.nominal.l1      # lengths are exact
        dphi = np.array(p.disturbance.phase) - np.array(sc.disturbance.phase)
        assert (np.abs(dphi) <= np.pi).all()
    assert claims.perturbation(sc, 7) == claims.perturbation(sc, 7)
    assert claims.perturbation(sc, 7)[0] != claims.perturbation(sc, 8)[0]


def test_scale_zero_is_table_2_and_the_designed_graph():
    """At uncertainty.scale = 0 every range collapses to its centre: the nominal model is Table 2 (0.8 m, 0.9 chi of
    the true one, independently stated in docs/model.md §9), the weights and phases are the scenario's, and the
    initial state is the centre of initial.q, initial.qd (0)."""
    sc = cft.load_scenario("paper", ["uncertainty.scale=0.0"])
    p = sc.with_overrides(claims.perturbation(sc, 3)[0])
    for key, f in (("m1", 0.8), ("m2", 0.8), ("chi1", 0.9), ("chi2", 0.9)):
        assert np.array(getattr(p.robots.nominal, key)) == pytest.approx(f * np.array(getattr(p.robots.true, key)),
                                                                         rel=1e-12)
    assert p.graph.edges == sc.graph.edges and p.graph.pinning == sc.graph.pinning
    assert p.disturbance.phase == pytest.approx(sc.disturbance.phase)
    assert p.initial.q == [0.0, 0.0] and p.initial.qd == [0.0, 0.0]


def test_scale_stretches_the_initial_range():
    sc = cft.load_scenario("paper", ["uncertainty.scale=1.5"])
    over, _ = claims.perturbation(sc, 0)
    assert over["initial.q"] == [-7.5, 7.5] and over["initial.qd"] == pytest.approx([-0.3, 0.3])


@pytest.mark.parametrize("override,message", [
    ("uncertainty.edge_weight=[1.5, 0.5]",
     "uncertainty.edge_weight = [1.5, 0.5]: expected [low, high] with low <= high"),
    ("uncertainty.scale=2.0", "uncertainty.edge_weight = [0.5, 1.5] at scale = 2 reaches 0: expected a range above 0"),
    ("uncertainty.nominal_ratio.g=[0.9, 1.1]", "uncertainty.nominal_ratio.g: is not a numeric per-robot key of "
                                                "robots.true"),
    ("uncertainty.scale=-1.0", "uncertainty.scale = -1.0"),
])
def test_bad_uncertainty_is_one_line_exit_2(override, message):
    r = CliRunner().invoke(app, ["check", "paper", "--set", override])
    assert r.exit_code == 2, r.output
    assert message in r.output and "Traceback" not in r.output


def _short(name="paper-learning", t_end=6.0):
    return cft.load_scenario(name, [f"simulation.t_end={t_end}"])


def test_claims_table_on_short_runs(tmp_path):
    """Three samples of paper-learning over 6 s (the windows shrink with the run; the numbers are not the claims):
    one record per claim and baseline with the fields of the issue, k/N and its Wilson interval, the labels."""
    res = claims.claims_table(3, 5, tmp_path / "c", regimes=[_short()])
    recs = res["records"]
    need = {"claim", "regime", "criterion", "successes", "samples", "ci_low", "ci_high", "verdict", "baseline"}
    assert all(need <= set(r) for r in recs)
    assert all(r["samples"] == 3 and 0 <= r["successes"] <= 3 for r in recs)
    for r in recs:
        assert (r["ci_low"], r["ci_high"]) == pytest.approx(claims.wilson(r["successes"], 3))
    by = {(r["key"], r["baseline"]): r for r in recs}
    khat, varpi = by[("khat", None)], by[("varpi", None)]
    assert khat["verdict"] == "holds by design" and "projection" in khat["by_design"]
    assert varpi["verdict"] == "holds by design" and "leakage" in varpi["by_design"]
    bases = {r["baseline"] for r in recs if r["key"] == "error"}
    assert len(bases) == 5 and any("matched β" in b for b in bases) and any("β = 50" in b for b in bases)
    assert any("α1 = 0" in b for b in bases) and any("α2 = 0" in b for b in bases)
    smooth = [r for r in recs if r["key"] == "smooth"]
    assert all("tanh" in r["conditional_on"] for r in smooth)
    designed = next(r for r in smooth if "same β" in r["baseline"])
    assert designed["exact_sign"]["samples"] == 3
    # the samples are stored: a second call computes nothing and gives the same records
    again = claims.claims_table(3, 5, tmp_path / "c", regimes=[_short()])
    assert again["records"] == recs
    assert again["sweeps"]["paper-learning"]["computed"] == 0 and res["sweeps"]["paper-learning"]["computed"] == 3
    md = claims.markdown(res)
    assert md.count("\n| ") == len(recs) + 1 and "holds by design" in md and "exact sign" in md


def test_paper_regime_labels_the_tanh_conditional_varpi_claim(tmp_path):
    """In paper (no leakage, tanh layer) 'varpi stays bounded' is measured, conditional on the layer, with the exact
    sign beside it; no paper's-beta baseline (the designed one is beta = 50)."""
    res = claims.claims_table(1, 0, tmp_path / "c", regimes=[_short("paper", 6.0)])
    by = {(r["key"], r["baseline"]): r for r in res["records"]}
    v = by[("varpi", None)]
    assert v["by_design"] is None and "tanh boundary layer" in v["conditional_on"]
    assert v["exact_sign"]["samples"] == 1
    assert not any("paper's β" in (r["baseline"] or "") for r in res["records"])
    assert by[("khat", None)]["verdict"] != "holds by design"


def test_sizes_and_figure(tmp_path):
    res = claims.claims_by_size([0.5, 1.0], 2, 0, tmp_path / "s", regimes=[_short(t_end=6.0)])
    keys = ("khat", "varpi", "smooth", "observer", "band", "error")
    assert {(r["size"], r["key"]) for r in res["rows"]} == {(s, k) for s in (0.5, 1.0) for k in keys}
    assert all(r["samples"] == 2 for r in res["rows"])
    assert {r["key"] for r in res["rows"] if r["plot"]} == {"khat", "varpi", "smooth"}
    assert all(r["exact_sign"] for r in res["rows"] if r["key"] == "smooth")
    fig = claims.plot_sizes(res)
    assert len(fig.axes) == 3
    fig.savefig(tmp_path / "s.png")


def _failing_task(sc, seed):
    if seed % 2:
        raise cft.errors.ConfigError("odd seed refused (test)")
    return {"x": float(sc.simulation.t_end), "seed_mod": seed % 7}


def test_task_sweep_fails_only_the_failing_sample_and_resumes(tmp_path):
    from cftlab.sweep import run_sweep, sample_seeds

    seeds = sample_seeds(0, 6)
    st = run_sweep(_short(), 6, 0, tmp_path / "t", task=_failing_task, batch=2, progress=False, max_chunks=1)
    assert st["computed"] == 2
    st = run_sweep(_short(), 6, 0, tmp_path / "t", task=_failing_task, batch=2, progress=False)
    assert st["computed"] == 4 and st["skipped"] == 2
    assert st["failed"] == sum(s % 2 for s in seeds)
    import csv

    rows = list(csv.DictReader((tmp_path / "t" / "metrics.csv").open()))
    assert [r["status"] for r in rows] == ["failed" if s % 2 else "ok" for s in seeds]
    assert all(r["error"] == "odd seed refused (test)" for r in rows if r["status"] == "failed")
    with pytest.raises(cft.errors.ConfigError, match="give summarize or task, not both"):
        run_sweep(_short(), 1, 0, tmp_path / "u", task=_failing_task, summarize=lambda ds: {})
    r = CliRunner().invoke(app, ["rerun", str(tmp_path / "t"), "0"])     # one line, exit 2: not one run to redo
    assert r.exit_code == 2
    assert "is a sweep of the task tests.test_claims_stats._failing_task" in " ".join(r.output.split())


def test_from_file_prints_the_stored_table(tmp_path):
    res = claims.claims_table(1, 0, tmp_path / "c", regimes=[_short()])
    (tmp_path / "r.json").write_text(json.dumps(res))
    r = CliRunner().invoke(app, ["claims", "--from", str(tmp_path / "r.json"), "--markdown"])
    assert r.exit_code == 0, r.output
    assert r.output.strip() == claims.markdown(res).strip()
    r = CliRunner().invoke(app, ["claims", "--from", str(tmp_path / "r.json")], env={"COLUMNS": "250"})
    assert r.exit_code == 0 and "holds by design" in r.output


@pytest.mark.parametrize("args,message", [
    (["--samples", "0"], "--samples = 0: expected 1 <= samples <= 100,000"),
    (["--samples", "100001"], "--samples = 100001: expected 1 <= samples <= 100,000"),
    (["--size-samples", "0"], "--size-samples = 0: expected 1 <= samples <= 100,000"),
    (["--seed", str(2**63)], f"--seed = {2**63}: expected an integer 0 <= seed < 2**63"),
    (["--workers", "0"], "--workers = 0: expected >= 1"),
    (["--sizes", "1,big"], "--sizes = '1,big': 'big' is not a number"),
    (["--scheduler", "garbage://x"], "--scheduler = 'garbage://x': expected a Dask scheduler address"),
    (["--from", "{tmp}/missing.json"], "--from = '{tmp}/missing.json': no such file"),
    (["--from", "{tmp}/bad.json"], "--from = '{tmp}/bad.json': not a readable JSON file"),
    (["--from", "{tmp}/other.json"], "--from = '{tmp}/other.json': format = 'x', expected 'cftlab-claims/1'"),
    (["--json", "{tmp}"], "--json = '{tmp}': is a directory; expected a file name"),
])
def test_claims_bad_input_is_one_line_exit_2(tmp_path, args, message):
    (tmp_path / "bad.json").write_text("{not json")
    (tmp_path / "other.json").write_text('{"format": "x"}')
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    r = CliRunner().invoke(app, ["claims", "--out", str(tmp_path / "o"), *args], env={"COLUMNS": "250"})
    assert r.exit_code == 2, r.output
    assert message.replace("{tmp}", str(tmp_path)) in " ".join(r.output.split()), r.output
    assert "Traceback" not in r.output and not (tmp_path / "o").exists()


def test_dask_scheduler_gives_the_same_records(tmp_path):
    """The samples do not depend on where they ran: two samples through a local Dask cluster equal the in-process
    ones, record for record."""
    distributed = pytest.importorskip("dask.distributed")
    local = claims.claims_table(2, 9, tmp_path / "local", regimes=[_short()])
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        remote = claims.claims_table(2, 9, tmp_path / "dask", regimes=[_short()], scheduler=cluster.scheduler_address)
    assert remote["records"] == local["records"]
    assert remote["sweeps"]["paper-learning"]["computed"] == 2
