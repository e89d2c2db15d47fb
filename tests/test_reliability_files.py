"""Issue 28: data never runs code, no user file is deleted, no traceback. Each test runs the real entry point
(``main(standalone_mode=False)`` through :func:`tests.clitools.cli`, or the installed script through
:func:`tests.clitools.script`) and checks the exit code, the rule named in the one error line and the files left
behind. The cases are listed in docs/reliability.md."""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import sys
from pathlib import Path

import netCDF4
import numpy as np
import pytest
import xarray as xr

import cftlab as cft
from cftlab.results import file_checksum, seal_file, verify_file
from cftlab.sweep import seal_manifest

from .clitools import cli, make_probe, script, tree

SHORT = ["--t-end", "0.2", "--no-progress"]
SWEEP = ["--samples", "1", "--batch", "1", "--set", "simulation.t_end=0.05", "--no-progress"]


@pytest.fixture(scope="module")
def result_file(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("r") / "run"
    assert cli(["run", "paper", "--out", str(out), *SHORT]).code == 0
    return out / "result.nc"


@pytest.fixture
def result(result_file, tmp_path) -> Path:
    """A private copy of a finished 0.2-s paper run (sealed)."""
    shutil.copytree(result_file.parent, tmp_path / "run")
    return tmp_path / "run" / "result.nc"


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("s") / "sweep"
    assert cli(["sweep", "paper", *SWEEP, "--out", str(out)]).code == 0
    return out


@pytest.fixture
def sweep(sweep_dir, tmp_path) -> Path:
    shutil.copytree(sweep_dir, tmp_path / "sweep")
    return tmp_path / "sweep"


def _edit_attrs(path: Path, reseal: bool = True, **attrs) -> None:
    with netCDF4.Dataset(path, "r+") as nc:
        for k, v in attrs.items():
            if v is None:
                nc.delncattr(k)
            else:
                nc.setncattr(k, v)
    if reseal:
        seal_file(path)


# ------------------------------------------------------------------------------------------ no code from data
def test_rerun_of_a_sweep_naming_python_code_needs_the_opt_in(sweep, tmp_path, monkeypatch):
    marker = make_probe(tmp_path, monkeypatch)
    man = json.loads((sweep / "sweep.json").read_text())
    man["scenario_toml"] = man["scenario_toml"].replace("plugins = []", 'plugins = ["cftlab_probe_mod"]')
    assert "cftlab_probe_mod" in man["scenario_toml"]
    (sweep / "sweep.json").write_text(json.dumps(seal_manifest(man)))   # crafted with a valid checksum
    r = cli(["rerun", str(sweep), "0"])
    assert r.code == 2
    line = r.one_line_error()
    assert "names the Python module(s) 'cftlab_probe_mod'; rerunning imports and runs them: pass --allow-python" in line
    assert not marker.exists()
    r = cli(["--allow-python", "rerun", str(sweep), "0"])
    assert "rerun: importing the Python module(s) 'cftlab_probe_mod' named by" in r.err   # said before importing
    assert marker.exists() and r.code == 2 and "cannot import (RuntimeError" in r.one_line_error()


def test_result_naming_builtins_input_never_calls_it(result, tmp_path, monkeypatch):
    """A result naming ``builtins:input`` as a python leader (an already-imported module): opening it never calls
    it, even with CFTLAB_ALLOW_PYTHON=1; Fig. 11's re-simulation without the opt-in is refused naming the module."""
    import builtins

    import tomli_w

    calls = []
    monkeypatch.setattr(builtins, "input", lambda *a: calls.append(a) or "0")
    sc = cft.load_scenario("paper").to_dict()
    sc["leaders"][0] = {"kind": "python", "target": "builtins:input"}
    _edit_attrs(result, scenario_toml=tomli_w.dumps(sc))
    monkeypatch.setenv("CFTLAB_ALLOW_PYTHON", "1")
    for args in (["summary", str(result)], ["figures", str(result), "--no-fig11", "--out", str(tmp_path / "f")],
                 ["animate", str(result), "--frames", "2", "--out", str(tmp_path / "a.gif")]):
        assert cli(args).code == 0, args
    monkeypatch.delenv("CFTLAB_ALLOW_PYTHON")
    r = cli(["figures", str(result), "--out", str(tmp_path / "g")])
    assert r.code == 2 and "names the Python module(s) 'builtins'" in r.one_line_error()
    assert calls == [] and not (tmp_path / "g").exists()


@pytest.mark.parametrize("what", ["controller", "leader"])
def test_plugin_cannot_replace_a_packaged_kind(tmp_path, monkeypatch, what):
    from cftlab import registry

    before = (registry.CONTROLLERS["hfna"], registry.LEADERS["circle"])
    mod = f"cftlab_hijack_{what}"
    body = ("import cftlab\nfrom cftlab.model.local.pd import PDController\n"
            "cftlab.register_controller('hfna', PDController, table='pd')\n" if what == "controller" else
            "import cftlab\nfrom cftlab import registry\n"
            "cls = type('Circle', (registry.LEADERS['circle'],), {})\n"
            "cftlab.register_leader(cls)\n")
    (tmp_path / f"{mod}.py").write_text(body)
    monkeypatch.syspath_prepend(str(tmp_path))
    path = tmp_path / "s.toml"
    path.write_text(cft.load_scenario("paper").to_toml().replace("plugins = []", f'plugins = ["{mod}"]'))
    r = cli(["--allow-python", "check", str(path)])
    assert r.code == 2
    kind = "controller kind = 'hfna'" if what == "controller" else "leader kind = 'circle'"
    line = r.one_line_error()
    assert f"plugins.0 = '{mod}': cannot import (ConfigError: {kind}: already registered by cftlab" in line
    assert "a plugin" in r.one_line_error() and "cannot replace a packaged kind" in r.one_line_error()
    assert (registry.CONTROLLERS["hfna"], registry.LEADERS["circle"]) == before


# ------------------------------------------------------------------------------------------ no user file deleted
def test_symlinked_figures_is_never_followed(result, tmp_path):
    run = result.parent
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "precious.txt").write_text("keep me")
    (run / "figures").symlink_to(elsewhere)
    before, before_else = tree(run), tree(elsewhere)
    r = cli(["run", "paper", "--out", str(run), "--force", "--figures", *SHORT])
    assert r.code == 2 and "is a symbolic link; cftlab does not write through links" in r.one_line_error()
    r = cli(["figures", str(result), "--no-fig11"])
    assert r.code == 2 and "is a symbolic link" in r.one_line_error()
    assert tree(run) == before and tree(elsewhere) == before_else


