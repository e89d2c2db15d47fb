"""The run directory is safe: checked and locked before simulating, never overwritten without --force, never
left half-written; streamed and diverged runs say what they hold. Exit codes: 2 bad input, 3 divergence,
4 ``summary`` of a result that is not complete."""

import fcntl
import os
import time

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

import cftlab as cft
from cftlab.cli import app, main

runner = CliRunner()
SHORT = ["--t-end", "0.2", "--no-progress"]


def test_second_run_into_a_locked_directory_is_refused(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    fd = os.open(out, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX)  # what a concurrent run holds
    try:
        r = runner.invoke(app, ["run", "paper", "--out", str(out), *SHORT])
    finally:
        os.close(fd)
    assert r.exit_code == 2 and "another cftlab run is writing into this directory" in r.output
    assert not any(out.iterdir())


def test_existing_result_needs_force_and_only_cftlabs_stale_files_go(tmp_path):
    """--force replaces only what cftlab listed in .cftlab-outputs.json: its stale figures go, a user's file in
    figures/ stays."""
    import json

    out = tmp_path / "o"
    assert main(["run", "paper", "--out", str(out), *SHORT, "--figures"], standalone_mode=False) == 0
    listed = json.loads((out / ".cftlab-outputs.json").read_text())["files"]
    assert "result.nc" in listed and "figures/fig5.png" in listed
    (out / "figures" / "mine.txt").write_text("user notes")
    r = runner.invoke(app, ["run", "paper", "--out", str(out), "--seed", "5", *SHORT])
    assert r.exit_code == 2 and "already holds a result; pass --force" in r.output
    assert cft.Result.load(out / "result.nc").seed == 0
    assert main(["run", "paper", "--out", str(out), "--seed", "5", "--force", *SHORT], standalone_mode=False) == 0
    assert cft.Result.load(out / "result.nc").seed == 5
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["mine.txt"]   # cftlab's stale figures went
    assert (out / "figures" / "mine.txt").read_text() == "user notes"


def test_streamed_divergence_keeps_the_complete_run_and_says_where_it_stopped(tmp_path):
    out = tmp_path / "o"
    assert runner.invoke(app, ["run", "paper", "--out", str(out), *SHORT]).exit_code == 0
    before = (out / "summary.json").read_text()
    r = runner.invoke(app, ["run", "paper", "--out", str(out), "--force", "--stream", "--t-end", "1.0",
                            "--dt", "5e-4", "--set", "initial.qd=[-1000.0, 1000.0]", "--no-progress"])
    assert r.exit_code == 3, r.output
    # the complete run is untouched; the partial one sits beside it with its status
    assert (out / "summary.json").read_text() == before
    assert cft.Result.load(out / "result.nc").attrs["status"] == "complete"
    with xr.open_dataset(out / "result.partial.nc") as ds:
        assert ds.attrs["status"] == "diverged"
        assert ds.attrs["last_time"] < 1.0 and float(ds["time"].values[-1]) == pytest.approx(ds.attrs["last_time"])
        assert np.all(np.any(ds["q"].values != 0, axis=(1, 2)))  # no zero-filled rows after the divergence
    assert cft.results.verify_file(out / "result.partial.nc")   # the partial record is sealed too
    s = runner.invoke(app, ["summary", str(out / "result.partial.nc")])
    assert s.exit_code == 4 and "status: diverged" in s.output


def test_streamed_run_is_renamed_when_complete(tmp_path):
    from .clitools import cli

    out = tmp_path / "o"
    r = cli(["run", "paper", "--out", str(out), "--stream", *SHORT])
    assert r.code == 0, r.text
    assert "warning" not in r.err   # the file is read back before it is sealed: no warning about that
    assert sorted(p.name for p in out.iterdir()) == [".cftlab-outputs.json", "result.nc", "summary.json"]
    assert cft.Result.load(out / "result.nc").attrs["status"] == "complete"
    assert cft.results.verify_file(out / "result.nc")   # the streamed file is sealed with its checksum too


@pytest.mark.parametrize("make_bad", ["file", "under-file", "read-only"])
def test_unwritable_out_is_refused_before_simulating(tmp_path, make_bad):
    if make_bad == "file":
        out = tmp_path / "f"
        out.write_text("x")
    elif make_bad == "under-file":
        (tmp_path / "f").write_text("x")
        out = tmp_path / "f" / "sub"
    else:
        if os.geteuid() == 0:
            out = tmp_path / "ro"
            out.mkdir()
            os.system(f"chattr +i {out} 2>/dev/null")  # root ignores mode bits; an immutable dir refuses writes
            if os.access(out, os.W_OK) and not _immutable(out):
                pytest.skip("cannot make a read-only directory as root here")
        else:
            out = tmp_path / "ro"
            out.mkdir(mode=0o500)
    t = time.perf_counter()
    try:
        r = runner.invoke(app, ["run", "paper", "--out", str(out), "--t-end", "15", "--no-progress"])
    finally:
        os.system(f"chattr -i {out} 2>/dev/null")
    assert r.exit_code == 2 and "cannot write there" in r.output, r.output
    assert time.perf_counter() - t < 10  # refused before the 15 s simulation


def _immutable(path) -> bool:
    try:
        (path / "probe").write_text("x")
    except OSError:
        return True
    (path / "probe").unlink()
    return False


def test_huge_seed_is_a_one_line_error_and_leaves_nothing(tmp_path):
    out = tmp_path / "o"
    r = runner.invoke(app, ["run", "paper", "--seed", str(2**64), "--out", str(out), *SHORT])
    assert r.exit_code == 2 and "simulation.seed" in r.output and "\n" not in r.output.strip()
    assert not out.exists()


def test_default_directory_is_named_after_the_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "mine.toml"
    path.write_text(cft.load_scenario("paper").to_toml())
    assert runner.invoke(app, ["run", str(path), *SHORT]).exit_code == 0
    assert (tmp_path / "runs" / "mine-seed0" / "result.nc").is_file()


def test_streamed_rerun_killed_keeps_the_complete_run(tmp_path):
    """SIGKILL during a streamed re-run into a directory with a complete run: the complete result and its
    summary stay as they were; only result.partial.nc is new."""
    import signal
    import subprocess
    import sys

    out = tmp_path / "o"
    assert runner.invoke(app, ["run", "paper", "--out", str(out), *SHORT]).exit_code == 0
    before = (out / "summary.json").read_text(), (out / "result.nc").read_bytes()
    proc = subprocess.Popen([sys.executable, "-m", "cftlab.cli", "run", "paper", "--out", str(out), "--force",
                             "--stream", "--t-end", "15", "--no-progress"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline and not (out / "result.partial.nc").exists():
        time.sleep(0.05)
    time.sleep(0.1)  # mid-run: the 15 s horizon takes about a second of wall time
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (out / "result.partial.nc").exists()
    assert ((out / "summary.json").read_text(), (out / "result.nc").read_bytes()) == before


def test_check_of_a_large_network_needs_no_dense_factorisation(monkeypatch):
    """Linear in robots and edges: for more than 2,000 robots with non-negative intra-cluster weights the
    blocks of L + B are M-matrices by Assumption 1, so no SVD, eigenvalue or LU factorisation runs."""
    from cftlab.scenarios import generate

    topo = generate(3, 1000, seed=0).topology()

    def boom(*a, **k):
        raise AssertionError("dense or sparse factorisation called")

    monkeypatch.setattr(np.linalg, "svd", boom)
    monkeypatch.setattr(np.linalg, "eigvals", boom)
    import scipy.sparse.linalg as spla
    monkeypatch.setattr(spla, "splu", boom)
    rep = topo.check()
    assert rep.n_robots == 3000 and rep.eig_min_real > 0
