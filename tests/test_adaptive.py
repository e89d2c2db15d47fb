"""Error-controlled integration (dopri5, bs3) in the compiled engine, the fixed step's stability check, explicit
initial states and the convergence check (issue: results you can trust numerically).

References are independent of the code under test: the embedded pairs' order conditions (Butcher), a
fine fixed-step RK4 run, and the exact initial values a scenario gives. Bitwise checks (chunking, batching,
the record grid) are properties: the step sequence must not depend on them.
"""

import json
import math
import warnings
from typing import Any, ClassVar, NamedTuple

import numpy as np
import pytest
from typer.testing import CliRunner

import cftlab as cft
from cftlab.cli import app
from cftlab.engine.part import Config, Part
from cftlab.engine.tableau import ADAPTIVE, TABLEAUX, fixed_tableau, stability_function, stability_limit
from cftlab.errors import ScenarioError, SimulationDiverged, StepSizeTooSmall, StiffnessWarning

from .reference.paper_loop import rkc_step

SHORT = {"simulation.t_end": 0.3, "simulation.record_every": 0.01}


def _paper(**over: Any):
    return cft.load_scenario("paper").with_overrides({**SHORT, **over})


# ------------------------------------------------------------------ the tables
@pytest.mark.parametrize("name", list(ADAPTIVE))
def test_embedded_pairs_satisfy_their_order_conditions(name):
    t = ADAPTIVE[name]
    S = t.stages
    A, c = t.A[:S, :S], t.c[:S]
    b, bhat = t.b[:S], (t.b + t.e)[:S + 1]
    # propagated solution: order conditions up to order 4 (5 for dopri5: the order-5 set is checked by the
    # step-size behaviour below); embedded solution b - e (the error weights) to its own order
    conds = [lambda w, A_=A, c_=c: w.sum() - 1, lambda w, c_=c: w @ c_ - 1 / 2,
             lambda w, c_=c: w @ c_**2 - 1 / 3, lambda w, A_=A, c_=c: w @ (A_ @ c_) - 1 / 6]
    if t.order >= 4:
        conds += [lambda w, c_=c: w @ c_**3 - 1 / 4, lambda w, A_=A, c_=c: w @ (c_ * (A_ @ c_)) - 1 / 8,
                  lambda w, A_=A, c_=c: w @ (A_ @ c_**2) - 1 / 12, lambda w, A_=A, c_=c: w @ (A_ @ (A_ @ c_)) - 1 / 24]
    for f in conds:
        assert abs(f(b)) < 1e-14
    # embedded weights over the S + 1 stages (FSAL): order error_order
    Af, cf = t.A, t.c
    w = bhat
    emb = [w.sum() - 1, w @ cf - 1 / 2]
    if t.error_order >= 3:
        emb += [w @ cf**2 - 1 / 3, w @ (Af @ cf) - 1 / 6]
    if t.error_order >= 4:
        emb += [w @ cf**3 - 1 / 4, w @ (cf * (Af @ cf)) - 1 / 8, w @ (Af @ cf**2) - 1 / 12,
                w @ (Af @ (Af @ cf)) - 1 / 24]
    assert max(abs(x) for x in emb) < 1e-14
    assert np.allclose(t.P.sum(axis=1), t.b)          # the dense output ends at the step's solution
    assert abs(abs(stability_function(name, -t.stability_limit)[0]) - 1) < 2e-3


@pytest.mark.parametrize("s", [2, 3, 5, 8, 13, 20])
def test_rkc_tables_reproduce_the_recurrence_and_its_stability_interval(s):
    """The Butcher form of rkcS against the published recurrence on a nonlinear system, its order-2 conditions,
    and its real stability interval against the closed form beta(s) ~ 2/3 (s^2 - 1)(1 - 2 eps / 15)."""
    t = TABLEAUX[f"rkc{s}"]
    assert t.stages == s and t.order == 2
    assert abs(t.b.sum() - 1) < 1e-13 and abs(t.b @ t.c - 0.5) < 1e-13
    assert np.allclose(t.A.sum(axis=1), t.c)

    def f(tt, y):  # nonlinear and time-dependent, so the stage times count
        return np.array([-y[1] * y[0] - 30.0 * y[0] + np.cos(40 * tt), np.sin(y[0]) - 0.5 * y[1] ** 2])

    x, t0, h = np.array([0.7, -0.3]), 0.3, 0.01
    Y, ks = [], []
    for j in range(s):
        Y.append(x + h * sum((t.A[j, p] * ks[p] for p in range(j)), np.zeros(2)))
        ks.append(f(t0 + t.c[j] * h, Y[-1]))
    butcher = x + h * sum(t.b[j] * ks[j] for j in range(s))
    np.testing.assert_allclose(butcher, rkc_step(f, t0, x, h, s), rtol=1e-12, atol=1e-14)
    beta = stability_limit(f"rkc{s}")
    closed = 2 / 3 * (s * s - 1) * (1 - 2 / 15 * 2 / 13)
    assert abs(beta / closed - 1) < (0.2 if s <= 3 else 0.07), (beta, closed)
    inside = -np.linspace(0, beta, 2001)
    assert np.abs(stability_function(f"rkc{s}", inside)).max() <= 1 + 1e-12
    assert abs(stability_function(f"rkc{s}", -1.02 * beta)[0]) > 1


