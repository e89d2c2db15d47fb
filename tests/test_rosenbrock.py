"""The linearly implicit integrator ros34pw2 (issue: results you can trust numerically, the stiff option).

References independent of the code under test:
- the method's published stage equations (Rang & Angermann 2005, the k-form with W), written here, against
  scipy's Radau at tight tolerance: observed orders 3 (solution) and 2 (embedded), with the exact Jacobian
  and with a wrong one (the W-method property the engine relies on);
- its stability function on the left half-plane (L-stability);
- on the paper scenario, a fine fixed-step RK4 run and an explicit error-controlled run.
"""

import tomllib
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from typer.testing import CliRunner

import cftlab as cft
from cftlab.cli import app
from cftlab.config import Scenario
from cftlab.engine.tableau import LINEARLY_IMPLICIT, stability_function
from cftlab.errors import ConfigError, ScenarioError, StiffnessWarning

TAB = LINEARLY_IMPLICIT["ros34pw2"]
SHORT = {"simulation.t_end": 0.3, "simulation.record_every": 0.01}


def _f(y):
    """A stiff nonlinear test system (Robertson-like scaling, smooth): y0' = -50 (y0 - cos y1), y1' = y0."""
    return np.array([-50.0 * (y[0] - np.cos(y[1])), y[0]])


def _jac(y):
    return np.array([[-50.0, -50.0 * np.sin(y[1])], [1.0, 0.0]])


def _k_form_step(y, h, W, b):
    """One step of the published form: (I - h g W) k_i = h f(y + sum a_ij k_j) + h W sum g_ij k_j."""
    S = TAB.stages
    k = np.zeros((S, y.size))
    Mat = np.eye(y.size) - h * TAB.gamma * W
    for i in range(S):
        yi = y + TAB.alpha[i, :i] @ k[:i]
        k[i] = np.linalg.solve(Mat, h * _f(yi) + h * W @ (TAB.Gamma[i, :i] @ k[:i]))
    return y + b @ k


@pytest.mark.parametrize("wrong_w", [False, True])
def test_ros34pw2_has_order_3_with_order_2_embedded_for_any_w(wrong_w):
    y0, T = np.array([1.0, 0.0]), 0.5
    ref = solve_ivp(lambda t, y: _f(y), (0, T), y0, method="Radau", rtol=1e-13, atol=1e-13).y[:, -1]
    errs = {"b": [], "bhat": []}
    hs = [T / n for n in (100, 200, 400)]   # h |lambda| = 0.25 .. 0.06: the asymptotic range
    for h in hs:
        for key, b in (("b", TAB.b), ("bhat", TAB.bhat)):
            y = y0.copy()
            for _ in range(round(T / h)):
                W = _jac(y) if not wrong_w else 0.5 * _jac(y) + np.array([[0.0, 3.0], [0.0, -1.0]])
                y = _k_form_step(y, h, W, b)
            errs[key].append(np.abs(y - ref).max())
    order = {k: np.log2(np.array(v[:-1]) / np.array(v[1:])) for k, v in errs.items()}
    assert np.all(order["b"] > 2.7) and np.all(order["b"] < 3.6), order
    assert np.all(order["bhat"] > 1.7) and np.all(order["bhat"] < 2.6), order


def test_ros34pw2_transformed_form_is_the_published_step():
    """The engine's u-form (A, C, m, e) gives the k-form's step and error estimate to round-off."""
    y, h = np.array([0.7, 0.3]), 0.05
    W = _jac(y)
    A, C, m, e = TAB.transformed
    S = TAB.stages
    U = np.zeros((S, 2))
    L = np.eye(2) / (h * TAB.gamma) - W
    for i in range(S):
        U[i] = np.linalg.solve(L, _f(y + A[i, :i] @ U[:i]) + (C[i, :i] @ U[:i]) / h)
    np.testing.assert_allclose(y + m @ U, _k_form_step(y, h, W, TAB.b), rtol=1e-13)
    np.testing.assert_allclose(e @ U, _k_form_step(y, h, W, TAB.b) - _k_form_step(y, h, W, TAB.bhat),
                               rtol=1e-10, atol=1e-15)


def test_ros34pw2_is_l_stable():
    x, y = np.meshgrid(-np.logspace(-3, 6, 60), np.linspace(-1e4, 1e4, 61))
    z = (x + 1j * y).ravel()
    assert np.abs(stability_function("ros34pw2", z)).max() <= 1.0 + 1e-12
    assert np.abs(stability_function("ros34pw2", 1j * np.linspace(-1e3, 1e3, 201))).max() <= 1.0 + 1e-12
    assert abs(stability_function("ros34pw2", np.array([-1e12]))[0]) < 1e-9     # R(-inf) = 0


# ------------------------------------------------------------------ on the closed loop
@pytest.mark.xdist_group("fine-rk4")
def test_paper_run_converges_to_fine_rk4_with_the_tolerance(paper_fine_short):
    """Global error of q over the paper's first 0.3 s (the stiff reaching phase) against RK4 at 1e-5 s."""
    errs, steps = [], []
    for rtol in (1e-4, 1e-6):
        sc = cft.load_scenario("paper", {**SHORT, "simulation.integrator": "ros34pw2", "simulation.rtol": rtol,
                                         "simulation.atol": rtol * 1e-2})
        ds = cft.simulate(sc, seed=0, progress=False).ds
        errs.append(float(np.abs(ds["q"].values.astype(float) - paper_fine_short["q"].values).max()))
        steps.append(ds.attrs["steps_accepted"])
        # the steps land on the record times: records are states of the method
        np.testing.assert_allclose(ds["time"].values, paper_fine_short["time"].values, rtol=0, atol=1e-12)
    assert errs[0] > 10 * errs[1] and errs[1] < 1e-5, errs
    assert steps[0] < steps[1]


