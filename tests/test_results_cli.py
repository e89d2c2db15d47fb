import json

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

import cftlab as cft
from cftlab.cli import app
from cftlab.errors import ResultError, SimulationDiverged

runner = CliRunner()


@pytest.fixture(scope="module")
def short_run(paper):
    return cft.simulate(paper, seed=3, t_end=0.3, progress=False)


def test_result_contents(short_run, paper):
    ds = short_run.ds
    assert ds.sizes == {"time": 31, "robot": 10, "axis": 2, "neuron": 10, "leader": 3}
    for k in ("q", "qd", "xhat", "vhat", "ahat", "s", "tau", "tau1", "psi", "Khat_norm", "varpi", "eps", "F",
              "x0", "v0", "a0", "e", "ed", "xtilde", "vtilde", "atilde"):
        assert k in ds, k
        assert np.isfinite(ds[k].values).all(), k
    a = ds.attrs
    assert a["seed"] == 3 and a["integrator"] == "rkc10" and a["dt"] == 5e-4
    assert a["cftlab_version"] == cft.__version__ and "j->i" in a["graph_convention"]
    assert a["status"] == "complete" and a["last_time"] == pytest.approx(0.3)
    # the stored scenario is the resolved one (with the t_end override)
    assert short_run.scenario.simulation.t_end == pytest.approx(0.3)
    # by value, on the packaged tables: a plugin registered by another test rebuilds the schema (new classes) and
    # adds its own controller sub-table with its defaults
    stored, packaged = short_run.scenario.controller.model_dump(), paper.controller.model_dump()
    assert {k: stored[k] for k in packaged} == packaged
    # e = q - r - x0(own leader), by hand for robot 5 (cluster 2); records are float32 (e is computed in
    # double precision in the kernel, then rounded, so it agrees with the rounded parts to float32 ulps of |q|)
    i = 4
    assert ds["e"].dtype == np.float32 and a["record_precision"] == "float32"
    np.testing.assert_allclose(ds["e"].values[:, i], ds["q"].values[:, i] - ds["offsets"].values[i]
                               - ds["x0"].values[:, 1], atol=2e-6)
    np.testing.assert_array_equal(ds["q"].values[0], paper.sample_initial(3)[0].astype(np.float32))
    np.testing.assert_array_equal(ds["xhat"].values[0], 0.0)


def test_save_load_round_trip(short_run, tmp_path):
    p = short_run.save(tmp_path / "sub" / "run.nc")
    back = cft.Result.load(p)
    assert back.ds.attrs.pop("checksum").startswith("sha256:")   # added when written (verified on load)
    xr.testing.assert_identical(back.ds, short_run.ds)
    assert back.summary() == short_run.summary()
    assert not list((tmp_path / "sub").glob(".tmp-*"))


def test_load_errors(tmp_path):
    with pytest.raises(ResultError, match="does not exist"):
        cft.Result.load(tmp_path / "none.nc")
    (tmp_path / "junk.nc").write_text("not netcdf")
    with pytest.raises(ResultError, match="not a readable NetCDF"):
        cft.Result.load(tmp_path / "junk.nc")
    xr.Dataset({"a": ("x", [1.0])}).to_netcdf(tmp_path / "other.nc")
    with pytest.raises(ResultError, match="not a cftlab result"):
        cft.Result.load(tmp_path / "other.nc")


def test_same_seed_bit_identical_and_batch_equal(paper):
    a = cft.simulate(paper, seed=11, t_end=0.2, progress=False)
    b = cft.simulate(paper, seed=11, t_end=0.2, progress=False)
    for k in ("q", "qd", "xhat", "Khat_norm", "varpi", "tau"):
        np.testing.assert_array_equal(a.ds[k].values, b.ds[k].values)
    batch = cft.simulate_batch(paper, [5, 11], t_end=0.2, progress=False)
    np.testing.assert_array_equal(batch[1].ds["q"].values, a.ds["q"].values)
    assert not np.allclose(batch[0].ds["q"].values, a.ds["q"].values)


