"""Events (docs/model.md §12): switching topology, faults, noise, delay and packet loss.

The closed-loop tests run the paper scenario with one kernel for every event mix (the hooks are the same), so
they compile once. The laws of the delay line, the noise and the packets are checked on their own against
closed forms and statistics.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest
from typer.testing import CliRunner

import cftlab as cft
from cftlab.cli import app
from cftlab.errors import ScenarioError, TopologyError
from cftlab.model import events as ev

T_END = 8.0


def paper(events, t_end=T_END, **sim):
    raw = cft.load_scenario("paper").to_dict()
    raw["events"] = events
    raw["simulation"].update({"t_end": t_end, "stability_check": False, **sim})
    return cft.Scenario.from_dict(raw)


@pytest.fixture(scope="module")
def base():
    return cft.simulate(paper([]), seed=0, progress=False)


def intervals(res):
    return res.summary()["intervals"]


# ------------------------------------------------------------------------------ closed loop
def test_before_the_first_event_the_run_is_the_event_free_one(base):
    """The hooks change nothing where the tables say nothing happens: bit for bit up to the first event."""
    r = cft.simulate(paper([{"kind": "edge_drop", "edge": [6, 7], "interval": [0.05, 1.0]}]), seed=0, progress=False)
    t = r.ds["time"].values
    before = t < 0.05
    for k in ("q", "qd", "xhat", "tau"):
        assert np.array_equal(r.ds[k].values[before], base.ds[k].values[before]), k
    assert not np.array_equal(r.ds["xhat"].values[~before], base.ds["xhat"].values[~before])


def test_edge_drop_that_keeps_every_robot_reachable_reconverges():
    """Dropping 6 -> 7 from t = 0.2 s (during the observer's transient) to 3 s keeps robot 7 reachable from robot
    4: the observer converges anyway, and the tracking error re-enters ±0.01 in every interval (the re-settling
    time is reported). (A drop of 2 -> 3 would change nothing: robots 2 and 3 hold equal estimates, so the edge
    carries no information; the test above relies on that too.)"""
    r = cft.simulate(paper([{"kind": "edge_drop", "edge": [6, 7], "interval": [0.2, 3.0]}]), seed=0, progress=False)
    ivs = intervals(r)
    assert [(iv["t0"], iv["t1"]) for iv in ivs] == [(0.0, 0.2), (0.2, 3.0), (3.0, T_END)]
    assert ivs[1]["events"] == ["edge_drop 6->7 [0.2, 3) s"] and ivs[1]["changes"] == ["+E1"]
    assert ivs[2]["changes"] == ["-E1"]
    for iv in ivs[1:]:
        assert iv["assumptions"] == "ok"
        assert iv["observer_not_converged"] == []
    assert ivs[1]["resettle_time"] is not None and ivs[1]["resettle_time"] < 2.8          # into ±0.1 during the drop
    assert ivs[2]["resettle_time_fine"] is not None and ivs[2]["resettle_time_fine"] < 2.0   # ±0.01 after it
    assert r.summary()["final_max_abs_e"] < 0.01


def test_drop_that_cuts_robot_2_from_its_leader(tmp_path):
    """1 -> 2 is robot 2's only in-edge: ``check`` names the interval, the robot and the cluster and exits 2;
    with violations allowed the run goes on, robot 2's observer does not converge during the interval, and the
    summary says so for cluster 1 only."""
    drop = [{"kind": "edge_drop", "edge": [1, 2], "interval": [3.0, 6.0]}]
    sc = paper(drop)
    path = tmp_path / "cut.toml"
    path.write_text(sc.to_toml())
    r = CliRunner().invoke(app, ["check", str(path)], env={"COLUMNS": "250"})
    assert r.exit_code == 2
    last = r.output.strip().splitlines()[-1]
    assert last.startswith("error: events: on the interval [3, 6) s the graph loses its assumptions: Assumption 1 "
                           "violated: robot 2 of cluster 1 is not reachable from the cluster's leader"), last
    with pytest.raises(TopologyError, match=r"interval \[3, 6\) s .*robot 2 of cluster 1 .*"
                       r"allow_assumption_violations = true"):
        sc.build()
    with pytest.warns(cft.errors.CftlabWarning, match="robot 2 of cluster 1"):
        res = cft.simulate(paper(drop, allow_assumption_violations=True), seed=0, progress=False)
    ivs = intervals(res)
    assert "robot 2 of cluster 1" in ivs[1]["assumptions"]
    # robot 2's stale estimate also reaches clusters 2 and 3 through its signed edges 2 -> 4 and 2 -> 9: their
    # zero-sum cancellation (Assumption 2) needs robots 1 and 2 (and 2 and 3) to agree
    assert 1 in ivs[1]["observer_not_converged"]
    assert ivs[0]["observer_not_converged"] == [] and ivs[2]["observer_not_converged"] == []
    t = res.ds["time"].values
    xt = np.abs(res.ds["xtilde"].values[:, 1]).max(axis=1)
    assert xt[(t > 5.0) & (t < 6.0)].min() > 0.05      # robot 2 holds a stale estimate while the leader moves
    assert xt[t > 7.5].max() < 1e-2                    # and re-converges when the link is back


def test_pin_drop_stops_a_cluster_observer():
    with pytest.warns(cft.errors.CftlabWarning, match="no robot of cluster 2 is pinned"):
        res = cft.simulate(paper([{"kind": "pin_drop", "cluster": 2, "interval": [3.0, 6.0]}],
                                 allow_assumption_violations=True), seed=0, progress=False)
    assert intervals(res)[1]["observer_not_converged"] == [2]


def test_half_effective_actuator_hfna_against_no_compensation():
    """Robot 3's joint-1 actuator at 50 % from t = 4 s (paper-learning gains): HFNA still converges and ends
    with a smaller error than the same controller without its neural-adaptive part."""
    fault = [{"kind": "actuator", "robots": [3], "joints": [1], "effectiveness": 0.5, "t": 4.0}]
    out = {}
    for kind in ("hfna", "ft-no-compensation"):
        raw = cft.load_scenario("paper-learning", [f"controller.kind={kind}"]).to_dict()
        raw["events"] = fault
        raw["simulation"].update({"t_end": 12.0})
        res = cft.simulate(cft.Scenario.from_dict(raw), seed=0, progress=False)
        e = res.ds["e"].values
        t = res.ds["time"].values
        out[kind] = (np.abs(e[-1]).max(), np.sqrt((e[t >= 8.0] ** 2).mean()))
    assert out["hfna"][0] < 0.01
    assert out["hfna"][1] < 0.5 * out["ft-no-compensation"][1], out


def test_five_ms_delay_runs_and_differs(base):
    r = cft.simulate(paper([{"kind": "comm_delay", "delay": 0.005, "t": 0.0}]), seed=0, progress=False)
    d = np.abs(r.ds["xhat"].values - base.ds["xhat"].values).max()
    assert np.isfinite(r.ds["q"].values).all() and d > 1e-3
    # neighbours 5 ms late on a leader moving at 0.75 rad/s: the observer error is of order v0 * tau
    xt = np.abs(r.ds["xtilde"].values[r.ds["time"].values > 4.0]).max()
    assert 1e-4 < xt < 0.1


def test_noise_and_packet_loss_are_reproducible_from_the_seed():
    evs = [{"kind": "sensor_noise", "sigma_q": 1e-3, "sigma_qd": 1e-2, "t": 1.0},
           {"kind": "packet_loss", "p": 0.3, "t": 2.0}]
    sc = paper(evs, t_end=3.0)
    a = cft.simulate_batch(sc, [0, 1], progress=False)
    b = cft.simulate(sc, seed=0, progress=False)
    c = cft.simulate(sc, seed=1, progress=False)
    assert np.array_equal(a[0].ds["q"].values, b.ds["q"].values)     # batch, threads and chunks do not matter
    assert np.array_equal(a[1].ds["q"].values, c.ds["q"].values)
    # the noise is seeded: seed 1 draws other noise (and another initial state)
    t = b.ds["time"].values
    assert not np.array_equal(a[0].ds["tau"].values[t > 1.0], a[1].ds["tau"].values[t > 1.0])


def test_noise_reaches_the_controller_not_the_plant(base):
    """Before the noise starts the run is the noise-free one; after, the controller's local error ê carries the
    noise while the recorded true tracking error stays close to the noise-free run."""
    r = cft.simulate(paper([{"kind": "sensor_noise", "sigma_q": 1e-3, "t": 4.0}]), seed=0, progress=False)
    t = r.ds["time"].values
    assert np.array_equal(r.ds["q"].values[t < 4.0], base.ds["q"].values[t < 4.0])
    late = t > 5.0
    de_hat = r.ds["e_hat"].values[late] - base.ds["e_hat"].values[late]
    assert 3e-4 < de_hat.std() < 3e-3   # about sigma_q
    assert np.abs(r.ds["e"].values[late]).max() < 0.05


# ------------------------------------------------------------------------------ the laws
@nb.njit
def _delayed_many(E, s, j, col, w3):
    """Both paths of the delay line: ``delayed`` (packets) and ``neighbour`` with a ``delay_point`` (stages)."""
    out = np.empty((2, s.size))
    Y = np.zeros(1)
    for k in range(s.size):
        out[0, k] = ev.delayed(E.hist, E.hist0, E.h, 0, s[k], j, col, w3)
        s0, s1, w, before = ev.delay_point(E.hist, E.h, s[k])
        out[1, k] = ev.neighbour(E.held, E.hist, E.hist0, 0.0, 1.0, s0, s1, w, before, 0, Y, 0, 0, j, col, w3)
    return out


def test_delay_line_interpolates_a_linear_history_exactly():
    es = ev.EventSet.empty(2, 1)
    h, L = 0.01, 8
    es.h = h
    es.hist_len = L
    es.delay = True
    es._buffers(1)
    w3 = 3
    es.hist0[0] = np.arange(6.0)
    kk = 20   # steps 13..20 are in the ring
    for k in range(kk - L + 1, kk + 1):
        es.hist[0, k % L] = 1.0 + 2.0 * (k * h) + np.arange(6.0)
    s = np.linspace((kk - L + 1) * h, kk * h - 1e-9, 50)
    got = _delayed_many(es.params(), s, 1, 2, w3)
    np.testing.assert_allclose(got[0], 1.0 + 2.0 * s + 5.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[1], 1.0 + 2.0 * s + 5.0, rtol=0, atol=1e-12)
    assert _delayed_many(es.params(), np.array([-0.5, 0.0]), 1, 2, w3).tolist() == [[5.0, 5.0], [5.0, 5.0]]


@nb.njit
def _gauss_many(seed, n, i, k):
    out = np.empty((2, n))
    for a in range(n):
        out[0, a], out[1, a] = ev.gauss(seed, a, i, k)
    return out


def test_counter_noise_is_standard_normal_and_independent():
    seed = np.uint64(12345)
    x, x2 = _gauss_many(seed, 40000, 3, 1)
    y = _gauss_many(seed, 40000, 3, 2)[0]
    z = _gauss_many(np.uint64(12346), 40000, 3, 1)[0]
    assert abs(np.corrcoef(x, x2)[0, 1]) < 0.03   # the pair (q's and qd's noise) is independent too
    for v in (x, x2, y, z):
        assert abs(v.mean()) < 4 / np.sqrt(v.size)
        assert abs(v.std() - 1.0) < 0.02
        assert abs((v**4).mean() - 3.0) < 0.15          # Gaussian kurtosis
    assert abs(np.corrcoef(x, y)[0, 1]) < 0.03 and abs(np.corrcoef(x, z)[0, 1]) < 0.03
    assert np.array_equal(x, _gauss_many(seed, 40000, 3, 1)[0])


def test_packet_loss_keeps_the_fraction_p():
    sc = paper([{"kind": "packet_loss", "p": 0.3, "t": 0.0}], t_end=1.0)
    model = sc.build()
    E = model.events
    E.set_seeds([7])
    P = E.params()
    n = model.layout.size

    @nb.njit
    def frac(P, steps, indptr, indices, N, oxi, n):
        kept = 0
        total = 0
        for kk in range(1, steps):
            x = np.full(n, float(kk))
            ev.deliver(P, 0, kk, kk * 1e-3, x, oxi, indptr, indices, N)
            for i in range(N):
                for q in range(indptr[i], indptr[i + 1]):
                    if indices[q] != i:
                        total += 1
                        kept += P.held[0, q, 0] != kk
        return kept / total

    f = frac(P, 3000, model.indptr, model.indices, model.n_robots, model.layout.oxi, n)
    assert abs(f - 0.3) < 0.01


# ------------------------------------------------------------------------------ rules
@pytest.mark.parametrize("event, key, msg", [
    ({"kind": "edge_drop", "edge": [4, 2], "t": 1.0}, "events.0.edge", "unknown edge 4->2"),
    ({"kind": "edge_drop", "edge": [1, 11], "t": 1.0}, "events.0.edge", "= 11: unknown robot (robots are 1..10)"),
    ({"kind": "edge_add", "edge": [1, 2, 1.0], "t": 1.0}, "events.0.edge", "already has the edge 1->2"),
    ({"kind": "robot_silent", "robot": 0, "t": 1.0}, "events.0.robot", "= 0: unknown robot"),
    ({"kind": "pin_drop", "cluster": 4, "t": 1.0}, "events.0.cluster", "= 4: unknown cluster"),
    ({"kind": "actuator", "robots": [3], "joints": [3], "effectiveness": 0.5, "t": 1.0}, "events.0.joints",
     "= 3: unknown joint (joints are 1..2)"),
    ({"kind": "edge_drop", "edge": [2, 3], "t": 9.0}, "events.0.t", "= 9.0: outside the run [0, t_end = 8]"),
    ({"kind": "edge_drop", "edge": [2, 3], "interval": [5.0, 9.0]}, "events.0.interval", "outside the run"),
    ({"kind": "comm_delay", "delay": 1e-4, "t": 1.0}, "events.0.delay", "expected >= 2 dt = 0.001"),
    ({"kind": "edge_drop", "edge": [2, 3], "t": 1.0, "interval": [1.0, 2.0]}, "events.0.t",
     "give exactly one of t"),
    ({"kind": "actuator", "robots": [3], "effectiveness": 1.0, "t": 1.0}, "events.0.effectiveness",
     "changes nothing"),
    ({"kind": "packet_loss", "p": 1.0, "t": 1.0}, "events.0.p", "less than 1"),
])
def test_event_rules(event, key, msg):
    with pytest.raises(ScenarioError) as ei:
        paper([event])
    text = str(ei.value)
    assert text.startswith(key) and msg in text, text


def test_overlapping_contradictions_are_refused():
    with pytest.raises(ScenarioError, match=r"^events\.1: the actuator of robot 3, joint 1 is also changed by "
                       r"events\.0 at overlapping times"):
        paper([{"kind": "actuator", "robots": [3], "joints": [1], "effectiveness": 0.5, "t": 2.0},
               {"kind": "actuator", "robots": [3], "stuck": 0.0, "interval": [4.0, 5.0]}])
    with pytest.raises(ScenarioError, match=r"^events\.1: edge 2->3 is also changed"):
        paper([{"kind": "edge_drop", "edge": [2, 3], "interval": [2.0, 5.0]},
               {"kind": "edge_weight", "edge": [2, 3], "weight": 2.0, "interval": [4.0, 6.0]}])
    # one after the other is fine
    paper([{"kind": "edge_drop", "edge": [2, 3], "interval": [2.0, 4.0]},
           {"kind": "edge_weight", "edge": [2, 3], "weight": 2.0, "interval": [4.0, 6.0]}])


def test_noise_needs_a_fixed_step_integrator():
    with pytest.raises(ScenarioError, match=r"^events\.0\.kind = 'sensor_noise' is defined on the step grid"):
        paper([{"kind": "sensor_noise", "sigma_q": 1e-3, "t": 1.0}], integrator="bs3")


def test_packaged_paper_faults_runs_and_reports_every_interval():
    sc = cft.load_scenario("paper-faults")
    assert [e.kind for e in sc.events] == ["edge_drop", "actuator", "sensor_noise", "comm_delay", "packet_loss"]
    r = CliRunner().invoke(app, ["check", "paper-faults"], env={"COLUMNS": "250"})
    assert r.exit_code == 0, r.output
    assert r.output.count("Assumptions 1-2 ok") == 6


def test_robustness_study_is_seeded_resumable_and_complete(tmp_path):
    """``cftlab study robustness`` in miniature: two controllers, one value per factor, one seed, 2 s. Every
    (controller, factor, value) row is there, with 0 the shared event-free run; a second call computes nothing."""
    from cftlab.robustness import robustness_study

    sc = cft.load_scenario("paper")
    kw = {"controllers": ["hfna", "ft-no-compensation"], "delay_ms": [5.0], "noise": [1e-3], "loss": [0.2],
          "samples": 1, "seed": 3, "out": tmp_path, "t_end": 2.0, "progress": False}
    res = robustness_study(sc, **kw)
    rows = {(r["controller"], r["factor"], r["value"]): r for r in res["table"]}
    assert len(rows) == 2 * 3 * 2
    for c in ("hfna", "ft-no-compensation"):
        zero = [rows[(c, f, 0.0)]["final_max_abs_e"] for f in ("delay", "noise", "loss")]
        assert zero[0] == zero[1] == zero[2] and zero[0] is not None
        assert rows[(c, "delay", 5.0)]["final_max_abs_e"] != zero[0]
        assert all(r["failed"] == 0 for k, r in rows.items() if k[0] == c)
    for f in ("robustness.csv", "robustness.json", "robustness.png", "robustness.pdf"):
        assert (tmp_path / f).stat().st_size > 0
    again = robustness_study(sc, **kw)
    assert all(v["computed"] == 0 for v in again["sweeps"].values())
    assert again["table"] == res["table"]
    with pytest.raises(cft.errors.ConfigError, match=r"^--delay = \[0\.0\]: expected values > 0"):
        robustness_study(sc, **{**kw, "delay_ms": [0.0]})


def test_noise_and_faults_are_the_same_in_the_pipelined_robots_mode():
    """Robots mode (the observer of step k + 1 beside the robots of step k, engine/assemble.py) with sensor noise
    and an actuator fault gives the serial loop's results bit for bit."""
    evs = [{"kind": "sensor_noise", "sigma_q": 1e-3, "sigma_qd": 1e-2, "t": 0.2},
           {"kind": "actuator", "robots": [3], "joints": [1], "effectiveness": 0.5, "t": 0.3}]
    sc = paper(evs, t_end=0.6)
    a = cft.simulate_batch(sc, [0], progress=False, mode="serial")[0].ds
    b = cft.simulate_batch(sc, [0], progress=False, mode="robots")[0].ds
    for k in ("q", "xhat", "tau", "psi", "e_hat", "Khat_norm"):
        np.testing.assert_array_equal(a[k].values, b[k].values)
