"""The packaged URDF scenarios ``panda`` (d = 7) and ``ur5`` (d = 6): acceptance on seeds 0-4, the RBF input
normalisation, ``cftlab check`` on URDF faults (named errors, exit 2), and the 3-D figure."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

import cftlab as cft
from cftlab.cli import app

from .clitools import cli

# one worker runs this module (pyproject: --dist loadgroup), so each arm's five-seed fixture runs once
pytestmark = pytest.mark.xdist_group("urdf_scenarios")

SEEDS = [0, 1, 2, 3, 4]


@pytest.fixture(scope="module", params=["panda", "ur5"])
def runs(request):
    return request.param, cft.simulate_batch(cft.load_scenario(request.param), SEEDS, progress=False)


def test_urdf_scenarios_reach_the_formation(runs):
    """Acceptance: every |e_ij| <= 0.05 rad at the end (10 s) on seeds 0-4; the observer settles; the torques stay
    within the arms' effort limits on the shoulder joints (87 N m Panda, 150 N m UR5)."""
    name, res = runs
    d = {"panda": 7, "ur5": 6}[name]
    for r in res:
        ds = r.ds
        assert ds.sizes["axis"] == d and ds.attrs["robot_model"] == "urdf"
        e_end = np.abs(ds["e"].values[-1])
        assert e_end.max() <= 0.05, (name, r.seed, e_end.max(0))
        s = r.summary()
        assert s["observer_time"] is not None and s["observer_time"] < 0.5
        assert s["tracking_time"] is not None and s["tracking_time"] < 6.0
        assert np.abs(ds["tau"].values).max() < {"panda": 87.0, "ur5": 150.0}[name]