@pytest.mark.parametrize("s, eps", [(5, 1.0), (6, 4.0), (8, 4.0), (12, 10.0)])
def test_damped_rkc_reproduces_the_recurrence_and_widens_its_strip(s, eps):
    """``simulation.damping`` = eps: the Butcher table of rkc(s, eps) against the published recurrence with the same
    eps, its order-2 conditions, |R| <= 1 on its own real interval, and more damping -> a shorter real interval but
    |R| further below 1 just off the real axis (the strip that holds nearly real modes)."""
    t = fixed_tableau(f"rkc{s}", eps)
    assert t.stages == s and abs(t.b.sum() - 1) < 1e-13 and abs(t.b @ t.c - 0.5) < 1e-13

    def f(tt, y):
        return np.array([-y[1] * y[0] - 30.0 * y[0] + np.cos(40 * tt), np.sin(y[0]) - 0.5 * y[1] ** 2])

    x, t0, h = np.array([0.7, -0.3]), 0.3, 0.01
    ks = []
    for j in range(s):
        ks.append(f(t0 + t.c[j] * h, x + h * sum((t.A[j, p] * ks[p] for p in range(j)), np.zeros(2))))
    np.testing.assert_allclose(x + h * sum(t.b[j] * ks[j] for j in range(s)), rkc_step(f, t0, x, h, s, eps),
                               rtol=1e-12, atol=1e-14)
    beta, beta0 = stability_limit(f"rkc{s}", eps), stability_limit(f"rkc{s}")
    assert beta < beta0
    inside = -np.linspace(0, beta, 2001)
    assert np.abs(stability_function(f"rkc{s}", inside, eps)).max() <= 1 + 1e-12
    # on the segment [-0.9 beta, -0.1 beta] shifted by 2 % of beta off the axis
    z = -np.linspace(0.1, 0.9, 801) * beta + 0.02j * beta
    assert np.abs(stability_function(f"rkc{s}", z, eps)).max() < np.abs(stability_function(f"rkc{s}", z)).max()


def test_damping_reaches_the_kernel_and_the_result():
    """The scenario key reaches System (its table is rkc(s, eps)), the result's attributes record it, and it is
    refused for a method that is not RKC (one line naming the key)."""
    sc = _paper(**{"simulation.integrator": "rkc6", "simulation.damping": 4.0, "simulation.t_end": 0.02})
    model = sc.build()
    np.testing.assert_array_equal(model.tableau.A, fixed_tableau("rkc6", 4.0).A)
    assert not np.array_equal(model.tableau.A, TABLEAUX["rkc6"].A)
    r = cft.simulate(sc, progress=False)
    assert r.ds.attrs["rkc_damping"] == 4.0 and r.ds.attrs["integrator"] == "rkc6"
    assert cft.simulate(_paper(**{"simulation.integrator": "rkc6", "simulation.t_end": 0.02}),
                        progress=False).ds.attrs["rkc_damping"] == pytest.approx(2 / 13)
    with pytest.raises(cft.errors.ScenarioError, match=r"^simulation\.damping = 4: applies to the rkc integrators "
                       r"only, not integrator = 'rk4'"):
        _paper(**{"simulation.integrator": "rk4", "simulation.damping": 4.0})
    with pytest.raises(cft.errors.ScenarioError, match=r"^simulation\.damping = -1"):
        _paper(**{"simulation.integrator": "rkc6", "simulation.damping": -1.0})