def test_force_deletes_only_files_cftlab_listed(tmp_path):
    run = tmp_path / "run"
    assert cli(["run", "paper", "--out", str(run), "--figures", *SHORT]).code == 0
    listed = json.loads((run / ".cftlab-outputs.json").read_text())["files"]
    assert {"result.nc", "summary.json", "figures/fig5.png", "figures/fig6.png"} <= set(listed)
    (run / "notes.txt").write_text("mine")
    (run / "figures" / "mine.png").write_bytes(b"not cftlab's")
    keep = tmp_path / "keep.png"
    keep.write_bytes(b"user's figure")
    (run / "figures" / "fig6.png").unlink()
    (run / "figures" / "fig6.png").symlink_to(keep)
    user_summary = tmp_path / "user_summary.json"
    user_summary.write_text("{}")
    (run / "summary.json").unlink()
    (run / "summary.json").symlink_to(user_summary)
    assert cli(["run", "paper", "--out", str(run), "--force", "--seed", "3", *SHORT]).code == 0
    assert (run / "notes.txt").read_text() == "mine" and (run / "figures" / "mine.png").read_bytes() == b"not cftlab's"
    assert (run / "figures" / "fig6.png").is_symlink() and keep.read_bytes() == b"user's figure"
    assert not (run / "figures" / "fig5.png").exists()              # listed, cftlab's, stale: removed
    assert not (run / "summary.json").is_symlink() and user_summary.read_text() == "{}"   # the link was replaced
    assert json.loads((run / "summary.json").read_text())["seed"] == 3
    assert json.loads((run / ".cftlab-outputs.json").read_text())["files"] == ["result.nc", "summary.json"]


