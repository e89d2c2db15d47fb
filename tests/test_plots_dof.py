"""plots.py for any number of joints d: per-joint panel layouts, Fig. 5 / animation fallbacks for d != 2, Fig. 9
without adaptive parameters. Synthetic results (no simulation) for d = 1, 2, 3, 7, plus one short real run."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
import xarray as xr
from PIL import Image
from typer.testing import CliRunner

import cftlab as cft
from cftlab import plots
from cftlab.cli import app
from cftlab.results import FORMAT, Result

DOFS = [1, 2, 3, 7]
CLUSTER = [1, 1, 2, 2]
SIGNALS = ("q", "qd", "xhat", "vhat", "ahat", "e", "ed", "xtilde", "vtilde", "atilde", "e_hat", "ed_hat", "s",
           "tau", "tau1", "tau2", "psi", "F", "eps")


@pytest.fixture(scope="module")
def paper_toml():
    return cft.load_scenario("paper").to_toml()


def synthetic(d, toml, nt=200, t_end=4.0, khat="norm", controller=None, seed=0):
    """A Result with every recorded variable, built from decaying sinusoids: N = 4 robots in 2 clusters.

    ``khat``: "norm" records ``Khat_norm`` and ``varpi``, "full" the whole ``Khat`` and ``varpi``, None neither.
    """
    rng = np.random.default_rng(seed)
    n, n_lead = len(CLUSTER), 2
    t = np.linspace(0.0, t_end, nt)
    tt = t[:, None, None]

    def decaying(scale, shape=(n, d)):
        amp = scale * rng.uniform(0.5, 1.5, shape)
        w = rng.uniform(1.0, 4.0, shape)
        ph = rng.uniform(0, 2 * np.pi, shape)
        return amp * np.exp(-1.2 * tt) * np.cos(w * tt + ph)

    j = np.arange(d)[None, None, :]
    k = np.arange(n_lead)[None, :, None]
    x0 = np.sin(0.8 * tt + 0.7 * j + 1.3 * k)
    v0 = 0.8 * np.cos(0.8 * tt + 0.7 * j + 1.3 * k)
    a0 = -0.64 * np.sin(0.8 * tt + 0.7 * j + 1.3 * k)
    offsets = 0.3 * np.cos(np.arange(n)[:, None] * np.pi / 2 + np.arange(d)[None, :])
    lead = np.array(CLUSTER) - 1
    e = decaying(1.0)
    sig = {"e": e, "ed": -1.2 * e + decaying(0.5), "q": x0[:, lead] + offsets + e, "qd": v0[:, lead] + decaying(0.5),
           "xtilde": decaying(0.3), "vtilde": decaying(0.3), "atilde": decaying(0.3)}
    sig["xhat"], sig["vhat"], sig["ahat"] = (x0[:, lead] + sig["xtilde"], v0[:, lead] + sig["vtilde"],
                                             a0[:, lead] + sig["atilde"])
    for name in SIGNALS:
        if name not in sig:
            sig[name] = decaying(5.0 if name in ("tau", "tau1", "tau2", "psi", "F", "eps") else 1.0)
    dims = ("time", "robot", "axis")
    data = {name: (dims, sig[name].astype(np.float32)) for name in SIGNALS}
    data.update({name: (("time", "leader", "axis"), v.astype(np.float32))
                 for name, v in (("x0", x0), ("v0", v0), ("a0", a0))})
    data["offsets"] = (("robot", "axis"), offsets)
    data["cluster"] = (("robot",), np.array(CLUSTER))
    growth = (1.0 - np.exp(-t))[:, None] * rng.uniform(0.5, 2.0, n)[None, :]
    if khat == "norm":
        data["Khat_norm"] = (("time", "robot"), growth.astype(np.float32))
    elif khat == "full":
        w = growth[:, :, None, None] * rng.uniform(-1, 1, (1, n, 5, d))
        data["Khat"] = (("time", "robot", "neuron", "axis"), w.astype(np.float32))
    if khat is not None:
        data["varpi"] = (("time", "robot"), (0.5 * growth).astype(np.float32))
    attrs = {"format": FORMAT, "scenario_name": "paper", "scenario_toml": toml, "seed": seed, "dof": d,
             "dt": 1e-3, "status": "complete"}
    if controller is not None:
        attrs["controller"] = controller
    ds = xr.Dataset(data, coords={"time": t, "robot": np.arange(1, n + 1), "axis": np.arange(1, d + 1),
                                  "leader": np.arange(1, n_lead + 1)}, attrs=attrs)
    if khat == "full":
        ds = ds.assign_coords(neuron=np.arange(1, 6))
    return Result(ds)


def expected_axes(name, d):
    return {"fig5": 1 if d == 2 else d, "fig6": 3 * d, "fig9": 2, "fig11": 2 if d == 2 else d}.get(name, d)


def check_figure(fig, n_axes, name=""):
    """n_axes panels, each with data and labelled axes with units (a panel sharing its y axis with a labelled
    one, as in the paper's Fig. 11, may leave its y label out)."""
    axes = fig.get_axes()
    assert len(axes) == n_axes, f"{name}: {len(axes)} axes, expected {n_axes}"
    for ax in axes:
        assert ax.has_data(), f"{name}: empty panel {ax.get_title()!r}"
        x = ax.get_xlabel()
        y = ax.get_ylabel() or next((o.get_ylabel() for o in ax.get_shared_y_axes().get_siblings(ax)
                                     if o.get_ylabel()), "")
        assert x and y, f"{name}: unlabelled axis {ax.get_title()!r}"
        assert "(" in x and ")" in y, f"{name}: labels without units: {x!r}, {y!r}"
    fig.canvas.draw()
    assert np.asarray(fig.canvas.buffer_rgba()).std() > 5  # not a blank canvas


def grid_shape(fig):
    """(rows, columns) actually used by the axes of a figure."""
    specs = [ax.get_subplotspec() for ax in fig.get_axes()]
    return len({s.rowspan.start for s in specs}), len({s.colspan.start for s in specs})


@pytest.mark.parametrize("d", DOFS)
@pytest.mark.parametrize("name", sorted(plots.FIGURES))
def test_figures_any_dof(paper_toml, d, name):
    res = synthetic(d, paper_toml)
    fig = plots.FIGURES[name](res)
    try:
        check_figure(fig, expected_axes(name, d), f"{name}, d = {d}")
        if name != "fig9" and not (name == "fig5" and d == 2):
            rows, cols = grid_shape(fig)
            per_block = -(-d // min(d, plots.MAX_COLS))
            assert cols == min(d, plots.MAX_COLS)
            assert rows == per_block * (3 if name == "fig6" else 1)
    finally:
        plt.close(fig)


@pytest.mark.parametrize("d", DOFS)
def test_fig11_any_dof(paper_toml, d):
    comp, nocomp = synthetic(d, paper_toml), synthetic(d, paper_toml, seed=1, controller="ft-no-compensation")
    fig = plots.fig11(comp, nocomp)
    check_figure(fig, expected_axes("fig11", d), f"fig11, d = {d}")
    assert all("N m" in ax.get_ylabel() for ax in fig.get_axes()[: 1 if d == 2 else d])
    if d != 2:
        for ax in fig.get_axes():
            assert len(ax.get_lines()) == 2  # both runs overlaid per joint
    plt.close(fig)


def test_fig11_rejects_mismatched_dof(paper_toml):
    with pytest.raises(ValueError, match="joints"):
        plots.fig11(synthetic(3, paper_toml), synthetic(2, paper_toml))


def test_fig5_joint_space_fallback(paper_toml):
    fig = plots.fig5(synthetic(3, paper_toml), times=[1.0, 2.0, 3.0, 4.0])
    for a, ax in enumerate(fig.get_axes()):
        assert ax.get_ylabel() == f"$q_{{i,{a + 1}}}$ (rad)"
        assert ax.get_xlabel() == "time $t$ (s)"
        assert len(ax.get_lines()) >= 2 * 4  # 4 robots + their 4 dashed references (+ the time markers)
    assert "references" in fig._suptitle.get_text()
    plt.close(fig)


@pytest.mark.parametrize("khat", ["norm", "full"])
def test_fig9_adaptive_parameters(paper_toml, khat):
    res = synthetic(3, paper_toml, khat=khat)
    fig = plots.fig9(res)
    check_figure(fig, 2, "fig9")
    drawn = fig.get_axes()[0].get_lines()[0].get_ydata()
    np.testing.assert_allclose(drawn, plots.khat_norm(res.ds)[:, 0])
    plt.close(fig)


@pytest.mark.parametrize("kind", ["pd-consensus", "ntsm"])
def test_fig9_without_adaptive_parameters(paper_toml, kind):
    fig = plots.fig9(synthetic(2, paper_toml, khat=None, controller=kind))
    (ax,) = fig.get_axes()
    texts = " ".join(t.get_text() for t in ax.texts)
    assert f"no adaptive parameters for controller {kind}" in texts
    fig.canvas.draw()
    plt.close(fig)


def test_fig9_kind_from_scenario_toml(paper_toml):
    fig = plots.fig9(synthetic(1, paper_toml, khat=None))  # no ``controller`` attribute: read the toml
    assert "controller hfna" in fig.get_axes()[0].texts[0].get_text()
    plt.close(fig)


@pytest.mark.parametrize("d", DOFS)
def test_save_figures_png_any_dof(paper_toml, d, tmp_path):
    res, base = synthetic(d, paper_toml), synthetic(d, paper_toml, seed=1, controller="ft-no-compensation")
    paths = plots.save_figures(res, tmp_path, baseline=base, formats=("png",))
    assert sorted(p.name for p in paths) == sorted(f"fig{k}.png" for k in range(5, 12))
    for p in paths:
        with Image.open(p) as im:
            assert im.format == "PNG" and min(im.size) > 200
        assert p.stat().st_size > 5000


@pytest.mark.parametrize("d", DOFS)
def test_animation_any_dof(paper_toml, d, tmp_path):
    paths = plots.animate(synthetic(d, paper_toml), tmp_path / f"anim{d}.gif", fps=5, frames=6, mp4=False)
    assert [p.suffix for p in paths] == [".gif"]
    with Image.open(paths[0]) as im:
        assert im.n_frames == 6 and im.size[0] > 200


# --- a real, short paper run --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def real_pair():
    res = cft.simulate("paper", seed=0, t_end=1.0, progress=False)
    base = cft.simulate(res.scenario.with_overrides({"controller.kind": "ft-no-compensation"}), res.seed,
                        progress=False)  # the companion run, as ``cftlab figures`` makes it
    return res, base


def test_real_run_all_figures(real_pair, tmp_path):
    res, base = real_pair
    assert res.ds.attrs["dof"] == 2
    for name, f in plots.FIGURES.items():
        fig = f(res)
        check_figure(fig, expected_axes(name, 2), name)
        plt.close(fig)
    fig = plots.fig11(res, base)
    check_figure(fig, 2, "fig11")
    plt.close(fig)
    paths = plots.save_figures(res, tmp_path, baseline=base)
    assert sorted(p.name for p in paths) == sorted(f"fig{k}.{e}" for k in range(5, 12) for e in ("png", "pdf"))
    assert all(p.stat().st_size > 5000 for p in paths)
    gif = plots.animate(res, tmp_path / "anim.gif", fps=5, frames=4, mp4=False)[0]
    with Image.open(gif) as im:
        assert im.n_frames == 4


def test_real_run_cli_figures(real_pair, tmp_path):
    """``cftlab figures`` on a saved result simulates the companion run itself and writes Figs. 5-11."""
    path = real_pair[0].save(tmp_path / "result.nc")
    out = tmp_path / "figs"
    r = CliRunner().invoke(app, ["figures", str(path), "--out", str(out), "--no-progress"])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == sorted(f"fig{k}.{e}" for k in range(5, 12)
                                                           for e in ("png", "pdf"))


def test_real_run_without_adaptive_parameters(real_pair):
    ds = real_pair[0].ds.drop_vars(["Khat_norm", "varpi"])
    ds.attrs["controller"] = "pd-consensus"
    fig = plots.fig9(Result(ds))
    assert "no adaptive parameters for controller pd-consensus" in fig.get_axes()[0].texts[0].get_text()
    plt.close(fig)


def test_fig9_only_adaptive_bound(paper_toml):
    res = synthetic(3, paper_toml)
    res = Result(res.ds.drop_vars("Khat_norm"))
    fig = plots.fig9(res)
    ax_k, ax_v = fig.get_axes()
    assert not ax_k.has_data() and "no RBF weights" in ax_k.texts[0].get_text()
    assert ax_v.has_data() and "varpi" in ax_v.get_ylabel()
    plt.close(fig)