@pytest.mark.parametrize("s", [3, 6, 10])
def test_rkc_is_second_order_on_a_smooth_system(s):
    """Global error at t = 1 of the Butcher form on a smooth nonlinear oscillator: halving h divides it by 4."""
    t = TABLEAUX[f"rkc{s}"]

    def f(y):
        return np.array([y[1], -np.sin(y[0]) - 0.1 * y[1]])

    def run(h):
        x = np.array([1.0, 0.0])
        for _ in range(round(1 / h)):
            ks = []
            for j in range(s):
                ks.append(f(x + h * sum((t.A[j, p] * ks[p] for p in range(j)), np.zeros(2))))
            x = x + h * sum(t.b[j] * ks[j] for j in range(s))
        return x

    ref = run(1e-4)
    errs = [float(np.abs(run(h) - ref).max()) for h in (0.04, 0.02, 0.01)]
    rates = [math.log2(errs[k] / errs[k + 1]) for k in range(2)]
    assert all(1.9 < r < 2.1 for r in rates), (errs, rates)


# ------------------------------------------------------------------ the engine
@pytest.fixture(scope="module")
def reference(paper_fine_short):
    """Fine fixed-step RK4 (dt = 1e-5) of the first 0.3 s: the reference for the adaptive runs."""
    return paper_fine_short


@pytest.mark.xdist_group("fine-rk4")
@pytest.mark.parametrize("name", ["dopri5", "bs3"])
def test_error_decreases_with_the_tolerance(reference, name):
    """Global error of q over 0.3 s against fine RK4. Measured: at rtol >= 1e-5 dopri5 runs near its stability
    limit in the boundary layer (stiff stretches) and its global error stays near 7e-4 (local control does
    not bound it there). Between rtol 3e-6 and 3e-7 dopri5's global error is erratic in rtol: 1.5e-5, 5.0e-6,
    8.6e-6, 6.9e-6 at 3e-6, 1e-6, 5e-7, 3e-7, and 1.05e-5, 3.05e-5, 3.1e-6, 6.0e-7 after last-bit changes of
    tanh (README "Speed"), so the claim at 1e-6 is "a few 1e-5" (bound 6e-5), not a value resting on last
    bits. Both pairs reach the float32 floor at 1e-7."""
    errs = []
    for rtol in (1e-4, 1e-6, 1e-7):
        sc = _paper(**{"simulation.integrator": name, "simulation.rtol": rtol, "simulation.atol": rtol * 1e-2})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", StiffnessWarning)
            ds = cft.simulate(sc, seed=0, progress=False).ds
        errs.append(float(np.abs(ds["q"].values.astype(float) - reference["q"].values).max()))
    # q ~ 5 rad is recorded in float32 (ulp 4.8e-7), which floors the last error: both records are rounded to
    # float32, so their difference is a whole number of ulps, one or two at the floor
    assert errs[0] > 10 * errs[1] and errs[1] >= errs[2], errs
    assert errs[0] < 2e-3 and errs[1] < 6e-5 and errs[2] <= 2 * 4.8e-7, errs


def test_steps_do_not_depend_on_chunks_batches_or_the_record_grid():
    sc = _paper(**{"simulation.integrator": "bs3"})
    a = cft.simulate(sc, seed=0, progress=False).ds
    b = cft.simulate(sc, seed=0, progress=False, chunk_records=7).ds
    c = cft.simulate_batch(sc, [3, 0, 5], progress=False)
    d = cft.simulate(sc, seed=0, progress=False, record_every=0.002).ds
    for other in (b, c[1].ds, d.isel(time=slice(None, None, 5))):
        np.testing.assert_array_equal(a["q"].values, other["q"].values)
        np.testing.assert_array_equal(a["tau"].values, other["tau"].values)
    assert c[0].ds.attrs["steps_accepted"] != c[1].ds.attrs["steps_accepted"]   # per-sample step sizes
    assert a.attrs["steps_accepted"] == c[1].ds.attrs["steps_accepted"]