def test_failed_force_rerun_leaves_the_previous_run_as_it_was(tmp_path):
    run = tmp_path / "run"
    assert cli(["run", "paper", "--out", str(run), "--figures", *SHORT]).code == 0
    before = tree(run)
    r = cli(["run", "paper", "--out", str(run), "--force", "--figures", "--t-end", "1", "--dt", "0.01", "--set",
             "observer.sigma=[5000.0, 5000.0, 5000.0]", "--no-progress"])
    assert r.code == 3 and "simulation diverged at t =" in r.one_line_error()
    assert tree(run) == before
    r = cli(["run", "paper", "--out", str(run), "--force", "--figures", "--set", "controller.m4=9", *SHORT])
    assert r.code == 2 and "controller.m4 = 9: expected m4 < n4 = 9" in r.one_line_error()
    assert tree(run) == before


# ------------------------------------------------------------------------------------------ result checksums
def test_edited_result_fails_its_checksum(result, tmp_path):
    with netCDF4.Dataset(result, "r+") as nc:
        q = nc.variables["q"]
        q[0, 0, 0] = q[0, 0, 0] + 1.0
    for args in (["summary", str(result)], ["figures", str(result), "--no-fig11", "--out", str(tmp_path / "f")],
                 ["animate", str(result), "--frames", "2", "--out", str(tmp_path / "a.gif")]):
        r = cli(args)
        assert r.code == 2, args
        line = r.one_line_error()
        assert "do not match the checksum cftlab stored when it wrote the file (damaged, or edited" in line
    assert not (tmp_path / "f").exists() and not (tmp_path / "a.gif").exists()


def test_random_patches_are_never_silently_accepted(result, tmp_path):
    """2 kB of random bytes at five offsets: refused (unreadable, or the checksum), or read with exactly the original
    content (a patch in space the file does not use). Run through the installed script: a damaged HDF5 file must
    not take the test process down."""
    with xr.open_dataset(result) as ds:
        original = ds.load()
    data = result.read_bytes()
    rng = np.random.default_rng(28)
    outcomes = []
    for k, off in enumerate(np.linspace(512, len(data) - 2048, 5).astype(int)):
        p = tmp_path / f"patched{k}.nc"
        p.write_bytes(data[:off] + rng.integers(0, 256, 2048, dtype=np.uint8).tobytes() + data[off + 2048:])
        r = script(["summary", str(p)])
        outcomes.append(r.code)
        if r.code == 0:
            with xr.open_dataset(p) as ds:
                xr.testing.assert_identical(ds.load(), original)
        else:
            assert r.code == 2, r.err
            line = r.one_line_error()
            assert ("is not a readable NetCDF file" in line or "do not match the checksum" in line
                    or "is not a cftlab result" in line), line
    assert 2 in outcomes


def test_result_without_checksum_warns(result):
    _edit_attrs(result, reseal=False, checksum=None)
    r = cli(["summary", str(result)])
    assert r.code == 0
    assert "warning: result file" in r.err and "has no checksum attribute" in r.err and "not verified" in r.err
    assert not verify_file(result)


