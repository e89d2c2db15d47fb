"""The compiled engine against the independent plain-numpy reference of the paper's loop (tests/reference).

At random states the right-hand side and every recorded signal agree to 1e-10 relative for all five
controllers; short trajectories at dt = 1e-4 agree to round-off growth; threading modes and batching do
not change results; divergence is reported with time, robot and quantity.
"""

import tomllib
from importlib import resources

import numpy as np
import pytest
import xarray as xr

import cftlab as cft
from cftlab.errors import ScenarioError, SimulationDiverged
from cftlab.registry import CONTROLLERS
from cftlab.scenarios import generate

from .reference.paper_loop import KINDS, ReferenceLoop

PAPER = tomllib.loads((resources.files("cftlab") / "scenarios" / "paper.toml").read_text())


def _raw(kind: str, **over: object) -> dict:
    from cftlab.config import apply_overrides

    return apply_overrides(PAPER, {"controller.kind": kind, **over})


def _random_state(rng, ref: ReferenceLoop) -> dict:
    N, d, m = ref.N, ref.d, ref.m
    return {"q": rng.uniform(-5, 5, (N, d)), "qd": rng.uniform(-2, 2, (N, d)), "xi": rng.normal(size=(N, 3, d)),
            "Khat": 0.1 * rng.normal(size=(N, m, d)), "varpi": rng.uniform(0, 2, N)}


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


@pytest.mark.parametrize("kind", KINDS)
def test_rhs_and_signals_match_reference(kind):
    assert set(KINDS) <= set(CONTROLLERS)
    raw = _raw(kind)
    ref = ReferenceLoop(raw)
    model = cft.Scenario.from_dict(raw).build()
    rng = np.random.default_rng(7)
    for t in (0.0, 0.37, 4.2):
        st = _random_state(rng, ref)
        blocks = {k: v for k, v in st.items() if k in ("q", "qd", "xi")}
        if any(b.name == "Khat" for b in model.layout.ctrl_blocks):
            blocks.update(Khat=st["Khat"], varpi=st["varpi"])
        else:
            st["Khat"][:] = 0.0
            st["varpi"][:] = 0.0
        x = model.layout.pack(blocks)
        d_eng = model.layout.unpack(model.rhs(t, x))
        d_ref = ref.rhs(t, st)
        for k in ("q", "qd", "xi"):
            assert _rel(d_eng[k], d_ref[k]) < 1e-10, (kind, t, k)
        if "Khat" in d_eng:
            assert _rel(d_eng["Khat"], d_ref["Khat"]) < 1e-10 and _rel(d_eng["varpi"], d_ref["varpi"]) < 1e-10
        s_eng = model.signals(t, x)
        s_ref = ref.signals(t, st)
        for k in ("s", "e_hat", "ed_hat", "tau", "tau1", "tau2", "psi", "qdd", "F", "eps"):
            assert _rel(np.asarray(s_eng[k])[0], s_ref[k]) < 1e-10, (kind, t, k)
        for k in ("x0", "v0", "a0"):
            assert _rel(s_eng[k], s_ref[k]) < 1e-12


@pytest.mark.parametrize("kind", ["hfna"])  # the other kinds' right-hand sides are compared above
def test_short_trajectory_matches_reference(kind):
    """0.05 s at dt = 1e-4 (500 RK4 steps) from the seed-0 draw: engine and reference agree closely."""
    raw = _raw(kind, **{"simulation.t_end": 0.05, "simulation.dt": 1e-4, "simulation.record_every": 0.05})
    ref = ReferenceLoop(raw)
    st0 = ref.initial(0)
    _, states = ref.integrate(st0, 0.05, 1e-4)
    res = cft.simulate(cft.Scenario.from_dict(raw), seed=0, progress=False)
    q_ref = states[-1]["q"]
    q_eng = res.ds["q"].isel(time=-1).values
    assert np.abs(q_eng - q_ref).max() < 1e-5  # float32 records (rel. 6e-8 of |q| <= 5)
    np.testing.assert_array_equal(res.ds["q"].isel(time=0).values, st0["q"].astype(np.float32))


def test_modes_and_batching_give_the_same_numbers():
    sc = cft.load_scenario("paper", ["simulation.t_end=0.2", "simulation.dt=1e-4", "simulation.record_every=0.01"])
    model = sc.build()
    X0 = np.stack([model.initial_state(*sc.sample_initial(s)) for s in (0, 1, 2)])
    out = {}
    for mode in ("serial", "samples"):
        X = X0.copy()
        out[mode] = (model.run(X, 0, 2000, 1e-4, 100, True, mode), X)
    np.testing.assert_array_equal(out["serial"][1], out["samples"][1])
    one = cft.simulate(sc, seed=1, progress=False)
    three = cft.simulate_batch(sc, [0, 1, 2], progress=False)
    np.testing.assert_array_equal(one.ds["q"].values, three[1].ds["q"].values)


