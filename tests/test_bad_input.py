"""Bad input and misleading output (issue "Every bad input and fault handled as promised"): each case gives a
one-line error with its exact exit code, or says plainly what a result holds."""


import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

import cftlab as cft
from cftlab.cli import app
from cftlab.errors import ConfigError, ScenarioError
from cftlab.results import seal_file

from .clitools import cli, make_probe

runner = CliRunner()


def bad_leader(t):
    if t > 0.05:
        raise RuntimeError("boom")
    return ([0.0, 0.0], [0.0, 0.0], [0.0, 0.0])


def wrong_shape_leader(t):
    return ([0.0, 0.0, 0.0], [0.0, 0.0], [0.0, 0.0])


@pytest.mark.parametrize(("fn", "pattern"), [
    ("bad_leader", r"^leaders\.0\.target = 'tests\.test_bad_input:bad_leader' raised RuntimeError at t = 0\.05"),
    ("wrong_shape_leader", r"^leaders\.0\.target = .* returned shape"),
])
def test_python_leader_errors_are_one_line(fn, pattern):
    sc = cft.load_scenario("paper", [f'leaders.0={{kind = "python", target = "tests.test_bad_input:{fn}"}}',
                                     "simulation.t_end=0.1"], allow_python=True)
    with pytest.raises(ScenarioError, match=pattern) as info:
        cft.simulate(sc, seed=0, progress=False)
    assert "\n" not in str(info.value)


def test_python_leader_error_through_the_cli_exits_2(tmp_path):
    path = tmp_path / "s.toml"
    sc = cft.load_scenario("paper", ['leaders.0={kind = "python", target = "tests.test_bad_input:bad_leader"}',
                                     "simulation.t_end=0.1"], allow_python=True)
    path.write_text(sc.to_toml())
    r = cli(["--allow-python", "run", str(path), "--out", str(tmp_path / "o"), "--no-progress"])
    assert r.code == 2
    assert r.one_line_error().startswith("error: leaders.0.target = 'tests.test_bad_input:bad_leader' raised "
                                         "RuntimeError at t = 0.05")
    assert not (tmp_path / "o").exists()


def test_tiny_step_is_refused_with_a_memory_estimate():
    sc = cft.load_scenario("paper", ["simulation.dt=1e-9", "simulation.record_every=1e-9", "simulation.t_end=1.0"])
    with pytest.raises(ConfigError, match=r"^simulation: the records of this run need about [\d.]+ GiB .*--stream"):
        cft.simulate(sc, seed=0, progress=False)


def test_record_every_beyond_t_end_is_refused():
    with pytest.raises(ScenarioError, match=r"^simulation\.record_every = 2\.0: expected <= t_end = 1\.0"):
        cft.load_scenario("paper", ["simulation.t_end=1.0", "simulation.record_every=2.0"])


def test_unsettled_run_says_so_and_na_metrics(tmp_path):
    out = tmp_path / "o"
    r = runner.invoke(app, ["run", "paper", "--t-end", "0.3", "--out", str(out), "--no-progress"],
                      env={"COLUMNS": "200"})
    assert r.exit_code == 0
    assert "settled (all |e_i| within ±band until the end)" in r.output
    line = next(ln for ln in r.output.splitlines() if "settled (all" in ln)
    assert "no" in line
    assert "n/a (run shorter than 5 s)" in r.output


def test_result_file_problems_are_one_line(tmp_path):
    res = cft.simulate("paper", seed=0, t_end=0.1, progress=False)
    p = res.save(tmp_path / "r.nc")
    r = runner.invoke(app, ["summary", str(tmp_path)])
    assert r.exit_code == 2 and "is a directory" in r.output
    ds = xr.open_dataset(p).load()
    ds.drop_vars("tau").to_netcdf(tmp_path / "notau.nc")
    r = runner.invoke(app, ["figures", str(tmp_path / "notau.nc"), "--no-fig11"])   # edited: the checksum says so
    assert r.exit_code == 2 and "do not match the checksum" in r.output
    seal_file(tmp_path / "notau.nc")   # edited and sealed again: the missing variable is named
    r = runner.invoke(app, ["figures", str(tmp_path / "notau.nc"), "--no-fig11"])
    assert r.exit_code == 2 and "variable 'tau' is missing" in r.output
    assert not (tmp_path / "figures").exists()
    bad = ds.copy()
    bad.attrs["scenario_toml"] = "this is = = not toml"
    bad.to_netcdf(tmp_path / "badtoml.nc")
    seal_file(tmp_path / "badtoml.nc")
    r = runner.invoke(app, ["figures", str(tmp_path / "badtoml.nc")])
    assert r.exit_code == 2 and "scenario_toml is not valid TOML" in r.output


