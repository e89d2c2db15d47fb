import csv
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

import cftlab as cft
from cftlab.cli import app
from cftlab.errors import ConfigError
from cftlab.sweep import parse_grid, rerun, run_sweep, sample_seeds

runner = CliRunner()
SHORT = ["simulation.t_end=0.5", "simulation.record_every=0.01"]


def rows(path):
    with open(path / "metrics.csv") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def short():
    return cft.load_scenario("paper", SHORT)


def test_seeds_from_seedsequence():
    s = sample_seeds(5, 4)
    assert s == sample_seeds(5, 4) and len(set(s)) == 4 and s != sample_seeds(6, 4)
    expect = int(np.random.SeedSequence(5).spawn(4)[2].generate_state(1, np.uint64)[0] >> np.uint64(1))
    assert s[2] == expect


def test_parse_grid():
    assert parse_grid(["a.b=1,2,3", "c=[0.1, 0.2],[0.3, 0.4]", "d=\"x,y\""]) == [
        ("a.b", [1, 2, 3]), ("c", [[0.1, 0.2], [0.3, 0.4]]), ("d", ["x,y"])]
    with pytest.raises(ConfigError, match="given twice"):
        parse_grid(["a=1", "a=2"])


def test_sweep_reproducible_and_rerun(short, tmp_path):
    grid = parse_grid(["controller.beta=40,50"])
    a = run_sweep(short, 3, 7, tmp_path / "a", grid=grid, batch=2, progress=False)
    b = run_sweep(short, 3, 7, tmp_path / "b", grid=grid, batch=2, progress=False)
    assert a["ok"] == b["ok"] == 6 and a["failed"] == 0
    ra, rb = rows(tmp_path / "a"), rows(tmp_path / "b")
    assert ra == rb
    assert [r["sample"] for r in ra] == [str(i) for i in range(6)]
    assert [r["controller.beta"] for r in ra] == ["40"] * 3 + ["50"] * 3
    ds = xr.open_dataset(tmp_path / "a" / "sweep.nc")
    assert ds.sizes["sample"] == 6 and list(ds["seed"].values[:3]) == sample_seeds(7, 3)
    ds.close()
    # sweep.nc and every sample file carry a checksum of their content, as a result file does
    from cftlab.results import verify_file

    files = sorted((tmp_path / "a").rglob("*.nc"))
    assert tmp_path / "a" / "sweep.nc" in files and all(verify_file(f) for f in files)
    # a single sample rerun alone matches its row (it ran batched with another seed)
    one = rerun(tmp_path / "a", 4).summary()
    row = ra[4]
    assert int(row["seed"]) == one["seed"]
    for k in ("final_max_abs_e", "final_max_abs_ed", "peak_abs_tau", "final_varpi_max"):
        assert float(row[k]) == pytest.approx(one[k], rel=1e-9, abs=1e-12)
    for k in ("observer_time_x", "observer_time_v"):
        assert float(row[k]) == one[k]
    # same directory, same arguments: nothing recomputed; other arguments: refused
    again = run_sweep(short, 3, 7, tmp_path / "a", grid=grid, batch=2, progress=False)
    assert again["computed"] == 0 and again["skipped"] == 6
    with pytest.raises(ConfigError, match="holds a different sweep \\('seed' differs\\)"):
        run_sweep(short, 3, 8, tmp_path / "a", grid=grid, batch=2, progress=False)


def test_sweep_interrupted_then_resumed(short, tmp_path):
    part = run_sweep(short, 5, 3, tmp_path / "s", batch=2, progress=False, max_chunks=1)
    assert part["ok"] == 2
    full = run_sweep(short, 5, 3, tmp_path / "s", batch=2, progress=False)
    assert full["computed"] == 3 and full["skipped"] == 2 and full["ok"] == 5
    ref = run_sweep(short, 5, 3, tmp_path / "ref", batch=2, progress=False)
    assert ref["ok"] == 5
    assert rows(tmp_path / "s") == rows(tmp_path / "ref")


def test_sweep_killed_process_resumes(tmp_path):
    out = tmp_path / "k"
    cmd = [sys.executable, "-m", "cftlab.cli", "sweep", "paper", "--samples", "6", "--seed", "1", "--batch", "1",
           "--no-progress", "--out", str(out), "--set", "simulation.t_end=8.0"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list((out / "samples").glob("*.nc"))) < 2:
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    n_before = len(list((out / "samples").glob("*.nc")))
    assert 2 <= n_before < 6, "the sweep finished before it could be killed; make it longer"
    r = runner.invoke(app, cmd[3:])
    assert r.exit_code == 0, r.output
    files = sorted(p.name for p in (out / "samples").iterdir())
    assert files == [f"{i:06d}.nc" for i in range(6)]  # every sample exactly once, no temporary left
    assert [x["sample"] for x in rows(out)] == [str(i) for i in range(6)]
    assert f"{6 - n_before} computed now" in r.output


def test_failed_samples_are_reported(tmp_path):
    sc = cft.load_scenario("paper", ["simulation.t_end=0.5", "simulation.dt=0.01",
                                     "observer.sigma=[5000.0, 5000.0, 5000.0]"])
    info = run_sweep(sc, 2, 0, tmp_path / "f", batch=2, progress=False)
    assert info["failed"] == 2 and info["ok"] == 0
    assert all(r["status"] == "failed" and "diverged at t =" in r["error"] for r in rows(tmp_path / "f"))