def test_chunking_does_not_change_results():
    sc = cft.load_scenario("paper", ["simulation.t_end=0.3"])
    a = cft.simulate(sc, seed=3, progress=False, chunk_records=1)
    b = cft.simulate(sc, seed=3, progress=False, chunk_records=7)
    for k in ("q", "tau", "Khat_norm", "varpi", "xtilde"):
        np.testing.assert_array_equal(a.ds[k].values, b.ds[k].values)
    assert a.ds.sizes["time"] == 31


def test_divergence_names_time_robot_quantity():
    sc = cft.load_scenario("paper", ["initial.qd=[-1e200, 1e200]", "simulation.t_end=0.1"])
    with pytest.raises(SimulationDiverged, match=r"diverged at t = .* \(seed 0\): \w+ of robot \d+ is not finite"):
        cft.simulate(sc, seed=0, progress=False)


def test_divergence_is_reported_alike_in_every_threading_mode():
    """The pipelined robots mode runs the observer one step ahead; at a blow-up it reports the serial loop's time,
    robot and quantity, with the state of the failed step."""
    sc = generate(2, 20, seed=1, t_end=0.05)
    sc = sc.with_overrides({"initial.qd": [-1e150, 1e150]})
    msgs = []
    for mode in ("serial", "robots"):
        with pytest.raises(SimulationDiverged) as exc:
            cft.simulate(sc, seed=0, progress=False, mode=mode)
        msgs.append(str(exc.value))
    assert msgs[0] == msgs[1]
    assert "diverged at t = " in msgs[0]


def test_divergence_inside_a_chunk_of_robots_mode_is_found_at_its_step(tmp_path):
    """Robots mode runs each block of robots through a chunk of steps at once. A blow-up in the middle of a
    chunk (here at step 141 of the chunk of steps 100-149, robot 305, on the last thread's share) is found at its
    step: the chunk is put back and run again step by step. The message and the records streamed before it
    equal serial mode's."""
    sc = generate(8, 40, seed=1, t_end=0.1).with_overrides({"initial.qd": [-1.5e3, 1.5e3],
                                                            "simulation.stability_check": False})
    msgs, parts = [], []
    for mode in ("serial", "robots"):
        path = tmp_path / f"{mode}.nc"
        with pytest.raises(SimulationDiverged) as exc:
            cft.simulate(sc, seed=0, progress=False, mode=mode, stream_to=path)
        msgs.append(str(exc.value))
        with xr.open_dataset(path) as ds:
            parts.append({k: ds[k].values for k in ("q", "xhat", "tau")})
    assert msgs[0] == msgs[1]
    assert "t = 0.0282 s" in msgs[0] and "robot 305" in msgs[0], msgs[0]
    assert parts[0]["q"].shape[0] >= 2
    for k in parts[0]:
        np.testing.assert_array_equal(parts[0][k], parts[1][k])


@pytest.mark.parametrize("integrator", ["rk4", "rkc10"])
def test_robots_mode_chunks_do_not_align_with_records(integrator):
    """Chunks of steps in robots mode (10-50 steps) against a record every 7 steps and a horizon that is not a
    whole number of chunks (371 = 7 x 53 steps: no divisor from 10 to 50): bit-identical to serial mode."""
    sc = generate(8, 40, seed=2, t_end=0.0742, dt=2e-4).with_overrides(
        {"simulation.record_every": 7 * 2e-4, "simulation.integrator": integrator,
         "simulation.stability_check": False})
    res = cft.simulate(sc, seed=0, progress=False, mode="robots")
    ser = cft.simulate(sc, seed=0, progress=False, mode="serial")
    for k in ("q", "qd", "xhat", "tau", "s", "Khat_norm", "x0"):
        np.testing.assert_array_equal(res.ds[k].values, ser.ds[k].values)
    assert res.ds.sizes["time"] == 54


