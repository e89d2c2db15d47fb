"""Scenarios that name Python code (``python`` leaders, ``plugins``): tabulated leaders reproduce the compiled
ones, and nothing is imported without an explicit opt-in."""

import subprocess
import sys

import numpy as np
import pytest

import cftlab as cft
from cftlab.errors import ScenarioError

PY_LEADER = ['leaders.0={kind = "python", target = "tests.leader_fn:circle0"}', "simulation.t_end=0.3"]


def test_python_leader_reproduces_the_circle():
    """The first circle leader as a Python function, tabulated at the stage times of the default rkc10 (ten
    stage offsets per step): the same trajectory as the compiled circle.

    Measured: the recorded leader is identical, q identical over the first 0.1 s and within 2.4e-7 (float32
    records) over 0.3 s."""
    ref = cft.simulate(cft.load_scenario("paper", ["simulation.t_end=0.3"]), seed=0, progress=False)
    py = cft.simulate(cft.load_scenario("paper", PY_LEADER, allow_python=True), seed=0, progress=False)
    assert ref.ds.attrs["integrator"] == "rkc10"
    np.testing.assert_allclose(py.ds["x0"].values, ref.ds["x0"].values, atol=1e-7)  # float32 records
    np.testing.assert_allclose(py.ds["q"].values[:11], ref.ds["q"].values[:11], atol=1e-6)
    np.testing.assert_allclose(py.ds["q"].values, ref.ds["q"].values, atol=1e-5)


def test_python_leader_with_rk4_uses_the_half_step_grid():
    """With RK4 the stage offsets are 0 and 1/2: the table is the half-step grid, and the run matches the
    compiled leader (round-off grows in RK4's reaching phase at 5e-4 s, so over 0.1 s only)."""
    over = ["simulation.t_end=0.1", 'simulation.integrator="rk4"']
    ref = cft.simulate(cft.load_scenario("paper", over), seed=0, progress=False)
    sc = cft.load_scenario("paper", [*over, PY_LEADER[0]], allow_python=True)
    model = sc.build()
    model.leaders.tabulate(0.1, 5e-4, model.tableau.c)
    (table,) = [p for p in model.leaders.params() if hasattr(p, "c")]
    assert table.c.tolist() == [0.0, 0.5]
    py = cft.simulate(sc, seed=0, progress=False)
    np.testing.assert_allclose(py.ds["q"].values, ref.ds["q"].values, atol=1e-6)


def test_python_code_needs_an_opt_in():
    """In a fresh process (nothing imported yet) a python leader or a plugin is refused with a one-line error."""
    code = ("import cftlab as cft\n"
            "try:\n"
            f"    cft.load_scenario('paper', {PY_LEADER!r}).build()\n"
            "except cft.errors.ScenarioError as e:\n"
            "    print('refused:', e)\n"
            "import sys\n"
            "print('imported' if 'tests.leader_fn' in sys.modules else 'not imported')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "refused: leaders.0.target = 'tests.leader_fn:circle0': the scenario asks to import and run" in out
    assert "not imported" in out
    with pytest.raises(ScenarioError, match=r"^plugins\.0 = 'no_such_module_abc': the scenario asks to import"):
        cft.load_scenario("paper", ['plugins=["no_such_module_abc"]'])


def test_cli_allow_python_flag(tmp_path):
    from typer.testing import CliRunner

    from cftlab.cli import app

    path = tmp_path / "py.toml"
    path.write_text(cft.load_scenario("paper", PY_LEADER, allow_python=True).to_toml())
    r = CliRunner().invoke(app, ["--allow-python", "run", str(path), "--out", str(tmp_path / "o"), "--no-progress"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "o" / "result.nc").is_file()
