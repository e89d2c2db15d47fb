import csv

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

import cftlab as cft
from cftlab import plots
from cftlab.cli import app
from cftlab.compare import compare, parse_seeds
from cftlab.errors import ConfigError
from cftlab.metrics import comparison_metrics

pytestmark = pytest.mark.xdist_group("plots_compare")   # its module fixtures are computed once (pyproject)

runner = CliRunner()


@pytest.fixture(scope="module")
def short_pair():
    sc = cft.load_scenario("paper", ["simulation.t_end=1.0"])
    comp = cft.simulate(sc, seed=0, progress=False)
    nocomp = cft.simulate(sc.with_overrides({"controller.kind": "ft-no-compensation"}), seed=0, progress=False)
    return comp, nocomp


def _labels(ax):
    return ax.get_xlabel(), ax.get_ylabel()


@pytest.mark.parametrize(("name", "n_axes"), [("fig5", 1), ("fig6", 6), ("fig7", 2), ("fig8", 2), ("fig9", 2),
                                              ("fig10", 2)])
def test_figures(short_pair, name, n_axes):
    fig = plots.FIGURES[name](short_pair[0])
    axes = fig.get_axes()
    assert len(axes) == n_axes
    for ax in axes:
        x, y = _labels(ax)
        assert x and y, f"{name}: unlabelled axis"
        assert ax.has_data()
    assert "(s)" in axes[-1].get_xlabel() or "(rad)" in axes[-1].get_xlabel()
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())
    assert img.std() > 5  # not a blank canvas


def test_fig11_and_save(short_pair, tmp_path):
    fig = plots.fig11(*short_pair)
    assert len(fig.get_axes()) == 2 and all(ax.has_data() for ax in fig.get_axes())
    assert "N m" in fig.get_axes()[0].get_ylabel()
    paths = plots.save_figures(short_pair[0], tmp_path, baseline=short_pair[1])
    names = sorted(p.name for p in paths)
    assert names == sorted(f"fig{k}.{e}" for k in range(5, 12) for e in ("png", "pdf"))
    assert all(p.stat().st_size > 5000 for p in paths)


def test_robots_coloured_by_cluster(short_pair):
    cols, styles = plots._colors(short_pair[0])
    assert cols[0] == cols[1] == cols[2] != cols[3] == cols[6] != cols[7]
    assert styles[0] != styles[1]


def test_animation(short_pair, tmp_path):
    paths = plots.animate(short_pair[0], tmp_path / "anim.gif", fps=5, frames=6, mp4=False)
    assert paths[0].suffix == ".gif"
    im = Image.open(paths[0])
    assert im.n_frames == 6 and im.size[0] > 200


def test_comparison_metrics_closed_form(short_pair):
    ds = short_pair[0].ds.copy()
    t = ds["time"].values
    ds["tau"].values[:] = 0.0
    ds["tau"].values[:, 0, 0] = np.where(np.arange(len(t)) % 2 == 0, 1.0, -1.0)  # ±1 switching on robot 1
    m = comparison_metrics(ds, after=0.5)
    late = t >= 0.5
    assert m["chattering"] == pytest.approx(2.0 * (late.sum() - 1) / (10 * (t[-1] - 0.5)))
    assert m["control_energy"] == pytest.approx(t[-1])
    assert m["peak_torque"] == 1.0


def test_parse_seeds():
    assert parse_seeds("0-3") == [0, 1, 2, 3]
    assert parse_seeds("1,4, 7") == [1, 4, 7]
    assert parse_seeds("0-1,5") == [0, 1, 5]
    for bad in ("", "a", "3-1", "-2"):
        with pytest.raises(ConfigError, match="--seeds"):
            parse_seeds(bad)


def test_compare_reproducible(tmp_path):
    sc = cft.load_scenario("paper", ["simulation.t_end=0.4"])
    a = compare(sc, ["hfna", "pd-consensus"], [0, 1], record_every=0.01, progress=False)
    b = compare(sc, ["hfna", "pd-consensus"], [0, 1], record_every=0.01, progress=False)
    assert a["rows"] == b["rows"] and a["summary"] == b["summary"]
    assert {r["controller"] for r in a["rows"]} == {"hfna", "pd-consensus"} and len(a["rows"]) == 4
    with pytest.raises(ConfigError, match="not one of"):
        compare(sc, ["hfna", "lqr"], [0], progress=False)


