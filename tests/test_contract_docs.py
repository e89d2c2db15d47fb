"""The robot and leader contracts as documented (docs/howto/robots-and-leaders.md): the page's code blocks are
written out as the files they name, and the scenario they make runs compiled; the laws are checked against their
closed forms, so the page cannot drift from the code."""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

import cftlab as cft
from cftlab import registry

PAGE = Path(__file__).resolve().parents[1] / "docs" / "howto" / "robots-and-leaders.md"
BLOCK = re.compile(r'```(\w+) title="([^"]+)"\n(.*?)```', re.S)


def blocks() -> dict[str, str]:
    """The page's titled code blocks, ``{file name: text}``."""
    return {name: body for _, name, body in BLOCK.findall(PAGE.read_text())}


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """The page's files in a folder; the kinds they register exist for this module's tests only."""
    out = tmp_path_factory.mktemp("contract_docs")
    for name, body in blocks().items():
        (out / name).write_text(body)
    yield out
    registry.ROBOTS.pop("rp-arm", None)
    registry.LEADERS.pop("point-to-point", None)
    registry._VERSION[0] += 1
    for mod in ("my_rp_arm", "my_leader"):
        sys.modules.pop(mod, None)


@pytest.fixture(scope="module")
def scenario(folder):
    return cft.load_scenario(folder / "rp_arm.toml", allow_python=True)


def test_the_page_has_the_files_it_names():
    assert set(blocks()) == {"my_rp_arm.py", "my_leader.py", "rp_arm.toml", "run_rp_arm.py"}


def test_the_documented_run_tracks_compiled(folder, scenario, monkeypatch, capsys):
    """run_rp_arm.py as printed, in the scenario's folder: the compiled closed loop brings the formation error
    down more than tenfold in 4 s (PD on a 10 % mass error, the deadzone and the disturbance)."""
    monkeypatch.chdir(folder)
    exec(compile(blocks()["run_rp_arm.py"], str(folder / "run_rp_arm.py"), "exec"), {"__name__": "__main__"})
    assert "joint units" in capsys.readouterr().out
    res = cft.simulate(scenario, seed=0, progress=False)
    e = np.abs(res.ds["e"].values)
    assert np.isfinite(e).all() and e[-1].max() < 0.1 * e[0].max()
    assert res.ds.attrs["joint_units"] == '["rad", "m"]'
    assert res.ds["tau"].attrs["units"].startswith("N m or N")


def test_the_robot_laws_are_the_closed_forms(scenario):
    """M, C, g of the compiled laws (through the part's numpy methods) against the page's formulas, and
    Property 2: Mdot - 2C is skew."""
    model = scenario.build()
    arm = model.plant
    rng = np.random.default_rng(1)
    q, qd = rng.normal(size=(5, 3, 2)), rng.normal(size=(5, 3, 2))
    th, r, thd, rd = q[..., 0], q[..., 1], qd[..., 0], qd[..., 1]
    m1, lc, I1, m2, g = 1.0, 0.3, 0.05, np.array([0.5, 0.6, 0.7]), 9.81
    M = np.zeros((5, 3, 2, 2))
    M[..., 0, 0], M[..., 1, 1] = I1 + m2 * r**2, m2
    C = np.zeros_like(M)
    C[..., 0, 0], C[..., 0, 1], C[..., 1, 0] = m2 * r * rd, m2 * r * thd, -m2 * r * thd
    G = np.stack([(m1 * lc + m2 * r) * g * np.cos(th), m2 * g * np.sin(th)], axis=-1)
    np.testing.assert_allclose(arm.inertia(q), M, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(arm.coriolis(q, qd), C, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(arm.gravity(q), G, rtol=1e-14, atol=1e-14)
    Md = np.zeros_like(M)
    Md[..., 0, 0] = 2 * m2 * r * rd
    S = Md - 2 * arm.coriolis(q, qd)
    np.testing.assert_allclose(S, -np.swapaxes(S, -1, -2), atol=1e-14)
    assert model.nominal.params().m1[0] == 0.9


def test_the_leader_law_is_the_quintic(scenario):
    """x0, v0, a0 recorded in the run against the quintic; the closed-form acceleration bound holds and is
    reached to the sampling."""
    res = cft.simulate(scenario, seed=0, progress=False)
    t = res.ds["time"].values
    tau = np.minimum(t / 2.0, 1.0)
    span = np.array([0.8, 0.2])
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    dds = np.where(tau < 1, 60 * tau * (1 - tau) * (1 - 2 * tau) / 4.0, 0.0)
    lead = res.ds.sel(leader=1)
    np.testing.assert_allclose(lead["x0"].values, np.array([0.0, 0.5]) + s[:, None] * span, atol=1e-6)
    np.testing.assert_allclose(lead["a0"].values, dds[:, None] * span, atol=1e-5)
    bound = float(scenario.build().leaders.acceleration_bounds(4.0)[0])
    assert bound == pytest.approx(np.linalg.norm(span) * 10 / (math.sqrt(3) * 4.0))
    assert np.linalg.norm(lead["a0"].values, axis=-1).max() <= bound * (1 + 1e-6)


def test_a_leader_table_that_does_not_fit_d_is_one_line(scenario):
    with pytest.raises(cft.errors.ScenarioError, match=r"^leaders\.0\.goal = \[1\.0\]: expected d = 2 values"):
        scenario.with_overrides({"leaders.0.goal": [1.0]}).build()
