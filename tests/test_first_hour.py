"""The first hour with cftlab (issue 27): what a newcomer meets before their own controller runs.

Modules next to the scenario file, plugin paths, a network from an edge list into a scenario, defaults that
follow the number of joints, the optional ``arms`` extra, ``dir(cftlab)``, and progress that advances and
prints plain lines where stderr is not a terminal.
"""

import io
import subprocess
import sys
import textwrap
import tomllib

import numpy as np
import pytest

import cftlab as cft
from cftlab.errors import ScenarioError

PLUGIN = '''
from typing import Any, ClassVar, NamedTuple

import cftlab as cft
from cftlab.engine.linalg import computed_torque
from cftlab.engine.part import Config, Part


class {cls}Config(Config):
    kp: float = 100.0
    kd: float = 20.0


class {cls}Params(NamedTuple):
    kp: float
    kd: float


@cft.law
def {law}(P, i, t, y, est, nom, own, out):
    for k in range(y.q.shape[0]):
        own.work[k] = est.a[k] - P.kp * y.e[k] - P.kd * y.ed[k]
        out.s[k] = y.e[k]
        out.net[k] = 0.0
        out.tau1[k] = 0.0
    computed_torque(nom.M, nom.h, own.work, out.tau2)


class {cls}(Part):
    Config = {cls}Config
    laws: ClassVar[dict[str, Any]] = {{"control": {law}}}

    def __init__(self, cfg, *, n_robots, dof):
        self.cfg, self.work_size = cfg, dof

    def params(self):
        return {cls}Params(self.cfg.kp, self.cfg.kd)


cft.register_controller("{kind}", {cls}, table="{table}")
'''


def _paper_text(plugins: str, kind: str) -> str:
    """paper.toml with other plugins and controller kind: the top level of [controller] is the kind's own table,
    so HFNA's gains move to their table [controller.hfna]."""
    import tomli_w

    data = cft.load_scenario("paper").to_dict()
    data["plugins"] = tomllib.loads(f"p = {plugins}")["p"]
    if kind != "hfna":
        from cftlab.config.schema import ControllerBase

        generic = set(ControllerBase.model_fields)   # kind, and what every controller has (period, delay)
        hfna = {k: v for k, v in data["controller"].items() if k not in generic}
        data["controller"] = {**{k: v for k, v in data["controller"].items() if k in generic}, "kind": kind,
                              "hfna": hfna}
    return tomli_w.dumps(data)


def _plugin(path, stem: str, kind: str) -> None:
    path.joinpath(f"{stem}.py").write_text(PLUGIN.format(cls=f"C_{stem}", law=f"law_{stem}", kind=kind,
                                                         table=stem))


def test_dir_lists_the_public_api():
    names = dir(cft)
    for name in ("simulate", "simulate_batch", "load_scenario", "Scenario", "Result", "Topology", "law",
                 "register_controller", "robots", "plots"):
        assert name in names
    assert "importlib" not in names and "Any" not in names
    assert all(hasattr(cft, n) for n in names if not n.startswith("__"))


def test_a_plugin_module_next_to_the_scenario_file_is_found_from_any_working_directory(tmp_path, monkeypatch):
    folder = tmp_path / "study"
    folder.mkdir()
    _plugin(folder, "fh_beside_mod", "fh-beside")
    (folder / "s.toml").write_text(_paper_text('["fh_beside_mod"]', "fh-beside"))
    monkeypatch.chdir(tmp_path)   # not the scenario's folder, and it is not on sys.path
    sc = cft.load_scenario(folder / "s.toml", allow_python=True)
    assert sc.controller.kind == "fh-beside"
    assert str(folder) not in sys.path   # only while importing
    # the stored scenario names the file by its absolute path, so it loads anywhere (sweeps, result files)
    (path,) = sc.to_dict()["plugins"]
    assert path == str((folder / "fh_beside_mod.py").resolve())
    again = cft.Scenario.from_dict(tomllib.loads(sc.to_toml()), allow_python=True)
    assert again.controller.kind == "fh-beside"


def test_a_plugin_path_is_relative_to_the_scenario_file(tmp_path, monkeypatch):
    folder = tmp_path / "exp"
    (folder / "parts").mkdir(parents=True)
    _plugin(folder / "parts", "fh_path_mod", "fh-path")
    (folder / "s.toml").write_text(_paper_text('["./parts/fh_path_mod.py"]', "fh-path"))
    monkeypatch.chdir(tmp_path)
    sc = cft.load_scenario(folder / "s.toml", allow_python=True)
    assert sc.controller.kind == "fh-path"
    assert sc.to_dict()["plugins"] == [str((folder / "parts" / "fh_path_mod.py").resolve())]
    # loading twice (with_overrides validates again) imports the file once
    assert sc.with_overrides(["controller.fh_path_mod.kp=50.0"]).controller.fh_path_mod.kp == 50.0