def test_divergence_names_time_robot_quantity(paper):
    sc = paper.with_overrides({"observer.sigma": [5000.0, 5000.0, 5000.0]})
    with pytest.raises(SimulationDiverged) as info:
        cft.simulate(sc, seed=0, dt=0.01, t_end=1.0, progress=False)
    err = info.value
    assert 0 < err.t <= 1.0 and 1 <= err.robot <= 10
    assert err.quantity in ("q", "qd", "xhat", "vhat", "ahat", "Khat", "varpi")
    assert f"t = {err.t:.6g} s" in str(err) and f"robot {err.robot}" in str(err) and err.quantity in str(err)


def test_cli_help_and_check():
    r = runner.invoke(app, ["--help"])
    assert r.exit_code == 0 and "run" in r.output and "check" in r.output
    r = runner.invoke(app, ["check", "paper"])
    assert r.exit_code == 0, r.output
    assert "Assumption 2" in r.output and "min Re = 1" in r.output


def test_cli_run_writes_outputs(tmp_path):
    out = tmp_path / "run"
    r = runner.invoke(app, ["run", "paper", "--seed", "2", "--t-end", "0.2", "--out", str(out),
                            "--set", "controller.beta=45", "--no-progress"])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == [".cftlab-outputs.json", "result.nc", "summary.json"]
    summ = json.loads((out / "summary.json").read_text())
    assert summ["seed"] == 2 and summ["final_time"] == pytest.approx(0.2)
    res = cft.Result.load(out / "result.nc")
    assert res.scenario.controller.beta == 45
    assert "observer settled" in r.output and "final max |e_i|" in r.output
    r = runner.invoke(app, ["summary", str(out / "result.nc")])
    assert r.exit_code == 0 and "final max |e_i|" in r.output


@pytest.mark.parametrize("args", [
    ["run", "nosuch"],
    ["run", "paper", "--set", "controller.bogus=1"],
    ["run", "paper", "--set", "controller.m4=9"],
    ["run", "paper", "--set", "controller.rbf.width=-1.0"],
    ["run", "paper", "--set", "formation.offsets=[[0.0, 0.0]]"],
    ["run", "paper", "--set", "graph.clusters.1=[]"],
    ["run", "paper", "--set", "simulation.dt=\"fast\""],
    ["run", "paper", "--t-end", "1", "--dt", "0.01", "--set", "observer.sigma=[5000.0, 5000.0, 5000.0]"],
])
def test_cli_errors_exit_nonzero_and_write_nothing(tmp_path, args):
    out = tmp_path / "out"
    r = runner.invoke(app, [*args, "--out", str(out)] if args[0] == "run" else args)
    assert r.exit_code == (3 if "observer.sigma=[5000.0, 5000.0, 5000.0]" in args else 2), r.output
    assert "error:" in r.output
    assert not out.exists()  # no directory is left behind


def test_cli_check_bad_scenario():
    r = runner.invoke(app, ["check", "paper", "--set", "graph.edges.10=[1, 4, 2.0]"])
    assert r.exit_code == 2 and "Assumption 2 violated" in r.output


_MAIN = """\
import sys
from cftlab.cli import main
sys.argv = ["cftlab"] + sys.argv[1:]
try:
    main()
except SystemExit as e:
    code = e.code
print("DASK", sys.modules.get("dask", "absent") is None, sys.modules.get("distributed", "absent") is None, code)
"""


def test_run_command_writes_its_result_without_importing_dask(tmp_path):
    """`cftlab run` hides dask and dask.distributed from xarray (1.4 s of imports for a numpy-backed file; cli.py
    NO_DASK_COMMANDS): the result is still written and reads back; `sweep` and --allow-python keep Dask."""
    import subprocess
    import sys

    def go(*args):
        p = subprocess.run([sys.executable, "-c", _MAIN, *args], capture_output=True, text=True, cwd=tmp_path)
        return p.stdout.strip().splitlines()[-1], p

    line, p = go("run", "paper", "--set", "simulation.t_end=0.05", "--no-progress", "--out", "r")
    assert line == "DASK True True 0", p.stderr[-2000:]
    with xr.open_dataset(tmp_path / "r" / "result.nc", engine="netcdf4") as ds:
        assert ds.attrs["status"] == "complete" and ds.sizes["time"] == 6
    line, _ = go("sweep", "--help")
    assert line == "DASK False False 0"
    line, _ = go("--allow-python", "run", "--help")
    assert line == "DASK False False 0"