@pytest.mark.parametrize("which", ["generated", "paper-faults"])
def test_observer_rows_alone_equal_the_whole_evaluation(which):
    """obs_rhs (the observer layer alone, for the stability check's Arnoldi iteration on the observer block)
    gives exactly the observer rows of the whole right-hand side, with events (packet loss, delay) too."""
    sc = generate(4, 30, seed=5) if which == "generated" else cft.load_scenario("paper-faults")
    m = sc.build()
    lay = m.layout
    rng = np.random.default_rng(1)
    X = m.initial_state(*sc.sample_initial(0))[None] + 0.3 * rng.standard_normal((3, lay.size))
    for t in (0.0, 1.7, 6.3):
        DX = np.zeros_like(X)
        m.kernel.obs_rhs(t, X, DX, *m._consts())
        np.testing.assert_array_equal(DX[:, lay.oxi:lay.oc], m.rhs(t, X)[:, lay.oxi:lay.oc])


def test_numpy_backend_is_a_clear_error():
    with pytest.raises(ScenarioError, match=r"^simulation\.backend = 'numpy': the numpy engine was removed"):
        cft.load_scenario("paper", ["simulation.backend='numpy'"])


def test_large_network_robot_mode_equals_serial():
    """Robots split over threads (stage by stage) give bit-identical results to one thread."""
    sc = generate(8, 40, seed=1, t_end=0.05)
    assert sc.graph.n_robots == 320
    res = cft.simulate(sc, seed=0, progress=False, mode="robots")
    ser = cft.simulate(sc, seed=0, progress=False, mode="serial")
    for k in ("q", "xhat", "tau", "Khat_norm", "x0"):
        np.testing.assert_array_equal(res.ds[k].values, ser.ds[k].values)
    assert res.ds.sizes["robot"] == 320 and res.ds.sizes["time"] == 6


def test_kernel_is_cached_on_disk_and_names_its_laws():
    from cftlab.model.local import hfna

    model = cft.load_scenario("paper").build()
    assert model.namespace()["ctrl_law"] is hfna.control
    path = model.kernel.__cache_dir__
    assert path.startswith(str(cft.engine.codegen.cache_dir()))
    # the same configuration in another process loads, not compiles (numba index next to the file)
    import subprocess
    import sys
    code = ("import time, cftlab as cft; m = cft.load_scenario('paper').build(); t = time.time(); "
            "m.run(m.initial_state(*cft.load_scenario('paper').sample_initial(0))[None].copy(), 0, 10, 5e-4, 5, "
            "True, 'serial'); print(time.time() - t)")
    cft.simulate("paper", seed=0, t_end=0.01, progress=False)  # make sure run_serial is compiled
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert float(out.stdout.strip()) < 5.0, out.stdout  # compiling takes ~15 s; loading well under 5 s


def _variant(name: str, d: dict) -> None:
    """Scenario variants exercising the optional branches of the reference (all with the hfna kind unless set)."""
    c = d["controller"]
    if name == "beta-list-sat":
        c.update(beta=[40.0 + i for i in range(10)], sign="sat")
    elif name == "saturation-varsigma-leakage":
        d["actuator"]["saturation"] = 30.0
        d["observer"]["varsigma"] = 0.5
        c["leakage"] = 0.2
    elif name == "no-deadzone-no-disturbance":
        d["actuator"], d["disturbance"] = {"kind": "none"}, {"kind": "none"}
    elif name == "rbf-haykin-full":
        c["rbf"] = {"n_neurons": 7, "width": "haykin", "form": "full", "center_range": [-3.0, 4.0]}
    elif name == "sinusoid-polynomial-leaders":
        d["leaders"][0] = {"kind": "sinusoid", "amplitude": [1.0], "omega": [0.5]}
        d["leaders"][1] = {"kind": "sinusoid", "amplitude": [1.0, 0.5], "omega": [0.5, 0.7], "phase": [0.1, 0.2],
                           "offset": [0.3, -0.2]}
        d["leaders"][2] = {"kind": "polynomial", "coefficients": [[0.1, 0.2], [0.3, -0.1], [0.05, 0.02],
                                                                  [0.01, -0.003]]}
    elif name == "one-value-robot-tables":
        for which in ("true", "nominal"):
            d["robots"][which] = {k: v[:1] for k, v in d["robots"][which].items()}
        d["robots"]["g"] = 9.81
    elif name == "defaults-only":
        for key in ("simulation", "disturbance", "actuator", "observer", "controller", "initial"):
            d.pop(key)
    elif name == "other-gains":
        c.update(m3=11, n3=5, m4=5, n4=7, sigma0=2.0, eta0=0.5, sigma4=1.5, eta4=0.7, alpha1=0.3, alpha2=0.5)
        d["observer"].update(m1=3, n1=2, m2=2, n2=3, sigma=[5.0, 6.0, 7.0], eta=[4.0, 3.0, 2.0])
    elif name == "ntsm-gains-sat":
        # the kind's table: its keys at the top level and in its sub-table [controller.ntsm]
        d["controller"] = {"kind": "ntsm", "sign": "sat", "beta": 20.0,
                           "ntsm": {"gamma": 2.0, "p": 7, "q": 5, "k": 3.0}}
    elif name == "lyapunov-late-adaptation":
        c.update(update_law="lyapunov", adapt_start=1.0, alpha1=50.0)
    elif name == "te-start-projection":
        c.update(adapt_start="Te", khat_max=0.2, varpi_max=1.0, alpha1=20.0, leakage=0.1)
    elif name == "pd-gains":
        d["controller"] = {"kind": "pd-consensus", "pd": {"kp": 50.0, "kd": 7.0}}
    else:
        raise KeyError(name)