def test_plugin_path_errors_are_one_line(tmp_path):
    (tmp_path / "s.toml").write_text(_paper_text('["./missing_plugin.py"]', "hfna"))
    with pytest.raises(ScenarioError, match=r"^plugins\.0 = './missing_plugin.py': no such file \(.*missing_plugin"
                                            r"\.py\); a plugin path is relative to the scenario file's folder$"):
        cft.load_scenario(tmp_path / "s.toml", allow_python=True)
    _plugin(tmp_path, "fh_refused_mod", "fh-refused")
    (tmp_path / "r.toml").write_text(_paper_text('["./fh_refused_mod.py"]', "hfna"))
    with pytest.raises(ScenarioError, match=r"^plugins\.0 = './fh_refused_mod.py': the scenario asks to import"):
        cft.load_scenario(tmp_path / "r.toml")
    assert "fh_refused_mod" not in sys.modules


def test_a_python_leader_module_next_to_the_scenario_file_is_found(tmp_path, monkeypatch):
    folder = tmp_path / "lead"
    folder.mkdir()
    folder.joinpath("fh_leader_mod.py").write_text(textwrap.dedent("""
        import math

        def wave(t):
            s, c = math.sin(t), math.cos(t)
            return [s, c], [c, -s], [-s, -c]
    """))
    text = cft.load_scenario("paper").to_toml()
    data = tomllib.loads(text)
    data["leaders"][0] = {"kind": "python", "target": "fh_leader_mod:wave"}
    import tomli_w

    (folder / "s.toml").write_text(tomli_w.dumps(data))
    monkeypatch.chdir(tmp_path)
    model = cft.load_scenario(folder / "s.toml", allow_python=True).build()
    assert "fh_leader_mod" in sys.modules
    assert sys.modules["fh_leader_mod"].__file__ == str(folder / "fh_leader_mod.py")
    assert model.leaders.has_table
    model.leaders.tabulate(0.01, 5e-4, model.tableau.c)   # the function is called, and its (x, v, a) fit d = 2


def test_with_topology_puts_an_edge_list_network_into_a_scenario():
    sc = cft.load_scenario("paper")
    topo = cft.Topology.from_edges(4, edges=[(1, 2, 1.0), (2, 3, 1.0), (3, 4, 1.0), (1, 4, 0.5)],
                                   pinned={1: 1.0}, clusters=[[1, 2, 3, 4]], index_base=1)
    sc4 = sc.with_topology(topo)
    assert sc4.graph.n_robots == 4 and sc4.graph.clusters == [[1, 2, 3, 4]]
    assert sc4.graph.edges == [[1, 2, 1.0], [2, 3, 1.0], [3, 4, 1.0], [1, 4, 0.5]]
    assert len(sc4.leaders) == 1 and len(sc4.formation.offsets) == 4
    assert sc4.robots.true.m1 == sc.robots.true.m1[:4]   # the first 4 robots' parameters
    np.testing.assert_array_equal(sc4.topology().laplacian, topo.laplacian)
    np.testing.assert_array_equal(sc4.topology().pinning_matrix, topo.pinning_matrix)
    assert sc4.topology().check().eig_min_real > 0   # Assumption 2 holds (check raises otherwise)
    # a 0-based topology and explicit offsets and leaders
    topo0 = cft.Topology.from_edges(2, edges=[(0, 1, 1.0)], pinned={0: 1.0}, clusters=[[0, 1]])
    sc2 = sc.with_topology(topo0, offsets=[[0.1, 0.0], [-0.1, 0.0]],
                           leaders=[{"kind": "circle", "radius": 1.0, "omega": 0.3}])
    assert sc2.graph.index_base == 0 and sc2.formation.offsets == [[0.1, 0.0], [-0.1, 0.0]]
    assert sc2.leaders[0].radius == 1.0


def test_with_topology_names_what_a_larger_network_needs():
    sc = cft.load_scenario("paper")
    big = cft.Topology.from_edges(12, edges=[(j, j + 1, 1.0) for j in range(11)], pinned={0: 1.0},
                                  clusters=[list(range(12))])
    with pytest.raises(ScenarioError, match=r"^formation\.offsets: 10 offsets given; the topology has 12 robots: "
                                            r"pass offsets=\[\.\.\.\]"):
        sc.with_topology(big)
    with pytest.raises(ScenarioError, match=r"^robots\.true\.m1: 10 values \(one per robot\) given; the topology has "
                                            r"12 robots"):
        sc.with_topology(big, offsets=[[0.0, 0.0]] * 12)


def _three_link_data() -> dict:
    return tomllib.loads(cft.load_scenario("three_link").to_toml())