def test_statistics_in_attributes_and_summary():
    r = cft.simulate(_paper(**{"simulation.integrator": "bs3", "simulation.max_step": 1e-3}), seed=0, progress=False)
    a = r.ds.attrs
    assert a["steps_accepted"] > 300 and a["steps_rejected"] >= 0
    assert 0 < a["step_min"] <= a["step_max"] <= 1e-3 * (1 + 1e-12)
    assert a["rhs_evaluations"] >= 3 * a["steps_accepted"]
    s = r.summary()
    for k in ("steps_accepted", "steps_rejected", "step_min", "step_max", "rtol", "atol"):
        assert k in s
    assert r.ds["time"].values[-1] == 0.3 and len(r.ds["time"]) == 31


def test_large_initial_errors_blow_up_rk4_but_not_the_adaptive_solver():
    """Magnitude 10^2 of the fixed-time study: RK4 at 5e-4 diverges in a few steps (the sig(Phi)^2 term);
    dopri5 rejects the non-finite and unstable trial steps and goes on with smaller ones."""
    from cftlab.study import _initial

    sc = _paper(**{"simulation.t_end": 0.05, "simulation.dt": 5e-4, "simulation.integrator": "rk4"})
    draw = _initial(sc.build(), 100.0)
    with pytest.raises(SimulationDiverged):
        cft.simulate(sc, seed=0, progress=False, initial=draw)
    ada = sc.with_overrides({"simulation.integrator": "dopri5"})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StiffnessWarning)
        r = cft.simulate(ada, seed=0, progress=False, initial=draw)
    assert np.isfinite(r.ds["q"].values).all()
    assert r.ds.attrs["step_min"] < 1e-5


class NanParams(NamedTuple):
    t_bad: float


@cft.law
def nan_law(P, i, t, y, est, nom, own, out):
    d = y.q.shape[0]
    for k in range(d):
        out.s[k] = y.e[k]
        out.net[k] = 0.0
        out.tau1[k] = -100.0 * y.e[k] - 20.0 * y.ed[k]
        out.tau2[k] = nom.h[k] if t < P.t_bad else math.nan   # a singular law: NaN from t_bad on
    for k in range(own.x.shape[0]):
        own.dx[k] = 0.0


class NanController(Part):
    Config = type("NanConfig", (Config,), {"__annotations__": {"t_bad": float}, "t_bad": 0.05})
    laws: ClassVar[dict[str, Any]] = {"control": nan_law}

    def __init__(self, cfg: Any, *, n_robots: int, dof: int) -> None:
        self.cfg = cfg

    def params(self) -> NanParams:
        return NanParams(float(self.cfg.t_bad))


cft.register_controller("test-nan", NanController, table="nan")


def test_divergence_is_reported_only_below_the_step_floor():
    """A law that turns NaN at t = 0.05: every trial step across it is rejected and halved, down to the floor;
    then the time, robot and quantity are named. Also with the deadzone, which must not hide a NaN torque."""
    for act in ("none", "deadzone"):
        sc = _paper(**{"simulation.integrator": "dopri5", "controller.kind": "test-nan", "simulation.min_step": 1e-9,
                       "actuator.kind": act})
        with pytest.raises(SimulationDiverged,
                           match=r"diverged at t = 0\.05\d* s \(seed 0\): (q|qd) of robot \d+ is not finite"):
            cft.simulate(sc, seed=0, progress=False)
    with pytest.raises(SimulationDiverged, match=r"diverged at t = 0\.05"):   # the fixed step too
        cft.simulate(_paper(**{"controller.kind": "test-nan"}), seed=0, progress=False)


def test_a_tolerance_below_round_off_stalls_with_a_named_error():
    sc = _paper(**{"simulation.integrator": "dopri5", "simulation.rtol": 1e-16, "simulation.atol": 1e-20,
                   "simulation.min_step": 1e-7})
    with pytest.raises(StepSizeTooSmall, match=r"integration stalled at t = .* simulation.min_step = 1e-07 s"):
        cft.simulate(sc, seed=0, progress=False)


def test_stiff_stretches_are_detected():
    sc = _paper(**{"simulation.integrator": "dopri5", "simulation.t_end": 0.5})
    with pytest.warns(StiffnessWarning, match="stayed limited by its stability region"):
        r = cft.simulate(sc, seed=0, progress=False)
    assert r.ds.attrs["stiff_stretches"] >= 1 and 0 < r.ds.attrs["stiff_since"] < 0.5