def test_seeds_draw_different_initial_states_around_home(runs):
    name, res = runs
    q0 = np.stack([r.ds["q_initial"].values for r in res])
    assert np.abs(q0[0] - q0[1]).max() > 1e-3
    home = {"panda": [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
            "ur5": [0.0, -1.571, 1.571, -1.571, -1.571, 0.0]}[name]
    assert np.abs(q0 - np.asarray(home)).max() <= 0.3 + 1e-12


def test_joint_limit_normalisation_of_the_rbf_input():
    """``input_scale = "joint_limits"`` sets the centre to each joint's mid-range and the half-range / velocity
    limit as the scale, from the URDF (Panda joint 4: [-3.0718, -0.0698], 2.175 rad/s)."""
    sc = cft.load_scenario("panda")
    model = sc.build()
    rbf = model.controller.rbf
    assert rbf.input_center[3] == pytest.approx((-3.0718 - 0.0698) / 2)
    assert rbf.input_scale[3] == pytest.approx((3.0718 - 0.0698) / 2)
    assert rbf.input_scale[7 + 3] == pytest.approx(2.175)
    assert np.all(rbf.input_center[7:] == 0.0)


def test_joint_limits_on_a_robot_without_them_is_an_error():
    with pytest.raises(cft.errors.ScenarioError, match=r"^controller\.rbf\.input_scale = \"joint_limits\": "
                       r"robots\.model = 'two_link' has no joint limits"):
        cft.load_scenario("paper", ['controller.rbf.input_scale="joint_limits"']).build()


def test_rbf_input_normalisation_is_the_identity_by_default():
    """Default centre 0 and scale 1 give the paper's features bit for bit (regression check)."""
    from cftlab.model.local.rbf import RBFConfig, RBFNetwork, features

    def f(R, q, qd, out):   # the law as the controller calls it (a numba function, called from Python)
        features(R, q, qd, out, 0)

    q, qd = np.array([0.3, -1.2]), np.array([0.1, 0.05])
    a, b = np.zeros(10), np.zeros(10)
    f(RBFNetwork.from_config(RBFConfig(), 2).params(), q, qd, a)
    f(RBFNetwork.from_config(RBFConfig(input_center=[0.0] * 4, input_scale=[1.0] * 4), 2).params(), q, qd, b)
    assert np.array_equal(a, b)
    c = np.zeros(10)
    net = RBFNetwork.from_config(RBFConfig(input_center=[1.0, 0, 0, 0], input_scale=[2.0, 1, 1, 1]), 2)
    f(net.params(), np.array([1.6, -1.2]), qd, c)   # (1.6 - 1) / 2 = 0.3
    np.testing.assert_allclose(c, a, rtol=1e-15)


# ------------------------------------------------------------------------------ cftlab check on URDF faults
BAD_INERTIAL = {
    "negative mass": ('<mass value="-1.0"/>', "mass -1.0; expected a finite mass >= 0"),
    "triangle inequality": ('<mass value="1.0"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="1.0"/>',
                            "violate the triangle inequality"),
}


def _arm(tmp_path, link2_inertial: str | None, limit: bool = True) -> str:
    good = '<inertial><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
    l2 = "" if link2_inertial is None else f"<inertial>{link2_inertial}</inertial>"
    lim = '<limit lower="-2" upper="2" effort="50" velocity="3"/>' if limit else ""
    text = f"""<?xml version="1.0"?>
<robot name="arm">
  <link name="base"/>
  <link name="l1">{good}</link>
  <link name="l2">{l2}</link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="50" velocity="3"/></joint>
  <joint name="j2" type="revolute"><origin xyz="0 0 0.4"/><parent link="l1"/><child link="l2"/><axis xyz="0 1 0"/>
    {lim}</joint>
</robot>"""
    p = tmp_path / "arm.urdf"
    p.write_text(text)
    return str(p)


def check_args(path: str) -> list[str]:
    """``cftlab check panda`` with both robot models replaced by the two-joint URDF at ``path``."""
    sets = []
    for which in ("true", "nominal"):
        sets += ["--set", f'robots.{which}.urdf="{path}"', "--set", f"robots.{which}.joints=['j1', 'j2']",
                 "--set", f"robots.{which}.locked={{}}"]
    args = ["check", "panda", "--set", "robots.nominal.mass_scale=[0.8]", *sets,
            "--set", "leaders.0.amplitude=[0.3, 0.3]", "--set", "leaders.0.omega=[0.5, 0.5]",
            "--set", "leaders.0.phase=[0.0, 1.0]", "--set", "leaders.0.offset=[0.0, 0.0]",
            "--set", "leaders.1.amplitude=[0.3, 0.3]", "--set", "leaders.1.omega=[0.5, 0.5]",
            "--set", "leaders.1.phase=[0.0, 1.0]", "--set", "leaders.1.offset=[0.0, 0.0]",
            "--set", f"formation.offsets={[[0.0, 0.0]] * 6}", "--set", "initial.q_center=[0.0, 0.0]",
            "--set", "disturbance.amplitude=[-0.1, -0.1]", "--set", "disturbance.omega=[1.0, 1.0]",
            "--set", "disturbance.phase=[0.0, 0.0]"]
    return args


def _check(path: str):
    return cli(check_args(path))


def test_check_accepts_a_good_two_joint_urdf(tmp_path):
    r = _check(_arm(tmp_path, '<mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>'))
    assert r.code == 0, r.text
    assert "d = 2, joints j1, j2" in r.text.replace("\n", " ") or "d = 2" in r.text


@pytest.mark.parametrize("case", list(BAD_INERTIAL))
def test_check_names_a_bad_inertia(tmp_path, case):
    inertial, msg = BAD_INERTIAL[case]
    r = _check(_arm(tmp_path, inertial))
    assert r.code == 2
    line = r.one_line_error()
    assert line.startswith("error: robots.true.urdf: link 'l2' ") and msg in line, line


def test_check_names_a_missing_inertia(tmp_path):
    r = _check(_arm(tmp_path, None))
    assert r.code == 2
    assert "robots.true.urdf: the body moved by joint 'j2' (link 'l2'" in r.text and "zero mass" in r.text


def test_check_names_a_joint_without_limits(tmp_path):
    r = _check(_arm(tmp_path, '<mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>',
                    limit=False))
    assert r.code == 2
    assert "robots.true.urdf: joint 'j2' (revolute) has no limits lower < upper" in r.text


def test_check_reports_references_outside_the_joint_limits():
    r = CliRunner().invoke(app, ["check", "panda", "--set", "leaders.0.offset=[0.3, -0.6, 0.0, -0.2, 0.0, 1.7, 0.8]"],
                           env={"COLUMNS": "250"})
    assert r.exit_code == 0, r.output
    assert "joint 'panda_joint4'" in r.output and "above upper limit -0.0698" in r.output


# ------------------------------------------------------------------------------ figures
def test_arms_figure_draws_every_arm(runs, tmp_path):
    """The 3-D figure poses each arm's meshes by forward kinematics (one collection per arm and panel)."""
    import matplotlib

    matplotlib.use("Agg")
    from cftlab import plots

    name, res = runs
    with plots.style():
        fig = plots.arms(res[0])
    axes = fig.axes
    assert len(axes) == 3 and all(len(ax.collections) == 6 for ax in axes)
    fig.savefig(tmp_path / f"{name}.png")
    assert (tmp_path / f"{name}.png").stat().st_size > 10_000


def test_animation_of_urdf_arms_is_3d(runs, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from PIL import Image

    from cftlab import plots

    name, res = runs
    out = plots.animate(res[0], tmp_path / f"{name}.gif", frames=3, mp4=False)
    assert out == [tmp_path / f"{name}.gif"]
    with Image.open(out[0]) as im:
        assert im.n_frames == 3


@pytest.mark.parametrize("kind", ["ntsm", "pd-consensus"])
def test_other_controllers_evaluate_on_the_panda(kind):
    """Baseline controllers build and evaluate on d = 7, and the recorded signals satisfy the plant equation
    M q̈ = ψ − h − d with the URDF dynamics (regression check of the assembly on a URDF arm; every kind runs on
    d = 3 in test_three_link_scenario.py, and hfna on d = 6 and 7 above: each kind here is one more ~25 s
    kernel compile, so two stand for the rest)."""
    sc = cft.load_scenario("panda", [f"controller.kind={kind}"])
    model = sc.build()
    rng = np.random.default_rng(0)
    q = np.asarray([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]) + rng.uniform(-0.3, 0.3, (6, 7))
    qd = rng.uniform(-0.5, 0.5, (6, 7))
    x = model.initial_state(q, qd)
    sig = model.signals(0.3, x)
    assert sig["tau"].shape == (1, 6, 7) and all(np.isfinite(v).all() for v in sig.values())
    lhs = np.einsum("nij,nj->ni", model.plant.inertia(q), sig["qdd"][0])
    amp = np.array([-0.5, -0.5, -0.3, -0.3, -0.1, -0.1, -0.1])
    phase = np.array([0.0, -np.pi / 2] * 3 + [0.0])
    dist = amp * np.cos(0.3 + phase)
    np.testing.assert_allclose(lhs, sig["psi"][0] - model.plant.bias(q, qd) - dist, atol=1e-9)