def test_disturbance_defaults_follow_the_number_of_joints():
    data = _three_link_data()
    data.pop("disturbance", None)
    sc = cft.Scenario.from_dict(data)
    assert sc.dof == 3
    assert sc.disturbance.amplitude == [-0.1] * 3 and sc.disturbance.omega == [1.0] * 3
    assert sc.disturbance.phase == pytest.approx([0.0, -np.pi / 2, 0.0])
    # a key the file sets is kept; the ones it leaves out follow d
    data["disturbance"] = {"amplitude": [0.2, 0.2, 0.2]}
    sc = cft.Scenario.from_dict(data)
    assert sc.disturbance.amplitude == [0.2] * 3 and len(sc.disturbance.phase) == 3
    # the two-joint defaults are the paper's d(t) = -0.1 col(cos t, sin t)
    paper = cft.Scenario.from_dict({k: v for k, v in cft.load_scenario("paper").to_dict().items()
                                    if k != "disturbance"})
    assert paper.disturbance.phase == pytest.approx([0.0, -np.pi / 2])


def test_a_disturbance_of_the_wrong_length_names_the_key_and_the_way_out():
    data = _three_link_data()
    data["disturbance"] = {"amplitude": [0.2, 0.2], "omega": [1.0, 1.0, 1.0], "phase": [0.0, 0.0, 0.0]}
    with pytest.raises(ScenarioError, match=r'^disturbance\.amplitude = \[0\.2, 0\.2\]: expected d = 3 values .*'
                                            r'leave it out to get the default for 3 joints, or set '
                                            r'disturbance\.kind = "none"$'):
        cft.Scenario.from_dict(data)
    data["disturbance"] = {"kind": "none"}
    assert cft.Scenario.from_dict(data).disturbance.kind == "none"


def test_the_arm_scenarios_name_the_extra_they_need(monkeypatch):
    import importlib.metadata as im

    real = im.distribution

    def missing(name):
        if name == "example-robot-data":
            raise im.PackageNotFoundError(name)
        return real(name)

    monkeypatch.setattr(im, "distribution", missing)
    with pytest.raises(ScenarioError, match=r"^robots\.true\.urdf = 'example-robot-data:panda_description/urdf/"
                                            r"panda\.urdf': needs the package example-robot-data, which is not "
                                            r'installed; install the arms extra: pip install "cftlab\[arms\]"$'):
        cft.load_scenario("panda")


def test_the_library_itself_does_not_require_the_arms():
    import importlib.metadata as im

    req = im.distribution("cftlab").requires or []
    plain = [r for r in req if "extra ==" not in r]
    assert not any(r.startswith("example-robot-data") for r in plain)
    assert any(r.startswith("example-robot-data") and 'extra == "arms"' in r for r in req)


def test_progress_prints_plain_lines_where_stderr_is_not_a_terminal(monkeypatch):
    from cftlab import simulation

    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    clock = iter(np.arange(0.0, 100.0, 2.0))
    monkeypatch.setattr(simulation._time, "perf_counter", lambda: float(next(clock)))
    bar = simulation._Progress(15.0, "paper", True, delay=1.0, every=5.0, terminal=False)
    for t in (1.0, 3.0, 6.0, 9.0, 12.0):
        bar(t)
    bar.close()
    lines = err.getvalue().splitlines()
    assert lines[0].startswith("paper: t = 1.00 / 15.00 s (7 %), ")
    assert len(lines) == 4 and lines[-1].startswith("paper: t = 12.00 / 15.00 s (80 %)")
    assert all("elapsed" in ln for ln in lines)