@pytest.mark.parametrize(("case", "command", "attrs", "message"), [
    ("seed-abc", "summary", {"seed": "abc"},
     "result: the attribute seed = 'abc': expected an integer 0 <= seed < 2**63"),
    ("seed-neg", "summary", {"seed": -3}, "the attribute seed = -3: expected an integer 0 <= seed < 2**63"),
    ("seed-frac", "summary", {"seed": 1.5}, "the attribute seed = 1.5: expected an integer 0 <= seed < 2**63"),
    ("dt-str", "summary", {"dt": "x"}, "result: the attribute dt = 'x': expected a number"),
    ("last_time-str", "summary", {"status": "diverged", "last_time": "x"}, "the attribute last_time = 'x': expected"),
    ("format-missing", "summary", {"format": None}, "is not a cftlab result (format attribute None"),
    ("toml-garbage", "figures", {"scenario_toml": "x = 1"}, "graph: required key is missing (and 4 more problems) "
     "(in result)"),
], ids=["seed-abc", "seed-neg", "seed-frac", "dt-str", "last_time-str", "format-missing", "toml-garbage"])
def test_result_attribute_problems_are_one_line(result, tmp_path, case, command, attrs, message):
    _edit_attrs(result, **attrs)
    args = [command, str(result)] + (["--out", str(tmp_path / "f")] if command == "figures" else [])
    r = cli(args)
    assert r.code == 2, r.text
    assert message in r.one_line_error()
    assert not (tmp_path / "f").exists()