def test_figures_default_next_to_the_result_and_animate_suffix(tmp_path):
    res = cft.simulate("paper", seed=0, t_end=0.1, progress=False)
    p = res.save(tmp_path / "run" / "result.nc")
    r = runner.invoke(app, ["figures", str(p), "--no-fig11"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "run" / "figures" / "fig5.png").is_file()
    r = runner.invoke(app, ["animate", str(p), "--out", str(tmp_path / "a.txt")])
    assert r.exit_code == 2 and "expected a .gif or .mp4" in r.output
    assert not (tmp_path / "a.gif").exists()


@pytest.fixture
def probe(tmp_path, monkeypatch):
    """A module that exists and records (then refuses) its import: a marker file appears when it is imported."""
    return make_probe(tmp_path, monkeypatch)


def _crafted(tmp_path, how: str) -> str:
    import tomli_w

    res = cft.simulate("paper", seed=0, t_end=0.1, progress=False)
    ds = res.ds.copy()
    sc = cft.load_scenario("paper").to_dict()
    if how == "leader":
        sc["leaders"][0] = {"kind": "python", "target": "cftlab_probe_mod:f"}
    else:
        sc["plugins"] = ["cftlab_probe_mod"]
    ds.attrs["scenario_toml"] = tomli_w.dumps(sc)
    path = tmp_path / f"crafted-{how}.nc"
    ds.to_netcdf(path)
    seal_file(path)   # a valid checksum: the file is well-formed, only its content is hostile
    return str(path)


@pytest.mark.parametrize("how", ["leader", "plugin"])
def test_result_naming_python_code_never_runs_it(tmp_path, probe, monkeypatch, how):
    """A crafted result whose scenario names a module (as a python leader or a plugin): summary, animate and
    figures --no-fig11 never import it, even with CFTLAB_ALLOW_PYTHON=1; Fig. 11's re-simulation is refused without
    the opt-in and names the module; with the opt-in it says which module it imports before doing so."""
    from cftlab.cli import main

    path = _crafted(tmp_path, how)
    monkeypatch.setenv("CFTLAB_ALLOW_PYTHON", "1")
    for args in (["summary", path],
                 ["animate", path, "--out", str(tmp_path / "a.gif"), "--frames", "3"],
                 ["figures", path, "--no-fig11", "--out", str(tmp_path / "f")]):
        assert main(args, standalone_mode=False) == 0, args
        assert not probe.exists(), f"{args[0]} imported the module named by the result"
    assert (tmp_path / "a.gif").is_file() and (tmp_path / "f" / "fig5.png").is_file()
    monkeypatch.delenv("CFTLAB_ALLOW_PYTHON")
    r = runner.invoke(app, ["figures", path, "--out", str(tmp_path / "g")])
    assert r.exit_code == 2 and "names the Python module(s) 'cftlab_probe_mod'" in r.output
    assert "--allow-python" in r.output and not probe.exists() and not (tmp_path / "g").exists()
    r = runner.invoke(app, ["--allow-python", "figures", path, "--out", str(tmp_path / "g")])
    assert "importing the Python module(s) 'cftlab_probe_mod' named by the result" in r.output
    assert probe.exists()   # the opt-in was given and the module named: now it is imported
    assert r.exit_code == 2 and not (tmp_path / "g").exists()


def test_run_given_a_directory_says_so(tmp_path):
    r = runner.invoke(app, ["run", str(tmp_path), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "is a directory; expected a .toml file" in r.output


def test_help_shows_every_generate_key_at_80_columns():
    r = runner.invoke(app, ["run", "--help"], env={"COLUMNS": "80"}, terminal_width=80)
    text = " ".join(r.output.split())
    for key in ("n_clusters", "robots_per_cluster", "seed", "t_end", "spread", "pairs_per_cluster"):
        assert key in text, key
    assert "…" not in r.output.split("--generate")[1].split("--backend")[0]


def test_generate_accepts_spaces():
    from cftlab.scenarios import parse_generate

    assert parse_generate("n_clusters=2, robots_per_cluster=3") == {"n_clusters": 2, "robots_per_cluster": 3}


def test_switching_a_leader_kind_explains_how():
    with pytest.raises(ScenarioError, match=r"to switch a leader's kind, set its whole table"):
        cft.load_scenario("paper", ['leaders.0.kind="sinusoid"'])
    sc = cft.load_scenario("paper", ['leaders.0={kind = "sinusoid", amplitude = [1.0], omega = [0.5]}'])
    assert sc.leaders[0].kind == "sinusoid"


def test_edge_indices_stay_integers_and_fractional_ones_are_refused():
    import tomllib

    d = tomllib.loads(cft.load_scenario("paper").to_toml())
    assert all(isinstance(e[0], int) and isinstance(e[1], int) for e in d["graph"]["edges"])
    with pytest.raises(ScenarioError, match=r"^graph\.edges\.0 = \[1\.5, 2, 1\.0\]: robot indices must be whole"):
        cft.load_scenario("paper", ["graph.edges.0=[1.5, 2, 1.0]"])


def test_sweep_grid_values_stay_numbers(tmp_path):
    from cftlab.sweep import run_sweep

    sc = cft.load_scenario("paper", ["simulation.t_end=0.05"])
    run_sweep(sc, 1, 0, tmp_path / "s", grid=[("controller.beta", [40.0, 50.0])], batch=1, progress=False)
    with xr.open_dataset(tmp_path / "s" / "sweep.nc") as ds:
        assert np.issubdtype(ds["grid:controller.beta"].dtype, np.number)
        assert sorted(ds["grid:controller.beta"].values.tolist()) == [40.0, 50.0]
    import json
    import tomllib

    man = json.loads((tmp_path / "s" / "sweep.json").read_text())
    edges = tomllib.loads(man["scenario_toml"])["graph"]["edges"]
    assert all(isinstance(e[0], int) and isinstance(e[1], int) for e in edges)


def test_large_generate_says_so_at_once_and_summarises_bounds():
    r = runner.invoke(app, ["check", "paper", "--generate", "n_clusters=100, robots_per_cluster=100"],
                      env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    assert r.output.splitlines()[0].startswith("generating a network of 10,000 robots in 100 clusters")
    assert "100 leaders, from 0.375 to 0.375" in r.output


def test_public_entry_points_validate_shapes():
    """The compiled kernel does not check bounds, so every public entry point checks shapes (no silent wrong
    numbers when, e.g., d = N)."""
    model = cft.load_scenario("paper").build()
    n = model.layout.size
    with pytest.raises(ValueError, match=r"x must have shape \(n,\) or \(B, n\) with n = 310"):
        model.rhs(0.0, np.zeros(n - 1))
    with pytest.raises(ValueError, match="q0 must have shape"):
        model.initial_state(np.zeros((2, 10)), np.zeros((10, 2)))
    with pytest.raises(ValueError, match="same shape"):
        model.plant.inertia(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="same shape"):
        model.plant.coriolis(np.zeros((10, 2)), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="C-contiguous float64"):
        model.run(np.zeros((1, n), dtype=np.float32), 0, 1, 5e-4, 1, False)


def test_result_without_scenario_toml(tmp_path):
    res = cft.simulate("paper", seed=0, t_end=0.1, progress=False)
    ds = res.ds.copy()
    del ds.attrs["scenario_toml"]
    ds.to_netcdf(tmp_path / "noscen.nc")
    seal_file(tmp_path / "noscen.nc")
    r = runner.invoke(app, ["figures", str(tmp_path / "noscen.nc"), "--out", str(tmp_path / "f")])
    assert r.exit_code == 2 and "scenario_toml is missing or empty" in r.output