def test_a_notebook_gets_progress_by_default():
    code = ("import sys, types; sys.modules['ipykernel'] = types.ModuleType('ipykernel')\n"
            "from cftlab import simulation; print(simulation._in_notebook())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "True"


class _TinyPacer:
    """Kernel calls of 7 steps: what the pacer does on a large network, on a small one."""

    def __init__(self, robot_steps_per_step: int, **_: object) -> None:
        self.steps = 7
        self.calls = 0

    def done(self, steps: int, wall: float) -> None:
        self.calls += 1


def test_progress_advances_within_a_chunk_and_the_result_is_bit_identical(monkeypatch):
    """While progress is shown a chunk of steps is cut into short kernel calls (so the bar of a 10,000-robot run
    moves); the records are bit-identical to one call per chunk, and the progress callable sees every call."""
    from cftlab import simulation

    sc = cft.load_scenario("paper", ["simulation.t_end=0.2", "simulation.record_every=0.005"])
    ref = cft.simulate(sc, seed=3, progress=False)
    monkeypatch.setattr(simulation, "_Pacer", _TinyPacer)
    seen: list[float] = []
    res = cft.simulate(sc, seed=3, progress=seen.append)
    for name in ("q", "qd", "e", "tau", "xhat"):
        np.testing.assert_array_equal(res.ds[name].values, ref.ds[name].values)
    assert len(seen) > 400 // 7 and seen == sorted(seen) and seen[-1] == pytest.approx(0.2)


SLIDER_URDF = """<robot name="slider">
  <link name="base"/>
  <link name="cart"><inertial><mass value="2.0"/><origin xyz="0 0 0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="pole"><inertial><mass value="0.5"/><origin xyz="0 0 0.25"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="cart"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="50" velocity="2"/></joint>
  <joint name="hinge" type="revolute"><parent link="cart"/><child link="pole"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="20" velocity="5"/></joint>
</robot>
"""


def test_units_follow_the_joint_type(tmp_path):
    """A prismatic joint's position is in m, its force in N: in the result attributes and in the figures."""
    import matplotlib

    matplotlib.use("Agg")
    import xarray as xr

    from cftlab import plots
    from cftlab.results import Result
    from cftlab.simulation import joint_units

    path = tmp_path / "slider.urdf"
    path.write_text(SLIDER_URDF)
    arm = cft.robots.from_urdf(str(path))
    assert joint_units(arm) == ["m", "rad"]

    class Gantry:
        dof = 2
        joint_types = ("prismatic", "prismatic")

    assert joint_units(Gantry()) == ["m", "m"]
    assert joint_units(cft.robots.TwoLinkArm.from_physical(1, 1, 1, 1, 0.5, 0.5)) == ["rad", "rad"]

    t = np.linspace(0, 1, 5)
    z = np.zeros((5, 1, 2), np.float32)
    ds = xr.Dataset({k: (("time", "robot", "axis"), z) for k in ("e", "ed", "eps", "tau", "q")},
                    coords={"time": t, "robot": [1], "axis": [1, 2]}).assign(cluster=("robot", [1]))
    ds.attrs.update({"dof": 2, "joint_units": '["m", "rad"]', "scenario_toml": ""})
    res = Result(ds)
    fig7, fig8, fig10 = plots.fig7(res), plots.fig8(res), plots.fig10(res)
    assert [ax.get_ylabel().rsplit(" ", 1)[1] for ax in fig7.get_axes()] == ["(m)", "(rad)"]
    assert fig8.get_axes()[0].get_ylabel().endswith("(m/s)") and fig8.get_axes()[1].get_ylabel().endswith("(rad/s)")
    assert fig10.get_axes()[0].get_ylabel().endswith("(N)") and fig10.get_axes()[1].get_ylabel().endswith("(N m)")


def _helper(x):   # a plain Python function: numba cannot call it from a compiled law
    return 2.0 * x


def _controller_with(law_fn):
    from typing import ClassVar

    from cftlab.engine.part import Part

    class Bad(Part):
        laws: ClassVar[dict] = {"control": law_fn}

    return Bad


def test_a_law_is_checked_when_it_is_registered():
    """One line naming the law, its file and line, at registration (not a numba dump at the first compile)."""
    from cftlab.errors import ConfigError

    @cft.law
    def calls_helper(P, i, t, y, est, nom, own, out):
        for k in range(y.q.shape[0]):
            out.tau1[k] = _helper(y.e[k])

    @cft.law
    def unknown_name(P, i, t, y, est, nom, own, out):
        for k in range(y.q.shape[0]):
            out.tau1[k] = no_such_gain * y.e[k]  # noqa: F821

    @cft.law
    def short(P, i, t):
        pass

    def not_a_law(P, i, t, y, est, nom, own, out):
        pass

    here = r"tests/test_first_hour\.py:\d+"
    cases = [(calls_helper, rf"law control = '.*calls_helper' \(.*{here}\): calls _helper, a plain Python "
                            rf"function \(.*{here}\); numba cannot call it from compiled code: decorate _helper "
                            r"with @cft\.law$"),
             (unknown_name, rf"law control = '.*unknown_name' \(.*{here}\): name 'no_such_gain' is not defined "
                            rf"\(.*{here}\)$"),
             (short, r"takes 3 parameters \(P, i, t\); expected 8: control\(P, i, t, y, est, nom, own, "
                     r"out\)$"),
             (not_a_law, r"law control = '.*not_a_law' .* is a plain Python function; decorate it with @cft\.law$")]
    for fn, pattern in cases:
        with pytest.raises(ConfigError, match=r"^controller 'fh-bad': " + pattern if fn is not short else pattern):
            cft.register_controller("fh-bad", _controller_with(fn))
        assert "fh-bad" not in cft.registry.CONTROLLERS


def test_python_dash_m_runs_the_command_line():
    """``python -m cftlab`` is the ``cftlab`` script (src/cftlab/__main__.py)."""
    r = subprocess.run([sys.executable, "-m", "cftlab", "scenarios"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "panda-mujoco:" in r.stdout and "paper:" in r.stdout