def test_truncated_result_is_one_line(result, tmp_path):
    data = result.read_bytes()
    result.write_bytes(data[: len(data) // 2])
    for args in (["summary", str(result)], ["figures", str(result), "--no-fig11", "--out", str(tmp_path / "f")],
                 ["animate", str(result), "--frames", "2", "--out", str(tmp_path / "a.gif")]):
        r = script(args)
        assert r.code == 2, (args, r.err)
        assert "is not a readable NetCDF file" in r.one_line_error()
    assert not (tmp_path / "f").exists() and not (tmp_path / "a.gif").exists()


# ------------------------------------------------------------------------------------------ sweep manifests
def _sealed(text: str, **changes) -> str:
    """The manifest edited and sealed again (a crafted file with a valid checksum: the type rules must hold)."""
    return json.dumps(seal_manifest({**json.loads(text), **changes}))


@pytest.mark.parametrize(("case", "edit", "command", "message"), [
    ("truncated", lambda t: t[: len(t) // 2], "resume", "is not valid JSON"),
    ("empty", lambda t: "", "resume", "is not valid JSON"),
    ("list", lambda t: "[1, 2]", "rerun", "format = None, expected 'cftlab-sweep/1' (not a cftlab sweep)"),
    ("samples", lambda t: _sealed(t, samples="x"), "rerun", "samples = 'x': expected a int"),
    ("grid", lambda t: _sealed(t, grid=[["a"]]), "rerun", "grid item \"['a']\": expected [key, "),
    ("toml", lambda t: _sealed(t, scenario_toml="= ="), "rerun", "scenario_toml is not valid TOML"),
    ("edited", lambda t: json.dumps({**json.loads(t), "seed": 5}), "rerun",
     "the content does not match the checksum cftlab stored when it wrote the manifest"),
    ("other", lambda t: t, "resume-other", "holds a different sweep ('samples' differs)"),
], ids=["truncated", "empty", "list", "samples", "grid", "toml", "edited", "other"])
def test_damaged_sweep_manifest_is_one_line(sweep, case, edit, command, message):
    man = sweep / "sweep.json"
    man.write_text(edit(man.read_text()))
    before = tree(sweep)
    if command == "rerun":
        r = cli(["rerun", str(sweep), "0"])
    else:
        args = SWEEP if command == "resume" else ["--samples", "2", *SWEEP[2:]]
        r = cli(["sweep", "paper", *args, "--out", str(sweep)])
    assert r.code == 2, r.text
    assert message in r.one_line_error()
    assert tree(sweep) == before


def test_second_sweep_into_a_locked_directory_is_refused(sweep):
    tmp = sweep / "samples" / ".tmp-other-process.nc"
    tmp.write_bytes(b"being written by the first sweep")
    (sweep / "samples" / "000000.nc").unlink()
    fd = os.open(sweep, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX)   # what the first sweep holds
    try:
        r = cli(["sweep", "paper", *SWEEP, "--out", str(sweep)])
    finally:
        os.close(fd)
    assert r.code == 2 and "another sweep is writing into this directory" in r.one_line_error()
    assert tmp.read_bytes() == b"being written by the first sweep" and not (sweep / "samples" / "000000.nc").exists()


def test_resumed_sweep_counts_samples(tmp_path):
    out = tmp_path / "sw"
    args = ["sweep", "paper", "--samples", "3", "--batch", "3", "--set", "simulation.t_end=0.05", "--out", str(out),
            "--no-progress"]
    assert cli(args).code == 0
    (out / "samples" / "000001.nc").unlink()
    r = cli(args)
    assert r.code == 0
    assert "sweep: 3/3 samples (0 failed), 1 computed now, 2 already done" in r.text


# ------------------------------------------------------------------------------------------ faults
def _limit_file_size(limit: int):
    def apply() -> None:
        import resource
        import signal

        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # a write beyond the limit fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


@pytest.mark.parametrize("mode", ["plain", "stream", "sweep"])
def test_write_failure_is_one_line_and_leaves_nothing(result, tmp_path, mode):
    """A file-size limit stands in for a full disk: writes fail with EFBIG as they would with ENOSPC (netCDF4
    reports either as an HDF error)."""
    run = result.parent
    size = result.stat().st_size
    before = tree(run)
    args = ["run", "paper", "--t-end", "0.2", "--no-progress", "--seed", "4"]
    if mode == "plain":
        r = script([*args, "--out", str(run), "--force"], preexec_fn=_limit_file_size(size // 2))
        assert r.code == 2, r.err
        line = r.one_line_error()
        assert line.startswith("error: cannot write") and "nothing was replaced" in line
        assert tree(run) == before   # the previous result as it was, no temporary file left
    elif mode == "sweep":   # any command: a write error is one line, exit 2 (samples already written are kept)
        new = tmp_path / "sw"
        r = script(["sweep", "paper", *SWEEP, "--out", str(new)], preexec_fn=_limit_file_size(2000))
        assert r.code == 2, r.err
        line = r.one_line_error()
        assert line.startswith("error: cannot write") and "is the disk full?" in line
        assert not list(new.rglob(".tmp-*"))
    else:
        new = tmp_path / "new"
        r = script([*args, "--stream", "--out", str(new)], preexec_fn=_limit_file_size(size // 2))
        assert r.code == 2, r.err
        # netCDF-C prints its report of open HDF5 objects (no newline) on stderr before cftlab's line
        assert "Traceback" not in r.err and r.err.count("error:") == 1
        assert r.err.endswith("(NetCDF: HDF error; is the disk full?); nothing was replaced, the previous files "
                              "are as they were\n")
        partial = new / "result.partial.nc"
        if partial.exists():   # readable, or removed
            with xr.open_dataset(partial) as ds:
                assert ds.attrs["status"] != "complete"
        else:
            assert not new.exists()


def interrupting_leader(t):
    if t > 0.05:
        raise KeyboardInterrupt
    return ([0.0, 0.0], [0.0, 0.0], [0.0, 0.0])


def exiting_leader(t):
    sys.exit(7)


@pytest.mark.parametrize(("case", "code", "message"), [
    ("interrupt", 130, "error: interrupted; nothing was written"),
    ("exit", 2, "error: the scenario's Python code called sys.exit(7) during the simulation; nothing was written"),
], ids=["interrupt", "exit"])
def test_interrupt_and_sys_exit_in_a_leader(tmp_path, case, code, message):
    fn = "interrupting_leader" if case == "interrupt" else "exiting_leader"
    out = tmp_path / "o"
    r = cli(["--allow-python", "run", "paper", "--set",
             f'leaders.0={{kind = "python", target = "tests.test_reliability_files:{fn}"}}', "--t-end", "0.1",
             "--out", str(out), "--no-progress"])
    assert r.code == code
    assert r.one_line_error() == message
    assert not out.exists()


BUG = """
import cftlab.results
def broken(self, **kw):
    raise ZeroDivisionError("a bug planted by the test")
cftlab.results.Result.summary = broken
"""


def test_a_bug_is_one_line_in_the_script(tmp_path):
    (tmp_path / "cftlab_bug_plant.py").write_text(BUG)
    path = tmp_path / "s.toml"
    path.write_text(cft.load_scenario("paper").to_toml().replace("plugins = []", 'plugins = ["cftlab_bug_plant"]'))
    env = {"PYTHONPATH": str(tmp_path)}
    r = script(["--allow-python", "run", str(path), *SHORT, "--out", str(tmp_path / "o")], env=env)
    assert r.code == 1
    assert r.one_line_error() == ("error: internal error (ZeroDivisionError: a bug planted by the test); please "
                                  "report it (CFTLAB_DEBUG=1 shows the traceback)")
    assert not (tmp_path / "o" / "result.nc").exists()
    r = script(["--allow-python", "run", str(path), *SHORT, "--out", str(tmp_path / "o")],
               env={**env, "CFTLAB_DEBUG": "1"})
    assert r.code == 1 and "Traceback" in r.err and "ZeroDivisionError" in r.err
    r = script(["run", "--frobnicate"])
    assert r.code == 2 and "No such option: --frobnicate" in r.err and "Traceback" not in r.err


# ------------------------------------------------------------------------------------------ models
def test_check_refuses_a_singular_mass_matrix(tmp_path):
    from .test_urdf_scenarios import _arm, check_args

    path = _arm(tmp_path, '<mass value="1.0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>')
    args = check_args(path)
    r = cli(args, cwd=tmp_path)
    assert r.code == 2, r.text
    line = r.one_line_error()
    assert "robots.true: the mass matrix M(q) of robot 1 is singular at q = [0.0, 0.0]" in line
    assert "a body's mass lies on its joint's axis with no rotational inertia" in line
    good = _arm(tmp_path, '<mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>')
    r = cli([a.replace(path, good) for a in args], cwd=tmp_path)
    assert r.code == 0 and "M(q) positive definite" in r.text


def test_huge_initial_angles_warn(tmp_path):
    r = cli(["run", "paper", "--t-end", "0.05", "--set", "initial.q=[-500.0, 500.0]", "--out", str(tmp_path / "o"),
             "--no-progress"])
    assert r.code == 0
    assert "warning: initial.q = [-500.0, 500.0]: joint angles of up to 500 rad (more than two turns)" in r.err


def test_check_title_when_assumptions_are_lost(tmp_path):
    raw = cft.load_scenario("paper").to_dict()
    raw["events"] = [{"kind": "edge_drop", "edge": [1, 2], "interval": [3.0, 6.0]}]
    raw["simulation"].update({"t_end": 8.0, "allow_assumption_violations": True})
    path = tmp_path / "cut.toml"
    path.write_text(cft.Scenario.from_dict(raw).to_toml())
    r = cli(["check", str(path)])
    assert r.code == 0
    assert (f"scenario paper ({path}): Assumptions 1-2 lost on 1 events interval(s) (allowed by "
            "simulation.allow_assumption_violations)") in r.text
    assert "): valid" not in r.text


def test_rtol_with_rk4_is_unused(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert cli(["run", "paper", "--t-end", "0.05", "--out", str(a), "--no-progress"]).code == 0
    assert cli(["run", "paper", "--t-end", "0.05", "--set", "simulation.rtol=0.5", "--out", str(b),
                "--no-progress"]).code == 0
    ra, rb = cft.Result.load(a / "result.nc"), cft.Result.load(b / "result.nc")
    np.testing.assert_array_equal(ra.ds["q"].values, rb.ds["q"].values)
    assert file_checksum(a / "result.nc") != file_checksum(b / "result.nc")   # the scenario text differs


def test_missing_meshes_are_said_not_silent(tmp_path):
    """animate and the 3-D figures of a URDF whose mesh file is missing: drawn without it, with one warning."""
    from cftlab.errors import CftlabWarning
    from cftlab.scene3d import arm_meshes

    from .test_urdf_scenarios import _arm

    good = '<mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>'
    path = Path(_arm(tmp_path, good))
    text = path.read_text().replace('<link name="l1">', '<link name="l1"><visual><geometry><mesh '
                                    'filename="meshes/gone.stl"/></geometry></visual>')
    path.write_text(text)
    with pytest.warns(CftlabWarning, match=r"1 mesh file\(s\) it names are missing or not \.stl/\.obj/\.ply/\.off "
                                           r"\(first: 'meshes/gone\.stl'\)"):
        m = arm_meshes(str(path), ("j1", "j2"), ())
    assert len(m.tris) >= 1   # the arm is still drawn (as segments)


def test_huge_rkc_damping_is_accepted_with_its_smaller_stability_limit(tmp_path):
    """Questionable, decided: RKC damping 1e6 is a valid (over-damped) method whose real stability interval shrinks
    from 64.7 to 18 for rkc10; it is accepted, and the fixed step's stability check judges the step against it."""
    from cftlab.engine.tableau import stability_limit

    r = cli(["check", "paper", "--set", "simulation.damping=1000000.0"], cwd=tmp_path)
    assert r.code == 0, r.text
    assert stability_limit("rkc10", 1e6) == pytest.approx(18.0, rel=1e-6)
    assert stability_limit("rkc10", None) == pytest.approx(64.738, rel=1e-4)
    assert not any(tmp_path.iterdir())


def test_urdf_that_is_not_xml_is_one_line(tmp_path):
    """Questionable, decided: yourdfpy's own log lines are not printed by the command line; cftlab's line names the
    key and the file."""
    bad = tmp_path / "bad.urdf"
    bad.write_text("not xml at all")
    r = cli(["check", "panda", "--set", f'robots.true.urdf="{bad}"'], cwd=tmp_path)
    assert r.code == 2
    assert r.one_line_error().startswith(f"error: robots.true.urdf = '{bad}': not a readable URDF")
    assert r.err.count("\n") == 1 and "Using different parsing approach" not in r.err


def test_study_and_sweep_outputs_never_follow_links(tmp_path):
    """compare's (and the studies') files replace a symbolic link standing at their name instead of writing through
    it; a sweep whose samples/ is a link is refused."""
    user = tmp_path / "user.png"
    user.write_bytes(b"the user's picture")
    out = tmp_path / "cmp"
    out.mkdir()
    (out / "compare.png").symlink_to(user)
    r = cli(["compare", "paper", "--controllers", "hfna", "--seeds", "0", "--set", "simulation.t_end=0.05", "--out",
             str(out), "--no-progress"])
    assert r.code == 0, r.text
    assert user.read_bytes() == b"the user's picture" and not (out / "compare.png").is_symlink()
    assert (out / "compare.png").read_bytes()[:4] == b"\x89PNG" and not list(out.glob(".tmp-*"))
    sw = tmp_path / "sw"
    sw.mkdir()
    (tmp_path / "elsewhere").mkdir()
    (sw / "samples").symlink_to(tmp_path / "elsewhere")
    r = cli(["sweep", "paper", *SWEEP, "--out", str(sw)])
    assert r.code == 2 and "samples/ is a symbolic link" in r.one_line_error()
    assert not any((tmp_path / "elsewhere").iterdir()) and sorted(p.name for p in sw.iterdir()) == ["samples"]