VARIANTS = ("beta-list-sat", "saturation-varsigma-leakage", "no-deadzone-no-disturbance", "rbf-haykin-full",
            "sinusoid-polynomial-leaders", "one-value-robot-tables", "defaults-only", "other-gains",
            "ntsm-gains-sat", "pd-gains", "lyapunov-late-adaptation", "te-start-projection")



@pytest.mark.parametrize("variant", VARIANTS)
def test_scenario_variants_match_reference(variant):
    """Optional branches (per-robot beta, sat, saturation, varsigma, leakage, no deadzone, Haykin/full RBF,
    sinusoid and polynomial leaders, one-value tables, defaults, other exponents and gains) against the oracle."""
    import copy

    data = copy.deepcopy(PAPER)
    _variant(variant, data)
    ref = ReferenceLoop(data)
    model = cft.Scenario.from_dict(copy.deepcopy(data)).build()
    rng = np.random.default_rng(2)
    has_net = any(b.name == "Khat" for b in model.layout.ctrl_blocks)
    for t in (0.0, 0.73, 4.2):
        st = _random_state(rng, ref)
        if not has_net:
            st["Khat"][:] = 0.0
            st["varpi"][:] = 0.0
        x = model.layout.pack(st)
        d_eng, d_ref = model.layout.unpack(model.rhs(t, x)), ref.rhs(t, st)
        for k in ref.blocks:
            if k in d_eng:
                assert _rel(d_eng[k], d_ref[k]) < 1e-10, (variant, t, k)
        s_eng, s_ref = model.signals(t, x), ref.signals(t, st)
        for k in ("s", "e_hat", "ed_hat", "tau", "tau1", "tau2", "psi", "qdd", "F", "eps"):
            assert _rel(np.asarray(s_eng[k])[0], s_ref[k]) < 1e-10, (variant, t, k)


def test_trajectories_match_reference_on_seeds_0_to_9_at_the_default_step():
    """Issue 10, item 7, re-measured at the default integrator and step on seeds 0-9, none hand-picked: the
    float64 state after 0.1 s of engine and reference (whose Chebyshev method is the published three-term
    recurrence, not the package's Butcher table).

    Measured (max abs. difference over q, qd, xi, Khat, varpi) with rkc10 at 5e-4 s after 0.1 s: < 5e-12 on
    every seed (q <= 5.8e-13, qd <= 4.4e-12). After 0.2 s the observer differs by 1.5e-7 on every seed (it does
    not depend on the seed; its round-off grows between 0.1 s and 0.2 s) and qd by up to 3.8e-7. With the
    former default, RK4 at 2e-4 s, seeds 0, 2, 6 agreed to 1e-10 after 0.1 s and the others differed by 1e-4
    to 5e-3; at 5e-4 s RK4 differed on every seed by 2e-3 to 1e-1. What the round-off does over a whole run
    is measured in README "Numerical trust"."""
    T = 0.1
    raw = _raw("hfna", **{"simulation.t_end": T, "simulation.record_every": T})
    integ, dt = raw["simulation"]["integrator"], raw["simulation"]["dt"]
    assert (integ, dt) == ("rkc10", 5e-4)
    n = round(T / dt)
    ref = ReferenceLoop(raw)
    sc = cft.Scenario.from_dict(raw)
    model = sc.build()
    diffs = []
    for seed in range(10):
        st0 = ref.initial(seed)
        _, states = ref.integrate(st0, T, dt, method=integ)
        q0, qd0 = sc.sample_initial(seed)
        np.testing.assert_array_equal(q0, st0["q"])
        X = np.ascontiguousarray(model.initial_state(q0, qd0)[None])
        model.run(X, 0, n, dt, n, True, "serial")
        got = model.layout.unpack(X[0])
        diffs.append(max(float(np.abs(got[k] - states[-1][k]).max()) for k in ("q", "qd", "xi", "Khat", "varpi")))
    assert max(diffs) < 1e-10, diffs