def test_a_stiff_boundary_layer_costs_ros34pw2_few_steps_and_bs3_many():
    """A 100x thinner boundary layer (gain (beta + varpi)/epsilon = 1e5 through M^-1): bs3 is held at its
    stability limit, ros34pw2 is not, and both give the same trajectory."""
    over = {**SHORT, "simulation.t_end": 0.05, "controller.boundary_layer": 5e-4}
    runs = {}
    for name in ("bs3", "ros34pw2"):
        sc = cft.load_scenario("paper", {**over, "simulation.integrator": name, "simulation.rtol": 1e-6,
                                         "simulation.atol": 1e-8})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", StiffnessWarning)
            runs[name] = cft.simulate(sc, seed=0, progress=False).ds
    a, b = runs["bs3"], runs["ros34pw2"]
    # measured: 30,341 against 989 steps, and the trajectories agree to 1.1e-6 rad
    assert b.attrs["steps_accepted"] * 10 < a.attrs["steps_accepted"], (a.attrs, b.attrs)
    assert np.abs(a["q"].values - b["q"].values).max() < 1e-5


def test_steps_do_not_depend_on_chunks_or_batches():
    sc = cft.load_scenario("paper", {**SHORT, "simulation.t_end": 0.1, "simulation.integrator": "ros34pw2",
                                     "simulation.rtol": 1e-4, "simulation.atol": 1e-6})
    a = cft.simulate(sc, seed=0, progress=False).ds
    b = cft.simulate(sc, seed=0, progress=False, chunk_records=3).ds
    c = cft.simulate_batch(sc, [2, 0], progress=False)
    for other in (b, c[1].ds):
        np.testing.assert_array_equal(a["q"].values, other["q"].values)
        np.testing.assert_array_equal(a["tau"].values, other["tau"].values)
    assert a.attrs["steps_accepted"] == c[1].ds.attrs["steps_accepted"] != c[0].ds.attrs["steps_accepted"]
    assert a.attrs["rhs_evaluations"] > 4 * a.attrs["steps_accepted"] and a.attrs["stiff_stretches"] == 0


def test_ros34pw2_limits_and_rules_are_one_line_errors(tmp_path):
    from cftlab.scenarios import generate

    big = generate(20, 10, seed=0, t_end=0.01, dt=1e-3).with_overrides({"simulation.integrator": "ros34pw2"})
    with pytest.raises(ConfigError, match=r"the observer block has 3 N d = 1200 entries.*at most 600"):
        big.build()
    raw = tomllib.loads(cft.load_scenario("paper-faults").to_toml())
    raw["simulation"].pop("damping")
    raw["simulation"]["integrator"] = "ros34pw2"
    with pytest.raises(ScenarioError, match=r"'sensor_noise' is defined on the step grid.*'ros34pw2'"):
        Scenario.from_dict(raw, source="test")
    r = CliRunner().invoke(app, ["run", "paper", "--set", 'simulation.integrator="ros34"', "--out",
                                 str(tmp_path / "x")])
    assert r.exit_code == 2 and "'ros34pw2' (error-controlled, linearly implicit" in " ".join(r.output.split())
    assert not (tmp_path / "x").exists()


def test_block_lu_solves_like_numpy():
    """The integrator's LU with partial pivoting (engine/linalg.py) against numpy.linalg.solve, on random and on
    pivoting-needing matrices (a zero leading entry)."""
    import numba as nb

    from cftlab.engine.linalg import lu_factor_inplace, lu_solve_inplace

    @nb.njit
    def solve(A, b):
        LU, x, piv = A.copy(), b.copy(), np.empty(A.shape[0], dtype=np.int64)
        lu_factor_inplace(LU, piv)
        lu_solve_inplace(LU, piv, x)
        return x

    rng = np.random.default_rng(3)
    for n in (1, 2, 5, 25, 60):
        A = rng.normal(size=(n, n)) + n * np.eye(n) * rng.choice([0.0, 1.0])
        if n > 1:
            A[0, 0] = 0.0
        b = rng.normal(size=n)
        np.testing.assert_allclose(solve(A, b), np.linalg.solve(A, b), rtol=1e-9, atol=1e-12)


def test_a_settled_observer_stays_settled():
    """Regression test of a measured failure: with tangent differences in the observer block (sig(Phi)^(1/2) is
    not Lipschitz at 0), this observer-family study sample (magnitude 1e-2) had its settled observer error jump
    from 1e-4 to 1.3e-2 at t = 4.03 s in one accepted step, so its observer time read 4.04 s instead of 0.02 s
    (measured with the compiled block LU; with numpy's inverse the same sample happened to pass, a matter of
    round-off). W now takes secants of one step's increment there (engine/rosenbrock.py)."""
    from cftlab.metrics import observer_convergence_time
    from cftlab.study import _initial

    sc = cft.load_scenario("paper", {"simulation.integrator": "ros34pw2", "simulation.rtol": 1e-4,
                                     "simulation.atol": 1e-6, "simulation.t_end": 4.5,
                                     "actuator.right": [1.0, 0.0, 0.0], "actuator.left": [0.8, 0.0, 0.0]})
    ds = cft.simulate(sc, 2440950710608614359, progress=False, initial=_initial(sc.build(), 0.01, "observer")).ds
    assert observer_convergence_time(ds) <= 0.03
    assert float(np.abs(ds["xtilde"].sel(time=slice(1.0, None))).max()) < 1e-3