def test_cli_compare_figures_animate(tmp_path):
    out = tmp_path / "cmp"
    r = runner.invoke(app, ["compare", "paper", "--controllers", "hfna,ntsm", "--seeds", "0-1", "--record-every",
                            "0.01", "--set", "simulation.t_end=0.3", "--out", str(out), "--no-progress"])
    assert r.exit_code == 0, r.output
    assert {p.name for p in out.iterdir()} == {"compare.csv", "compare_summary.csv", "compare.png", "compare.pdf"}
    with open(out / "compare.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(x["controller"], x["seed"]) for x in rows] == [("hfna", "0"), ("hfna", "1"), ("ntsm", "0"), ("ntsm", "1")]
    assert "peak |τ|" in r.output
    run = tmp_path / "run"
    assert runner.invoke(app, ["run", "paper", "--t-end", "0.3", "--out", str(run), "--no-progress"]).exit_code == 0
    r = runner.invoke(app, ["figures", str(run / "result.nc"), "--out", str(tmp_path / "figs"), "--no-progress"])
    assert r.exit_code == 0, r.output
    assert len(list((tmp_path / "figs").glob("fig*.png"))) == 7
    r = runner.invoke(app, ["animate", str(run / "result.nc"), "--out", str(tmp_path / "a.gif"), "--frames", "4"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "a.gif").stat().st_size > 1000
    r = runner.invoke(app, ["compare", "paper", "--controllers", "hfna,lqr", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "lqr" in r.output and not (tmp_path / "x").exists()
    r = runner.invoke(app, ["figures", str(tmp_path / "missing.nc")])
    assert r.exit_code == 2 and "does not exist" in r.output


def test_baselines_build_and_run():
    for kind in ("smc-sign", "pd-consensus", "ntsm", "ft-no-compensation"):
        sc = cft.load_scenario("paper", [f'controller.kind="{kind}"', "simulation.t_end=0.1"])
        r = cft.simulate(sc, seed=0, progress=False)
        assert np.isfinite(r.ds["tau"].values).all()
        if kind == "ft-no-compensation":
            assert np.all(r.ds["Khat_norm"].values == 0) and np.all(r.ds["varpi"].values == 0)
        elif kind != "smc-sign":  # no adaptive state at all
            assert "Khat_norm" not in r.ds and "varpi" not in r.ds
    with pytest.raises(cft.errors.ScenarioError, match="controller.ntsm"):
        cft.load_scenario("paper", ['controller.kind="ntsm"', "controller.ntsm.p=5", "controller.ntsm.q=5"]).build()


@pytest.fixture(scope="module")
def paper_controllers():
    """Seed 0, full horizon, recorded every 2 ms, for hfna, smc-sign and ft-no-compensation."""
    comp = compare(cft.load_scenario("paper"), ["hfna", "smc-sign", "ft-no-compensation"], [0], record_every=0.002,
                   progress=False)
    return {r["controller"]: r for r in comp["rows"]}


@pytest.mark.slow
def test_exact_sign_chatters(paper_controllers):
    """spec §10: with the exact sign the torque chatters; the tanh layer removes it (>= 10x).

    The exact sign's final error is set by the step, through the chattering amplitude, so it is not asserted.
    Measured on seed 0: 0.0035 rad with rkc10 at 5e-4 s (hfna: 0.0064). With RK4 at 5e-4 s it was
    0.0157 +- 0.0013 rad over seeds 0-9."""
    h, s = paper_controllers["hfna"], paper_controllers["smc-sign"]
    assert s["chattering"] >= 10 * h["chattering"]


@pytest.mark.slow
def test_fig11_compensation_claim(paper_controllers):
    """The paper's Fig. 11 claim: deadzone compensation gives a smaller steady-state error and a smoother
    torque than the same fixed-time loop without it.

    Measured (seeds 0-9, README): the claim is NOT reproduced. With beta = 50 the robust term dominates,
    the RBF network (width 20 on [-2pi, 2pi]) acts as a near-constant bias, and compensation changes the
    RMS error after 5 s (+2.8 %), the final error (+2 %) and the chattering index (< 0.1 %) by a few
    percent at most, in the wrong direction for the error. This test asserts what is measured: the two
    controllers are within 5 % of each other on all three, and compensation is not better on the
    steady-state error by more than 1 %.
    """
    h, n = paper_controllers["hfna"], paper_controllers["ft-no-compensation"]
    for k in ("rms_error_after", "final_error", "chattering"):
        assert abs(h[k] - n[k]) <= 0.05 * n[k], k
    assert h["rms_error_after"] >= 0.99 * n["rms_error_after"]
