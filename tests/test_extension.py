"""The extension contract: a controller written outside the package (here, in this test file), registered,
runs compiled through ``cft.simulate`` and ``cftlab run`` like the packaged ones.

The controller is a computed-torque PID on the observer errors, with one state block (the integral of
the error), so the test also exercises user-declared state.
"""

import re
from typing import Annotated, Any, ClassVar, NamedTuple

import numpy as np
from pydantic import Field
from typer.testing import CliRunner

import cftlab as cft
from cftlab.engine.linalg import computed_torque
from cftlab.engine.part import Config, Part


class PIDConfig(Config):
    kp: Annotated[float, Field(gt=0)] = 100.0
    kd: Annotated[float, Field(gt=0)] = 20.0
    ki: Annotated[float, Field(ge=0)] = 10.0


class PIDParams(NamedTuple):
    kp: float
    kd: float
    ki: float


@cft.law
def pid_law(P, i, t, y, est, nom, own, out):
    d = y.q.shape[0]
    for k in range(d):
        own.work[k] = est.a[k] - P.kp * y.e[k] - P.kd * y.ed[k] - P.ki * own.x[k]
        own.dx[k] = y.e[k]
        out.s[k] = y.ed[k] + (P.kp / P.kd) * y.e[k]
        out.net[k] = 0.0
        out.tau1[k] = 0.0
    computed_torque(nom.M, nom.h, own.work, out.tau2)  # h0 + M0 @ work, the engine's shared helper


class PIDController(Part):
    Config = PIDConfig
    laws: ClassVar[dict[str, Any]] = {"control": pid_law}

    def __init__(self, cfg: PIDConfig, *, n_robots: int, dof: int) -> None:
        self.cfg = cfg
        self.blocks = (("z", (dof,)),)
        self.work_size = dof

    def params(self) -> PIDParams:
        return PIDParams(self.cfg.kp, self.cfg.kd, self.cfg.ki)


cft.register_controller("test-pid", PIDController, table="pid")


def test_user_controller_runs_compiled_through_simulate():
    sc = cft.load_scenario("paper", ["controller.kind=test-pid", "controller.pid.ki=5.0", "simulation.t_end=6.0"])
    assert sc.controller.pid.ki == 5.0
    res = cft.simulate(sc, seed=0, progress=False)
    ds = res.ds
    assert "z" in ds and ds["z"].dims == ("time", "robot", "axis")
    assert sc.build().namespace()["ctrl_law"] is pid_law   # the loop calls the user's law
    # computed torque on the nominal model: converges, and the state block integrates e_hat
    e0, e1 = float(np.abs(ds["e"].isel(time=0)).max()), float(np.abs(ds["e"].isel(time=-1)).max())
    assert e1 < 0.05 * e0  # the formation error shrinks twenty-fold
    z, eh, t = ds["z"].values, ds["e_hat"].values, ds["time"].values
    integral = np.concatenate([[0.0 * eh[0]], np.cumsum(0.5 * (eh[1:] + eh[:-1]) * np.diff(t)[:, None, None], 0)])
    assert np.abs(z - integral).max() < 5e-3


def test_user_controller_through_the_cli(tmp_path):
    from cftlab.cli import app

    path = tmp_path / "pid.toml"
    text = cft.load_scenario("paper", ["controller.kind=test-pid"]).to_toml()   # HFNA in [controller.hfna]
    assert '"tests.test_extension"' in text and "[controller.hfna]" in text
    path.write_text(text)
    r = CliRunner().invoke(app, ["run", str(path), "--t-end", "0.5", "--out", str(tmp_path / "out"),
                                 "--no-progress"])
    assert r.exit_code == 0, r.output
    res = cft.Result.load(tmp_path / "out" / "result.nc")
    assert res.attrs["controller"] == "test-pid" and "z" in res.ds


def test_unknown_plugin_is_a_named_error(tmp_path):
    import pytest

    from cftlab.errors import ScenarioError
    with pytest.raises(ScenarioError, match=r"^plugins\.0 = 'no_such_module_xyz': cannot import"):
        cft.load_scenario("paper", ['plugins=["no_such_module_xyz"]'], allow_python=True)


@cft.law
def allocating_law(P, i, t, y, est, nom, own, out):
    tmp = np.zeros(y.q.shape[0])   # not allowed: the kernel loops run without numba's reference counting
    for k in range(y.q.shape[0]):
        tmp[k] = -P.kp * y.e[k]
        own.dx[k] = 0.0
        out.s[k] = y.e[k]
        out.net[k] = 0.0
        out.tau1[k] = tmp[k]
        out.tau2[k] = 0.0


class AllocatingController(PIDController):
    laws: ClassVar[dict[str, Any]] = {"control": allocating_law}


cft.register_controller("test-allocating", AllocatingController, table="pid")


def test_a_law_that_allocates_is_a_one_line_error(tmp_path):
    """The kernel loops run without numba's reference counting, so a law must not allocate: the compile
    error names the law's file, line and source, through the API (ConfigError) and the CLI (exit 2, one
    line, nothing written)."""
    import pytest

    from cftlab.errors import ConfigError

    sc = cft.load_scenario("paper", ["controller.kind=test-allocating", "simulation.t_end=0.01"])
    pattern = (r"the closed loop's kernel does not compile at tests/test_extension\.py:\d+ "
               r"\(tmp = np\.zeros\(y\.q\.shape\[0\]\)\): No implementation of function .*zeros.*"
               r"must not allocate arrays")
    with pytest.raises(ConfigError, match=pattern):
        cft.simulate(sc, seed=0, progress=False)
    path = tmp_path / "alloc.toml"
    text = cft.load_scenario("paper", ["controller.kind=test-allocating"]).to_toml()   # HFNA in [controller.hfna]
    assert '"tests.test_extension"' in text and "[controller.hfna]" in text
    path.write_text(text)
    from .clitools import cli

    r = cli(["run", str(path), "--t-end", "0.01", "--out", str(tmp_path / "out"), "--no-progress"])
    assert r.code == 2, r.text
    assert re.search(pattern, r.one_line_error())
    assert not (tmp_path / "out").exists()


def test_a_separately_compiled_law_may_allocate_even_when_a_loop_compiles_it_first():
    """``@law(inline=False)`` compiles with numba's reference counting on (engine/part.py), although the kernel
    loops that call it run without it and numba compiles a callee with its caller's unset flags: before, a URDF
    kernel compiled from a fresh checkout and an empty cache failed on the tree algorithms' np.empty."""
    import numba as nb

    from cftlab.engine.part import law

    def twice(x):
        w = np.empty(x.shape[0])   # work array, as the URDF laws allocate
        for k in range(x.shape[0]):
            w[k] = 2.0 * x[k]
        return w.sum()

    sep = law(twice, inline=False)

    @nb.njit(_nrt=False)
    def loop(x):   # the first compile of `sep` happens here, inside an NRT-free function
        return sep(x) + 1.0

    assert loop(np.arange(4.0)) == 13.0
    assert sep.targetoptions["_nrt"] is True