def test_dask_local_cluster_matches_local(short, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    local = run_sweep(short, 8, 11, tmp_path / "local", batch=2, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        remote = run_sweep(short, 8, 11, tmp_path / "dask", batch=2, progress=False,
                           scheduler=cluster.scheduler_address)
    assert local["ok"] == remote["ok"] == 8
    assert rows(tmp_path / "local") == rows(tmp_path / "dask")


def test_process_workers_match_local(short, tmp_path):
    a = run_sweep(short, 4, 2, tmp_path / "p1", batch=2, progress=False)
    b = run_sweep(short, 4, 2, tmp_path / "p2", batch=2, progress=False, workers=2)
    assert a["ok"] == b["ok"] == 4
    assert rows(tmp_path / "p1") == rows(tmp_path / "p2")


def test_fixed_time_study_cli(tmp_path):
    """Two families, two magnitudes, an error-controlled integrator and the rtol/10 rerun of each first sample."""
    out = tmp_path / "study"
    r = runner.invoke(app, ["study", "fixed-time", "paper", "--samples", "2", "--k-min", "-1", "--k-max", "0",
                            "--integrator", "bs3", "--families", "observer,tracking", "--set", "simulation.t_end=1.0",
                            "--out", str(out), "--no-progress"], env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    assert {p.name for p in out.iterdir()} == {"study.csv", "study.json", "study.png", "study.pdf"}
    text = r.output.replace("\n", " ")
    assert "verdict (observer):" in text and "verdict (tracking):" in text and "T_e = 0.375 s" in text
    with open(out / "study.csv") as fh:
        data = list(csv.DictReader(fh))
    assert len(data) == 8 and {d["magnitude"] for d in data} == {"0.1", "1.0"}
    assert all(d["status"] == "ok" for d in data) and {d["family"] for d in data} == {"observer", "tracking"}
    # the observer starts with |x~_i(0)| = magnitude: it settles later for the larger magnitude
    obs = {float(d["magnitude"]): float(d["observer_time"]) for d in data if d["family"] == "observer"}
    assert obs[1.0] > obs[0.1] > 0
    # exact estimates: the observer is settled from the start in the tracking family
    assert all(float(d["observer_time"]) == 0.0 for d in data if d["family"] == "tracking")
    conv = [d for d in data if d.get("convergence") == "ok"]
    assert len(conv) == 4 and all(float(d["d_observer_time"]) <= 0.01 for d in conv)
    summary = json.loads((out / "study.json").read_text())
    assert summary["integrator"] == "bs3" and summary["rtol"] == 1e-6
    assert os.path.getsize(out / "study.png") > 10_000


def test_cli_bounds_and_errors(tmp_path):
    r = runner.invoke(app, ["bounds", "paper"])
    assert r.exit_code == 0, r.output
    assert "9.3603" in r.output and "11.5576" in r.output and "0.3750" in r.output
    r = runner.invoke(app, ["study", "fixed-time", "paper", "--k-min", "2", "--k-max", "1", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "--k-max" in r.output
    r = runner.invoke(app, ["sweep", "paper", "--set", "controller.bogus=1,2", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "controller.bogus" in r.output
    assert not (tmp_path / "x").exists()


def test_all_failed_sweep_says_there_is_no_sweep_nc(tmp_path):
    out = tmp_path / "f"
    r = runner.invoke(app, ["sweep", "paper", "--samples", "2", "--seed", "0", "--batch", "2", "--no-progress",
                            "--out", str(out), "--set", "simulation.t_end=0.5", "--set", "simulation.dt=0.01",
                            "--set", "observer.sigma=[5000.0, 5000.0, 5000.0]"], env={"COLUMNS": "200"})
    assert r.exit_code == 3, r.output
    assert "no sweep.nc: no sample succeeded" in " ".join(r.output.split()) and not (out / "sweep.nc").exists()


def test_truncated_sample_is_computed_again(short, tmp_path):
    out = tmp_path / "t"
    run_sweep(short, 3, 0, out, batch=1, progress=False)
    f = out / "samples" / "000001.nc"
    f.write_bytes(f.read_bytes()[:200])  # a file cut short by a crash
    info = run_sweep(short, 3, 0, out, batch=1, progress=False)
    assert info["computed"] == 1 and info["ok"] == 3
    assert len(rows(out)) == 3


def test_fixed_time_study_default_integrator_at_a_stiff_magnitude(tmp_path):
    """The default study integrator (ros34pw2, rtol 1e-4) at magnitude 10^3 on the constant-slope deadzone: no
    divergence, the rtol/10 rerun, and the modified keys in study.json (regression check of the bookkeeping;
    the settling times themselves are README's 15 s measurement)."""
    out = tmp_path / "stiff"
    r = runner.invoke(app, ["study", "fixed-time", "paper", "--samples", "1", "--k-min", "3", "--k-max", "3",
                            "--families", "tracking", "--set", "simulation.t_end=0.2", "--set",
                            "actuator.right=[1.0, 0.0, 0.0]", "--set", "actuator.left=[0.8, 0.0, 0.0]",
                            "--out", str(out), "--no-progress"], env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    summary = json.loads((out / "study.json").read_text())
    assert summary["integrator"] == "ros34pw2" and summary["rtol"] == 1e-4
    assert summary["changes"] == ["actuator.left = [0.8, 0.0, 0.0]", "actuator.right = [1.0, 0.0, 0.0]"]
    (p,) = summary["per_magnitude"]
    assert p["diverged"] == 0 and p["convergence_max_change"] is not None