def test_run_records_into_given_arrays():
    """System.run(out=(REC, RSIG)) records into the caller's arrays (what simulate_batch does with its record
    store), in every threading mode, with the results of its own arrays; arrays of another shape are refused."""
    sc = cft.load_scenario("paper", {"simulation.t_end": 0.05, "simulation.stability_check": False})
    model = sc.build()
    X0 = np.ascontiguousarray(np.stack([model.initial_state(*sc.sample_initial(s)) for s in (0, 1, 2)]))
    stride = 20
    ref = model.run(X0.copy(), 0, 100, 5e-4, stride, True, "serial")
    nr = model.n_records(0, 100, stride, True)
    lay = model.layout
    for mode in ("serial", "samples"):
        REC = np.full((nr, 3, lay.n_robots, lay.n_rec), np.nan, dtype=np.float32)
        RSIG = np.full((nr, 3, lay.n_robots, 14, lay.dof), np.nan, dtype=np.float32)
        got = model.run(X0.copy(), 0, 100, 5e-4, stride, True, mode, out=(REC, RSIG))
        assert got[0] is REC and got[1] is RSIG
        np.testing.assert_array_equal(REC, ref[0])
        np.testing.assert_array_equal(RSIG, ref[1])
    with pytest.raises(ValueError, match="out arrays must be C-contiguous float32"):
        model.run(X0.copy(), 0, 100, 5e-4, stride, True, out=(REC[:-1], RSIG))


UNCOMPILED = """
import sys
import numpy as np
import cftlab as cft
r = cft.simulate("paper", t_end=0.005, record_every=0.001, integrator="rk4", progress=False)
np.save(sys.argv[1], np.stack([r.ds[k].values for k in ("q", "qd", "xhat", "tau", "s")]))
"""


def test_the_whole_loop_runs_uncompiled_and_agrees_with_the_compiled_kernel(tmp_path):
    """NUMBA_DISABLE_JIT=1 runs every law and the loop as plain Python (so a breakpoint in a law stops there):
    the stack arrays and bit casts fall back to numpy; the records agree with the compiled run's to float32."""
    import os
    import subprocess
    import sys

    out = tmp_path / "uncompiled.npy"
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1", "CFTLAB_CACHE_DIR": str(tmp_path / "cache")}
    p = subprocess.run([sys.executable, "-c", UNCOMPILED, str(out)], env=env, capture_output=True, text=True,
                       timeout=3600)   # a hang, not a slow machine
    assert p.returncode == 0, p.stderr[-2000:]
    assert "compiling the kernel" not in p.stdout   # nothing compiled
    r = cft.simulate("paper", t_end=0.005, record_every=0.001, integrator="rk4", progress=False)
    ref = np.stack([r.ds[k].values for k in ("q", "qd", "xhat", "tau", "s")])
    got = np.load(out)
    assert got.dtype == np.float32 and got.shape == ref.shape
    np.testing.assert_array_equal(got, ref)


def test_a_flag_that_is_off_prunes_its_branch_before_anything_in_it_is_compiled():
    """The loop's configuration is globals of real code: a branch on a flag that is off is removed before typing,
    so a law bound there (here one numba cannot compile) is never compiled; a name the module does not define is
    refused (a typo would otherwise bind nothing)."""
    import numba as nb

    from cftlab.engine import compose, evals
    from cftlab.model.robots import two_link

    @nb.njit(inline="always")
    def broken(P, i, q, qd, h, f):
        return undefined_name   # noqa: F821 (cannot compile)

    laws = two_link.TwoLinkArm.engine_laws()
    ns = {"HAS_BIAS": False, "NF": 4, "mass": laws["mass"], "coriolis": laws["coriolis"], "gravity": laws["gravity"],
          "features": laws["features"], "bias": broken}
    mod = compose.compose(evals, ns, "test_pruned")
    arm = cft.load_scenario("paper").build().plant
    q = np.random.default_rng(0).normal(size=(1, arm.n_robots, 2))
    M, C, G = (np.zeros((1, arm.n_robots, 2, 2)), np.zeros((1, arm.n_robots, 2, 2)), np.zeros((1, arm.n_robots, 2)))
    mod.eval_terms(arm.params(), q, q, M, C, G, np.zeros((4, arm.n_robots)))
    np.testing.assert_array_equal(M, arm.inertia(q))
    with pytest.raises(KeyError, match="no global 'HAS_BIASES'"):
        compose.compose(evals, {"HAS_BIASES": True}, "test_pruned")