def test_fixed_step_beyond_the_stability_region_warns():
    """RK4 at the paper's former 5e-4 s leaves its stability region (|R(h lambda)| > 1); 2e-4 s does not."""
    rk4 = cft.load_scenario("paper", ['simulation.integrator="rk4"'])
    with pytest.warns(StiffnessWarning, match=r"beyond the stability region of rk4 .* \|R\(h lambda\)\| = .*"
                                              r'integrator = "rkc\d+" at this step'):
        cft.simulate(rk4, seed=0, dt=5e-4, t_end=3.5, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", StiffnessWarning)
        r = cft.simulate(rk4, seed=0, dt=2e-4, t_end=3.0, progress=False)
    assert r.ds.attrs["stability_amplification_max"] < 1.0


@pytest.mark.parametrize(("seed", "steps"), [(0, 300), (11, 22), (3, 1000)])
def test_dominant_eigenvalues_are_those_of_the_dense_difference_jacobian(seed, steps):
    """The stability check reads the spectrum from the observer block and the N local blocks only. That is
    exact because the Jacobian is block lower-triangular: here against the eigenvalues of the whole
    310 x 310 difference Jacobian, column by column, at the stiff moments of three seeds."""
    from cftlab.engine.assemble import _fd_step

    sc = cft.load_scenario("paper")
    m = sc.build()
    q0, qd0 = sc.sample_initial(seed)[:2]
    X = np.ascontiguousarray(m.initial_state(q0, qd0)[None])
    h = sc.simulation.dt
    m.run(X, 0, steps, h, steps, False)
    x, t = X[0], steps * h
    f0 = m.rhs(t, x)
    eps = _fd_step(x, f0, h)
    J = ((m.rhs(t, x[None] + eps * np.eye(x.size)) - f0[None]) / eps).T
    dense = np.linalg.eigvals(J)
    dense = dense[np.argsort(-np.abs(dense))][:6]
    block = m.dominant_eigenvalues(t, x, h=h, k=6)
    np.testing.assert_allclose(block, dense, rtol=1e-9)
    assert abs(dense[0]) > 1e3       # a stiff moment: the boundary layer's mode


def test_atol_per_block_and_its_errors():
    sc = _paper(**{"simulation.integrator": "bs3", "simulation.atol": {"q": 1e-9, "xi": 1e-7}})
    r = cft.simulate(sc, seed=0, progress=False)
    assert json.loads(r.ds.attrs["atol"]) == {"q": 1e-9, "xi": 1e-7}
    bad = _paper(**{"simulation.integrator": "bs3", "simulation.atol": {"Kh": 1e-9}})
    with pytest.raises(ScenarioError, match=r"simulation.atol: 'Kh' is not a state block \(blocks: q, qd, xi, Khat"):
        cft.simulate(bad, seed=0, progress=False)


def test_python_leaders_need_a_fixed_step():
    with pytest.raises(ScenarioError,
                       match=r"leaders.0.kind = 'python' is tabulated at the stage times of a fixed step"):
        cft.load_scenario("paper", ['leaders.0={kind = "python", target = "math:sin"}',
                                    'simulation.integrator="dopri5"'], allow_python=True)


# ------------------------------------------------------------------ explicit initial state
def test_explicit_initial_state_is_used_exactly():
    q = [[0.1 * i, -0.05 * i] for i in range(10)]
    sc = _paper(**{"initial.q": q, "initial.xhat": [[1.0, 2.0]] * 10, "initial.controller": {"varpi": 0.5},
                   "simulation.t_end": 0.01})
    r = cft.simulate(sc, seed=123, progress=False).ds
    np.testing.assert_array_equal(r["q"].values[0], np.float32(q))
    assert np.all(r["xhat"].values[0, :, 0] == 1.0) and np.all(r["xhat"].values[0, :, 1] == 2.0)
    assert np.all(r["varpi"].values[0] == 0.5)
    lo, hi = -0.2, 0.2   # qd still drawn from its range with the seed
    assert np.all((r["qd"].values[0] >= lo) & (r["qd"].values[0] <= hi))
    assert "initial.q" in r.attrs["initial_state"] and "controller.varpi" in r.attrs["initial_state"]
    # the draw is the one of the seed: q given, qd the first draw of default_rng(123)
    np.testing.assert_allclose(r["qd"].values[0], np.random.default_rng(123).uniform(lo, hi, (10, 2)), rtol=1e-6)


def test_explicit_initial_state_errors():
    with pytest.raises(ScenarioError, match=r"initial.q: 3 rows given for graph.n_robots = 10"):
        _paper(**{"initial.q": [[0.0, 0.0]] * 3})
    with pytest.raises(ScenarioError, match=r"initial.vhat.1 = \[0.0\]: expected d = 2 values"):
        _paper(**{"initial.vhat": [[0.0, 0.0], [0.0]] + [[0.0, 0.0]] * 8})
    sc = _paper(**{"initial.controller": {"theta": 1.0}})
    with pytest.raises(cft.errors.ConfigError, match=r"initial.controller.theta: .* no state block 'theta'"):
        cft.simulate(sc, seed=0, progress=False)


# ------------------------------------------------------------------ convergence check
def test_converge_command_and_run_convergence(tmp_path):
    r = CliRunner().invoke(app, ["converge", "paper", "--set", "simulation.t_end=1.0", "--set", "simulation.dt=2e-4",
                                 "--factor", "2", "--no-progress", "--out", str(tmp_path / "c")],
                           env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    res = json.loads((tmp_path / "c" / "convergence.json").read_text())
    assert res["refinement"] == {"kind": "step", "base": {"dt": 2e-4}, "refined": {"dt": 1e-4}}
    assert res["record_every"] == 1e-3 and res["passed"] and res["max_abs_de"] < 1e-3
    assert {m["metric"] for m in res["metrics"]} >= {"observer_time", "tracking_time", "final_max_abs_e"}
    r2 = CliRunner().invoke(app, ["run", "paper", "--t-end", "1", "--convergence", "--no-progress", "--set",
                                  "simulation.integrator=\"bs3\"", "--out", str(tmp_path / "r")])
    assert r2.exit_code == 0, r2.output
    summ = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summ["convergence"]["refinement"]["kind"] == "tolerance"
    assert summ["convergence"]["refinement"]["refined"]["rtol"] == pytest.approx(1e-7)
    assert summ["steps_accepted"] > 0 and "convergence check" in r2.output


def test_damping_rule_is_one_line_for_the_api_and_the_cli(tmp_path):
    """The rule lives in tableau.fixed_tableau; System (the API) and the CLI report it in one line (exit 2)."""
    from cftlab.engine.assemble import System

    sc = _paper(**{"simulation.integrator": "bs3"})
    model = sc.build()
    with pytest.raises(cft.errors.ConfigError, match=r"^simulation\.damping = 2: applies to the rkc integrators only, "
                       r"not integrator = 'bs3'$"):
        System(model.topology, model.leaders, model.plant, model.nominal, model.offsets, model.observer,
               model.controller, model.actuator, model.disturbance, "bs3", damping=2.0)
    r = CliRunner().invoke(app, ["run", "paper", "--set", 'simulation.integrator="dopri5"', "--set",
                                 "simulation.damping=2", "--out", str(tmp_path / "r")])
    assert r.exit_code == 2
    assert "simulation.damping = 2: applies to the rkc integrators only, not integrator = 'dopri5'" in r.output
    assert not (tmp_path / "r").exists()


def test_a_zero_valued_metric_passes_on_its_size_not_its_change(monkeypatch):
    """final max |x~| (exact value 0 once the observer has settled) at 2.6e-6 against 1.4e-8 rad, the paper's
    measured floors at 5e-4 and 5e-5 s: a change of 99 %, yet both far below 1 % of the settling tolerance.
    A regression check of the rule, on stand-in runs: the other metrics are equal."""
    from cftlab import convergence as cv

    class Run:
        def __init__(self, x):
            self.x = x
            t = np.linspace(0, 1, 3)
            import xarray as xr

            self.ds = xr.Dataset({"e": (("time", "robot", "axis"), np.zeros((3, 1, 2)))}, coords={"time": t},
                                 attrs={"wall_time_s": 0.1})

        def summary(self):
            return {"observer_time": 0.42, "final_max_abs_e": 6.4e-3, "final_max_abs_xtilde": self.x}

    for xa, xb, ok in ((2.6e-6, 1.4e-8, True), (3e-5, 1e-6, False), (0.5, 0.499, True)):
        runs = iter([Run(xa), Run(xb)])
        monkeypatch.setattr("cftlab.simulation.simulate", lambda *a, runs=runs, **k: next(runs))
        res = cv.convergence(cft.load_scenario("paper"), 0)
        row = next(r for r in res["metrics"] if r["metric"] == "final_max_abs_xtilde")
        assert row["passed"] is ok and res["passed"] is ok, (xa, xb, row)
