import tomllib

import numpy as np
import pytest

import cftlab as cft
from cftlab.config import Scenario, apply_overrides, packaged_scenarios, parse_override
from cftlab.errors import ScenarioError


def test_paper_holds_every_number_of_spec_9(paper):
    assert "paper" in packaged_scenarios()
    s = paper
    # integrator: the spec's RK4 at 5e-4 s was replaced by rkc10 at the same step by measurement (README
    # "Numerical trust")
    assert (s.simulation.t_end, s.simulation.dt, s.simulation.integrator) == (15.0, 5e-4, "rkc10")
    assert s.observer.sigma == [8, 9, 10] and s.observer.eta == [8, 9, 10]
    assert (s.observer.m1, s.observer.n1, s.observer.m2, s.observer.n2) == (2, 1, 1, 2)
    c = s.controller
    assert (c.alpha1, c.alpha2, c.beta, c.sigma0, c.eta0, c.sigma4, c.eta4) == (0.1, 1.01, 50.0, 1, 1, 1, 1)
    assert (c.m3, c.n3, c.m4, c.n4) == (9, 5, 7, 9)
    assert (c.rbf.n_neurons, c.rbf.width) == (10, 20.0)
    assert c.rbf.center_range == pytest.approx([-2 * np.pi, 2 * np.pi])
    off = np.array(s.formation.offsets)
    r3 = np.sqrt(3)
    np.testing.assert_allclose(off, [[0, 2 / 9], [-r3 / 9, -1 / 9], [r3 / 9, -1 / 9], [-0.16, 0.15], [0.15, 0.15],
                                     [0.15, -0.15], [-0.15, -0.15], [0, 0.25], [-r3 / 8, -1 / 8], [r3 / 8, -1 / 8]])
    assert [ld.phase for ld in s.leaders] == pytest.approx([0, 2 * np.pi / 3, 4 * np.pi / 3])
    assert all(ld.radius == 1.5 and ld.omega == 0.5 for ld in s.leaders)
    assert s.initial.q == [-5.0, 5.0] and s.initial.qd == [-0.2, 0.2]
    assert s.actuator.right == [1.0, -0.3, 0.0] and s.actuator.left == [0.8, 0.0, -0.2]
    assert s.disturbance.amplitude == [-0.1, -0.1]


def test_toml_round_trip(paper):
    again = Scenario.from_dict(tomllib.loads(paper.to_toml()))
    assert again.to_dict() == paper.to_dict()


def test_overrides():
    sc = cft.load_scenario("paper", ["controller.beta=40", "leaders.1.radius=2.0", "formation.offsets.3=[-0.15, 0.15]"])
    assert sc.controller.beta == 40 and sc.leaders[1].radius == 2.0 and sc.formation.offsets[3] == [-0.15, 0.15]
    assert parse_override("a.b=hello") == (["a", "b"], "hello")
    assert parse_override("a=[1, 2]") == (["a"], [1, 2])
    with pytest.raises(ScenarioError, match="key.path=value"):
        parse_override("nokey")
    with pytest.raises(ScenarioError, match="out of range"):
        apply_overrides({"a": [1]}, ["a.3=1"])


def test_initial_draw_is_seeded(paper):
    q0, qd0 = paper.sample_initial(7)
    q1, qd1 = paper.sample_initial(7)
    np.testing.assert_array_equal(q0, q1)
    rng = np.random.default_rng(7)
    np.testing.assert_array_equal(q0, rng.uniform(-5, 5, (10, 2)))
    np.testing.assert_array_equal(qd0, rng.uniform(-0.2, 0.2, (10, 2)))
    assert not np.array_equal(q0, paper.sample_initial(8)[0])


@pytest.mark.parametrize(("override", "pattern"), [
    ("controller.bogus=1", r"^controller\.bogus = 1: unknown key"),
    ("simulation.t_end=\"long\"", r"^simulation\.t_end = 'long': Input should be a valid number"),
    ("controller.rbf.width=-2.0", r"^controller\.rbf\.width = -2\.0: expected a number > 0 or 'haykin'"),
    ("controller.m4=9", r"^controller\.m4 = 9: expected m4 < n4 = 9"),
    ("controller.m4=11", r"^controller\.m4 = 11: expected m4 < n4 = 9"),
    ("controller.m3=7", r"^controller\.m3: m3/n3 = 7/5: expected m3/n3 >= 1 \+ m4/n4"),
    ("controller.n3=4", r"^controller\.n3 = 4: expected a positive odd integer"),
    ("formation.offsets=[[0.0, 0.0]]", r"^formation\.offsets: 1 offsets given for graph\.n_robots = 10"),
    ("graph.clusters.2=[]", r"^graph\.clusters\.2: cluster 3 is empty"),
    ("leaders.0.radius=-1.0", r"^leaders\.0\.radius = -1\.0: Input should be greater than 0"),
    ("simulation.dt=0.0007", r"^simulation: t_end = 15\.0: expected a whole multiple of dt"),
    ("initial.q=[5.0, -5.0]", r"initial\.q = \[5\.0, -5\.0\]: expected \[low, high\]"),
    ("robots.true.m1=[1.0, 2.0]", r"^robots\.true\.m1: 2 values given"),
])
def test_invalid_scenarios_name_the_key(override, pattern):
    with pytest.raises(ScenarioError, match=pattern) as info:
        cft.load_scenario("paper", [override])
    assert "\n" not in str(info.value)


def test_unknown_packaged_name_and_missing_file(tmp_path):
    with pytest.raises(ScenarioError,
                       match="no packaged scenario of that name .*packaged: panda, panda-mujoco, paper, "):
        cft.load_scenario("nosuch")
    with pytest.raises(ScenarioError, match="does not exist"):
        cft.load_scenario(tmp_path / "x.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("this is = = not toml")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        cft.load_scenario(bad)


def test_missing_required_key(paper):
    d = paper.to_dict()
    del d["graph"]
    with pytest.raises(ScenarioError, match="^graph: required key is missing"):
        Scenario.from_dict(d)


def test_graph_errors_surface_at_build(paper):
    sc = paper.with_overrides(["graph.edges.10=[1, 4, 2.0]"])  # breaks the zero-sum pair of robot 4
    with pytest.raises(cft.errors.TopologyError, match="Assumption 2 violated: robot 4 \\(cluster 2\\)"):
        sc.build()


def test_a_robot_pinned_twice_is_an_error():
    """Two pinning entries for one robot used to overwrite each other silently (last wins)."""
    with pytest.raises(ScenarioError, match=r"^graph\.pinning\.3 = \[1, 2\.0\]: robot 1 is pinned twice \(also "
                       r"pinning\.0\); give each pinned robot once"):
        cft.load_scenario("paper", ["graph.pinning=[[1, 1.0], [4, 1.0], [8, 1.0], [1, 2.0]]"])
