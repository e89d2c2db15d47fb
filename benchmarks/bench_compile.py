"""Benchmark of the compile latency of the cftlab engine against a plain one-function numba kernel (issue 26, item 2).

Every measurement runs in its own subprocess (``--case NAME``) with a fresh, empty ``CFTLAB_CACHE_DIR``
(``tempfile.mkdtemp``); the child prints one JSON line and the parent prints the table. Each time is measured
twice: wall (``time.perf_counter``) and CPU (``time.process_time`` of the child, all its threads: on a loaded
machine the fairer figure, since the wall time grows with the other processes' share of the cores).

Quantities:

1. ``paper``     cold compile of the ``paper`` configuration: the first ``cft.simulate("paper", t_end=0.01,
                 progress=False)`` of a process, minus the same call again in that process (so compile and load,
                 not the simulation); beside it the engine's own figure ``res.ds.attrs["compile_time_s"]``
                 (``cftlab.engine.codegen.compile_seconds``: the wall-clock time, ``time.perf_counter``, of
                 the kernel entry points' numba compile events; a wall figure, so it follows the load);
2. ``plugin``    the same for ``paper`` with a user plugin controller: a boundary-layer sliding-mode law written
                 by this script into a temporary directory (outside the package), named by the scenario's
                 ``plugins`` and ``controller.kind``;
3. ``panda``     the same for the packaged URDF scenario ``panda`` (six 7-dof arms);
4. ``warm``      warm load: a second process with the cache directory filled by the ``paper`` process of 1, first
                 call minus a warm call;
5. ``baseline``  a plain numba kernel of the paper loop written here (:func:`paper_loop_rk4`: one ``@numba.njit``
                 function, loops over robots and joints, no template, no generated code, ``cache=False``): its
                 compile is the first call on a one-step horizon minus a second such call. Once per invocation
                 the child also checks that it is the same loop: over ``CHECK_T`` seconds of RK4 at ``CHECK_DT``
                 its joint states agree with ``tests/reference/paper_loop.py`` (``ReferenceLoop``, the
                 plain-numpy oracle) within ``CHECK_TOL``.

The table gives the minimum and the median over ``--repeat`` runs (default 3, ``--short`` 1), the ratios
cftlab / plain numba (of the minima and of the medians, wall and CPU), and the issue's targets (paper <= 10 s,
plugin <= 15 s, panda <= 20 s, warm <= 1 s, ratio <= 4x; "on this machine when quiet") with "met" / "not met"
on the medians, for wall and for CPU; the load average (``os.getloadavg``) before and after.

    python benchmarks/bench_compile.py                        # 3 repeats (tens of minutes on a loaded machine)
    python benchmarks/bench_compile.py --short --json r.json  # 1 repeat, run by tests/test_benchmarks.py
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path
from typing import Any

import numba
import numpy as np

REPO = Path(__file__).resolve().parents[1]
T_END = 0.01               # horizon of the timed cft.simulate calls (s)
CHECK_T = 0.05             # horizon of the baseline-against-reference check (s)
CHECK_DT = 1e-4            # its RK4 step (s): inside RK4's stability region, so the two agree to round-off (at the
                           # paper's 5e-4 s RK4 amplifies round-off, tests/test_engine.py: 3e-3 to 6e-2 here)
CHECK_TOL = 1e-9           # max abs difference of q, qd allowed between the baseline and ReferenceLoop
CHECK_SEEDS = (0, 1, 2)
PLUGIN_MODULE = "cftlab_bench_smc"
PLUGIN_KIND = "bench-smc"
CASES = ("paper", "plugin", "panda", "warm", "baseline")
COMPILED = ("paper", "plugin", "panda")
TARGETS = {"paper": 10.0, "plugin": 15.0, "panda": 20.0, "warm": 1.0}   # seconds, issue 26 item 2
RATIO_TARGET = 4.0                                                      # cftlab / plain numba
TARGET_LABELS = {"paper": "paper cold compile", "plugin": "paper + plugin cold compile",
                 "panda": "panda cold compile", "warm": "paper warm load"}

# A user's controller module, written outside the package (the layout of tests/test_extension.py): a
# boundary-layer sliding-mode law on the observer errors, s = ed + lam e,
# tau = h0 + M0 (a_hat - lam ed) - k tanh(s / width), registered as controller.kind = "bench-smc".
PLUGIN_SOURCE = '''\
"""Boundary-layer sliding-mode controller, a cftlab plugin written by benchmarks/bench_compile.py."""

import math
from typing import Annotated, Any, ClassVar, NamedTuple

from pydantic import Field

import cftlab as cft
from cftlab.engine.linalg import computed_torque
from cftlab.engine.part import Config, Part


class SMCConfig(Config):
    lam: Annotated[float, Field(gt=0)] = 5.0
    k: Annotated[float, Field(gt=0)] = 20.0
    width: Annotated[float, Field(gt=0)] = 0.05


class SMCParams(NamedTuple):
    lam: float
    k: float
    width: float


@cft.law
def smc_law(P, i, t, y, est, nom, own, out):
    d = y.q.shape[0]
    for k in range(d):
        out.s[k] = y.ed[k] + P.lam * y.e[k]
        own.work[k] = est.a[k] - P.lam * y.ed[k]
        out.net[k] = 0.0
        out.tau1[k] = -P.k * math.tanh(out.s[k] / P.width)
    computed_torque(nom.M, nom.h, own.work, out.tau2)


class SMCController(Part):
    Config = SMCConfig
    laws: ClassVar[dict[str, Any]] = {"control": smc_law}

    def __init__(self, cfg: SMCConfig, *, n_robots: int, dof: int) -> None:
        self.cfg = cfg
        self.work_size = dof

    def params(self) -> SMCParams:
        return SMCParams(float(self.cfg.lam), float(self.cfg.k), float(self.cfg.width))


cft.register_controller("bench-smc", SMCController, table="smc")
'''


# ============================================================================================ the baseline kernel
@numba.njit(cache=False)
def paper_loop_rk4(X: np.ndarray, n_steps: int, dt: float, lam: np.ndarray, lam0: np.ndarray, grav: float,
                   A: np.ndarray, b: np.ndarray, cluster: np.ndarray, lead: np.ndarray, offs: np.ndarray,
                   dist: np.ndarray, dz: np.ndarray, obs: np.ndarray, ctrl: np.ndarray, pw: np.ndarray,
                   signed: np.ndarray, centers: np.ndarray) -> np.ndarray:
    r"""Integrate the paper's closed loop (Liu et al. 2024, eqs. (2), (6), (7)) with RK4, in place, in one function.

    Ported from ``tests/reference/paper_loop.py`` (``ReferenceLoop``, kind ``hfna``) for the options the
    ``paper`` scenario uses: the two-link plant with the true parameters, eq. (2); the fixed-time observer of
    the cluster leader on the signed graph, eq. (7); the HFNA local law, eq. (6) (NTSM sliding vector, RBF
    network :math:`\hat K^{\mathsf T}\varphi`, adaptive bound :math:`\hat\varpi`, tanh boundary layer); the
    deadzone actuator; the sinusoidal disturbance; circle leaders.

    Parameters
    ----------
    X : ndarray, shape (N, 11 + 2 m)
        State per robot, updated in place: ``q`` (2), ``qd`` (2), ``xi`` = (x_hat, v_hat, a_hat) row-major (6),
        ``Khat`` (m, 2) row-major (2 m), ``varpi`` (1).
    n_steps : int
        Steps of RK4 from t = 0 (step k starts at t = k dt).
    dt : float
        Step (s).
    lam, lam0 : ndarray, shape (N, 5)
        Lambda parameters of the true and the nominal arms.
    grav : float
        Gravity (m/s^2).
    A : ndarray, shape (N, N)
        Signed adjacency, ``A[i, j]`` = weight of the edge j -> i.
    b : ndarray, shape (N,)
        Pinning gains.
    cluster : ndarray of int, shape (N,)
        Cluster (leader) index of each robot.
    lead : ndarray, shape (K, 5)
        Circle leaders: radius, omega, phase, centre x, centre y.
    offs : ndarray, shape (N, 2)
        Formation offsets r_i.
    dist : ndarray, shape (3, 2)
        Disturbance amplitude, omega, phase: ``d_k = A_k cos(w_k t + phi_k)``.
    dz : ndarray, shape (8,)
        Deadzone: delta_h, delta_l, right slope (c0, c_sin, c_cos), left slope (c0, c_sin, c_cos).
    obs : ndarray, shape (2, 3)
        Observer gains sigma (row 0) and eta (row 1) of the x, v, a rows.
    ctrl : ndarray, shape (12,)
        sigma0, eta0, sigma4, eta4, beta, alpha1, alpha2, width, leakage, t_adapt, varsigma, rbf denominator.
    pw : ndarray, shape (8,)
        Exponents: of the controller, a = m3/n3 - m4/n4, n4/m4, a - 1, m3/n3, m4/n4 (also the factor of the
        D^2 term), (2 m4 - n4)/m4; of the observer, m1/n1 and m2/n2 (``sig(x)^p = sgn(x)|x|^p``).
    signed : ndarray of bool, shape (6,)
        Parity rule of the controller's powers ``pw[0:6]``: odd reduced numerator -> ``sgn(x)|x|^r``.
    centers : ndarray, shape (m,)
        RBF centres on the diagonal (the same value on the four inputs).

    Returns
    -------
    ndarray
        ``X`` (the final state).
    """
    N, W = X.shape
    m = centers.shape[0]
    nk = lead.shape[0]
    ko, kv = 10, 10 + 2 * m                   # offsets of Khat and varpi in a robot's state
    sigma0, eta0, sigma4, eta4 = ctrl[0], ctrl[1], ctrl[2], ctrl[3]
    beta, alpha1, alpha2, width, leak, t_adapt, varsigma, denom = (ctrl[4], ctrl[5], ctrl[6], ctrl[7], ctrl[8],
                                                                   ctrl[9], ctrl[10], ctrl[11])
    a_exp = pw[0]
    KS = np.empty((4, N, W))
    Y = np.empty((N, W))
    gam = np.empty((nk, 3, 2))
    phi = np.empty(m)
    s = np.empty(2)
    e = np.empty(2)
    ed = np.empty(2)
    inner = np.empty(2)
    tau = np.empty(2)
    h = dt
    for step in range(n_steps):
        t = step * dt
        for st in range(4):
            # ------------------------------------------------------------------ stage state and time
            if st == 0:
                ts = t
                for i in range(N):
                    for c in range(W):
                        Y[i, c] = X[i, c]
            elif st < 3:
                ts = t + h / 2
                for i in range(N):
                    for c in range(W):
                        Y[i, c] = X[i, c] + (h / 2) * KS[st - 1, i, c]
            else:
                ts = t + h
                for i in range(N):
                    for c in range(W):
                        Y[i, c] = X[i, c] + h * KS[2, i, c]
            F = KS[st]
            # ------------------------------------------------------------------ leaders: gamma_k(t)
            for k in range(nk):
                R, w, ph = lead[k, 0], lead[k, 1], lead[k, 2]
                u0, u1 = math.cos(w * ts + ph), math.sin(w * ts + ph)
                gam[k, 0, 0] = lead[k, 3] + R * u0
                gam[k, 0, 1] = lead[k, 4] + R * u1
                gam[k, 1, 0] = R * w * -u1
                gam[k, 1, 1] = R * w * u0
                gam[k, 2, 0] = -R * w * w * u0
                gam[k, 2, 1] = -R * w * w * u1
            d0 = dist[0, 0] * math.cos(dist[1, 0] * ts + dist[2, 0])
            d1 = dist[0, 1] * math.cos(dist[1, 1] * ts + dist[2, 1])
            for i in range(N):
                # -------------------------------------------------------------- observer, eq. (7)
                for r in range(3):
                    for k in range(2):
                        col = 4 + 2 * r + k
                        x_i = Y[i, col]
                        acc = 0.0
                        for j in range(N):
                            if A[i, j] != 0.0:
                                acc += A[i, j] * (x_i - Y[j, col])
                        Phi = acc + b[i] * (x_i - gam[cluster[i], r, k])
                        hi = abs(Phi) ** pw[6]
                        lo = abs(Phi) ** pw[7]
                        if Phi < 0.0:
                            hi, lo = -hi, -lo
                        dx = -(obs[0, r] * hi + obs[1, r] * lo)
                        if r < 2:
                            dx += Y[i, col + 2]
                        elif Phi != 0.0:
                            dx -= varsigma * (1.0 if Phi > 0.0 else -1.0)
                        F[i, col] = dx
                # -------------------------------------------------------------- HFNA local law, eq. (6)
                q0, q1, qd0, qd1 = Y[i, 0], Y[i, 1], Y[i, 2], Y[i, 3]
                c2, s2 = math.cos(q1), math.sin(q1)
                c1, c12 = math.cos(q0), math.cos(q0 + q1)
                l1, l2, l3, l4, l5 = lam0[i, 0], lam0[i, 1], lam0[i, 2], lam0[i, 3], lam0[i, 4]
                H00, H01, H11 = l1 + 2 * l2 * c2, l3 + l2 * c2, l3
                base0 = (-l2 * s2 * qd1) * qd0 + (-l2 * s2 * (qd0 + qd1)) * qd1 + grav * (l4 * c1 + l5 * c12)
                base1 = (l2 * s2 * qd0) * qd0 + grav * (l5 * c12)
                for k in range(2):
                    ek = Y[i, k] - offs[i, k] - Y[i, 4 + k]
                    edk = Y[i, 2 + k] - Y[i, 6 + k]
                    p = abs(ek) ** pw[0]
                    if signed[0] and ek < 0.0:
                        p = -p
                    D = eta0 + sigma0 * p
                    w = edk / D
                    p = abs(w) ** pw[1]
                    if signed[1] and w < 0.0:
                        p = -p
                    sk = ek + p
                    p = abs(ek) ** pw[2]
                    if signed[2] and ek < 0.0:
                        p = -p
                    Gam = -sigma0 * a_exp * p
                    p3 = abs(sk) ** pw[3]
                    if signed[3] and sk < 0.0:
                        p3 = -p3
                    p4 = abs(sk) ** pw[4]
                    if signed[4] and sk < 0.0:
                        p4 = -p4
                    delta = sigma4 * p3 + eta4 * p4
                    p = abs(w) ** pw[5]
                    if signed[5] and w < 0.0:
                        p = -p
                    inner[k] = Y[i, 8 + k] - Gam * edk * edk / D - pw[4] * D * D * p - delta
                    s[k], e[k], ed[k] = sk, ek, edk
                z0, z1, z2, z3 = q0, q1, qd0, qd1
                for j in range(m):
                    cj = centers[j]
                    phi[j] = math.exp(-((z0 - cj) ** 2 + (z1 - cj) ** 2 + (z2 - cj) ** 2 + (z3 - cj) ** 2) / denom)
                varpi = Y[i, kv]
                adapt = ts >= t_adapt
                for k in range(2):
                    nn = 0.0
                    for j in range(m):
                        nn += Y[i, ko + 2 * j + k] * phi[j]
                    tau2 = (base0 if k == 0 else base1) + (H00 if k == 0 else H01) * inner[0] \
                        + (H01 if k == 0 else H11) * inner[1]
                    tau1 = -nn - (beta + varpi) * math.tanh(s[k] / width)
                    tau[k] = tau1 + tau2
                    for j in range(m):
                        F[i, ko + 2 * j + k] = alpha1 * phi[j] * s[k] - leak * Y[i, ko + 2 * j + k] if adapt else 0.0
                F[i, kv] = alpha2 * (abs(s[0]) + abs(s[1])) - leak * varpi if adapt else 0.0
                # -------------------------------------------------------------- deadzone actuator
                rhs0, rhs1 = 0.0, 0.0
                for k in range(2):
                    tk = tau[k]
                    if tk >= dz[0]:
                        psi = (dz[2] + dz[3] * math.sin(tk) + dz[4] * math.cos(tk)) * (tk - dz[0])
                    elif tk <= dz[1]:
                        psi = (dz[5] + dz[6] * math.sin(tk) + dz[7] * math.cos(tk)) * (tk - dz[1])
                    else:
                        psi = 0.0
                    if k == 0:
                        rhs0 = psi
                    else:
                        rhs1 = psi
                # -------------------------------------------------------------- plant, eq. (2), true parameters
                l1, l2, l3, l4, l5 = lam[i, 0], lam[i, 1], lam[i, 2], lam[i, 3], lam[i, 4]
                M00, M01, M11 = l1 + 2 * l2 * c2, l3 + l2 * c2, l3
                rhs0 -= (-l2 * s2 * qd1) * qd0 + (-l2 * s2 * (qd0 + qd1)) * qd1 + grav * (l4 * c1 + l5 * c12) + d0
                rhs1 -= (l2 * s2 * qd0) * qd0 + grav * (l5 * c12) + d1
                det = M00 * M11 - M01 * M01
                F[i, 0], F[i, 1] = qd0, qd1
                F[i, 2] = (M11 * rhs0 - M01 * rhs1) / det
                F[i, 3] = (M00 * rhs1 - M01 * rhs0) / det
        for i in range(N):
            for c in range(W):
                X[i, c] = X[i, c] + (h / 6) * (KS[0, i, c] + 2 * KS[1, i, c] + 2 * KS[2, i, c] + KS[3, i, c])
    return X


def _lambdas(tab: dict[str, Any], n: int) -> np.ndarray:
    r"""``(N, 5)`` lambda parameters of the two-link arm from masses, lengths, centre distances (:math:`I=ml^2/3`)."""
    m1, m2, l1, l2, c1, c2 = (np.broadcast_to(np.asarray(tab[k], float), (n,))
                              for k in ("m1", "m2", "l1", "l2", "chi1", "chi2"))
    i1, i2 = m1 * l1**2 / 3, m2 * l2**2 / 3
    return np.stack([m1 * c1**2 + m2 * (l1**2 + c2**2) + i1 + i2, m2 * l1 * c2, m2 * c2**2 + i2,
                     m1 * c1 + m2 * l1, m2 * c2], axis=-1)


def _baseline_args(data: dict[str, Any]) -> tuple:
    """The arguments of :func:`paper_loop_rk4` after ``X, n_steps, dt``, read from the raw ``paper.toml`` tables.

    Only what the paper scenario uses is supported (circle leaders, sinusoid disturbance, deadzone without
    saturation, HFNA with the tanh layer, the paper's update law, half-form RBF); anything else is refused.
    """
    gr, rob, ob, c = data["graph"], data["robots"], data["observer"], data["controller"]
    rb, act, di = c["rbf"], data["actuator"], data["disturbance"]
    if (c["kind"], c.get("sign", "tanh"), c.get("update_law", "paper"), rb.get("form", "half")) != \
            ("hfna", "tanh", "paper", "half") or act["kind"] != "deadzone" or di["kind"] != "sinusoid" \
            or "saturation" in act or "khat_max" in c or "varpi_max" in c or rob["model"] != "two_link" \
            or any(ld["kind"] != "circle" for ld in data["leaders"]):
        raise SystemExit("the baseline kernel only covers the paper scenario's options")
    base, N = int(gr.get("index_base", 1)), int(gr["n_robots"])
    A = np.zeros((N, N))
    for j, i, a in gr["edges"]:
        A[int(i) - base, int(j) - base] += float(a)
    b = np.zeros(N)
    for i, bi in gr["pinning"]:
        b[int(i) - base] = float(bi)
    cluster = np.full(N, -1, dtype=np.int64)
    for k, members in enumerate(gr["clusters"]):
        for i in members:
            if cluster[int(i) - base] < 0:
                cluster[int(i) - base] = k
    lead = np.array([[ld["radius"], ld["omega"], ld.get("phase", 0.0), *ld.get("center", [0.0, 0.0])]
                     for ld in data["leaders"]], float)
    offs = np.asarray(data["formation"]["offsets"], float)
    dist = np.array([di["amplitude"], di["omega"], di["phase"]], float)
    dz = np.array([act["delta_h"], act["delta_l"], *act["right"], *act["left"]], float)
    obs = np.array([ob["sigma"], ob["eta"]], float)
    m3, n3, m4, n4 = (int(c[k]) for k in ("m3", "n3", "m4", "n4"))
    a = Fraction(m3, n3) - Fraction(m4, n4)
    exps = [a, Fraction(n4, m4), a - 1, Fraction(m3, n3), Fraction(m4, n4), Fraction(2 * m4 - n4, m4)]
    pw = np.array([float(r) for r in exps] + [ob["m1"] / ob["n1"], ob["m2"] / ob["n2"]], float)
    signed = np.array([r.numerator % 2 == 1 for r in exps])
    m = int(rb["n_neurons"])
    centers = np.linspace(rb["center_range"][0], rb["center_range"][1], m)
    ctrl = np.array([c["sigma0"], c["eta0"], c["sigma4"], c["eta4"], c["beta"], c["alpha1"], c["alpha2"],
                     c["boundary_layer"], c.get("leakage", 0.0), float(c.get("adapt_start", 0.0)),
                     ob.get("varsigma", 0.0), 2.0 * float(rb["width"]) ** 2], float)
    return (_lambdas(rob["true"], N), _lambdas(rob["nominal"], N), float(rob["g"]), A, b, cluster, lead, offs,
            dist, dz, obs, ctrl, pw, signed, centers)


def _paper_data() -> dict[str, Any]:
    from importlib import resources

    return tomllib.loads((resources.files("cftlab") / "scenarios" / "paper.toml").read_text())


def _pack(st: dict[str, np.ndarray]) -> np.ndarray:
    """ReferenceLoop's state blocks into the baseline's layout (one row per robot)."""
    n = st["q"].shape[0]
    return np.ascontiguousarray(np.concatenate([st["q"], st["qd"], st["xi"].reshape(n, -1),
                                                st["Khat"].reshape(n, -1), st["varpi"][:, None]], axis=1))


# ============================================================================================ child side
def _cpu_wall() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def _first_minus_warm(call: Callable[[], Any]) -> dict[str, Any]:
    """Wall and CPU seconds of the first ``call()`` of the process, minus those of a second, warm one."""
    w0, c0 = _cpu_wall()
    first = call()
    w1, c1 = _cpu_wall()
    call()
    w2, c2 = _cpu_wall()
    return {"first_wall_s": w1 - w0, "first_cpu_s": c1 - c0, "warm_wall_s": w2 - w1, "warm_cpu_s": c2 - c1,
            "wall_s": (w1 - w0) - (w2 - w1), "cpu_s": (c1 - c0) - (c2 - c1), "first": first}


def case_simulate(scenario: str, plugin_dir: str | None) -> dict[str, Any]:
    """The first ``cft.simulate`` of ``scenario`` (``paper``, ``plugin``, ``panda``) of a process, minus a warm one."""
    import cftlab as cft

    if scenario == "plugin":
        assert plugin_dir is not None
        sys.path.insert(0, plugin_dir)

        def call() -> Any:
            sc = cft.load_scenario("paper", [f'plugins=["{PLUGIN_MODULE}"]', f"controller.kind={PLUGIN_KIND}"],
                                   allow_python=True)
            return cft.simulate(sc, t_end=T_END, progress=False)
    else:
        def call() -> Any:
            return cft.simulate(scenario, t_end=T_END, progress=False)
    r = _first_minus_warm(call)
    res = r.pop("first")
    if "compile_time_s" in res.ds.attrs:   # engines before issue 26 did not report it (a side-by-side run)
        r["compile_time_s"] = float(res.ds.attrs["compile_time_s"])
    r["controller"] = str(res.ds.attrs.get("controller", ""))
    r["cache_files"] = sum(1 for p in Path(os.environ["CFTLAB_CACHE_DIR"]).rglob("*") if p.is_file())
    return r


def case_baseline(check: bool) -> dict[str, Any]:
    """Compile of :func:`paper_loop_rk4` (first one-step call minus a second), then optionally the reference check."""
    data = _paper_data()
    args = _baseline_args(data)
    N, m = int(data["graph"]["n_robots"]), int(data["controller"]["rbf"]["n_neurons"])
    X = np.zeros((N, 11 + 2 * m))
    dt = float(data["simulation"]["dt"])
    r = _first_minus_warm(lambda: paper_loop_rk4(X.copy(), 1, dt, *args))
    r.pop("first")
    r["signatures"] = len(paper_loop_rk4.signatures)
    if check:
        sys.path.insert(0, str(REPO))
        from tests.reference.paper_loop import ReferenceLoop

        ref = ReferenceLoop(data)
        n = round(CHECK_T / CHECK_DT)
        joint, full, moved, ref_s, base_s = [], [], [], 0.0, 0.0
        for seed in CHECK_SEEDS:
            st0 = ref.initial(seed)
            w0 = time.perf_counter()
            _, states = ref.integrate(st0, CHECK_T, CHECK_DT, "rk4")
            ref_s += time.perf_counter() - w0
            want = _pack(states[-1])
            w0 = time.perf_counter()
            got = paper_loop_rk4(_pack(st0), n, CHECK_DT, *args)
            base_s += time.perf_counter() - w0
            joint.append(float(np.abs(got[:, :4] - want[:, :4]).max()))
            full.append(float(np.abs(got - want).max()))
            moved.append(float(np.abs(want[:, :4] - _pack(st0)[:, :4]).max()))
        r["check"] = {"t_end": CHECK_T, "dt": CHECK_DT, "steps": n, "seeds": list(CHECK_SEEDS),
                      "tolerance": CHECK_TOL, "max_abs_diff_q_qd": max(joint), "max_abs_diff_q_qd_per_seed": joint,
                      "max_abs_diff_all_states": max(full), "max_abs_change_q_qd": max(moved),
                      "agree": max(joint) <= CHECK_TOL, "reference_s": ref_s, "baseline_s": base_s}
    return r


# ============================================================================================ parent side
def _child(args: list[str], env: dict[str, str]) -> dict[str, Any]:
    cmd = [sys.executable, str(Path(__file__).resolve()), *args]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        sys.stderr.write(out.stdout[-4000:] + out.stderr[-8000:])
        raise SystemExit(f"child {' '.join(args)} failed (exit {out.returncode})")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _stats(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Min and median of the wall and CPU seconds (and of the engine's compile_time_s, when reported)."""
    out: dict[str, Any] = {"runs": runs}
    keys = ["wall_s", "cpu_s"] + (["compile_time_s"] if "compile_time_s" in runs[0] else [])
    for k in keys:
        v = [r[k] for r in runs]
        out[k] = {"min": min(v), "median": statistics.median(v)}
    return out


def _ratios(q: dict[str, Any]) -> dict[str, Any]:
    base = q["baseline"]
    return {name: {f"{kind}_{stat}": q[name][kind][stat] / base[kind][stat]
                   for kind in ("wall_s", "cpu_s") for stat in ("min", "median")} for name in COMPILED}


def _verdicts(q: dict[str, Any], ratios: dict[str, Any]) -> list[dict[str, Any]]:
    """Every target of the issue against the medians (wall and CPU), "met" / "not met"."""
    rows = []
    for name, target in TARGETS.items():
        wall, cpu = q[name]["wall_s"]["median"], q[name]["cpu_s"]["median"]
        rows.append({"target": f"{TARGET_LABELS[name]} <= {target:g} s",
                     "limit": target, "wall": wall, "cpu": cpu, "wall_met": wall <= target, "cpu_met": cpu <= target})
    for name in COMPILED:
        wall, cpu = ratios[name]["wall_s_median"], ratios[name]["cpu_s_median"]
        rows.append({"target": f"{name} / plain numba <= {RATIO_TARGET:g}x", "limit": RATIO_TARGET, "wall": wall,
                     "cpu": cpu, "wall_met": wall <= RATIO_TARGET, "cpu_met": cpu <= RATIO_TARGET})
    return rows


def print_report(res: dict[str, Any]) -> None:
    q, ratios = res["quantities"], res["ratios"]
    labels = {"paper": "cold compile, paper", "plugin": f"cold compile, paper + plugin ({PLUGIN_KIND})",
              "panda": "cold compile, panda", "warm": "warm load, paper (cache filled by 1)",
              "baseline": "plain numba paper loop, cache=False"}
    hdr = (f"{'quantity':<44} {'wall min':>9} {'wall med':>9} {'CPU min':>9} {'CPU med':>9} "
           f"{'engine compile_time_s':>22}")
    print(hdr)
    print("-" * len(hdr))
    for name in CASES:
        r = q[name]
        ct = r.get("compile_time_s")
        ct_text = f"{ct['min']:.2f} / {ct['median']:.2f}" if ct else "-"
        print(f"{labels[name]:<44} {r['wall_s']['min']:>9.2f} {r['wall_s']['median']:>9.2f} "
              f"{r['cpu_s']['min']:>9.2f} {r['cpu_s']['median']:>9.2f} {ct_text:>22}")
    print(f"seconds; first call minus a warm call in the same process; min / median over {res['repeat']} "
          "repeat(s); engine compile_time_s = res.ds.attrs['compile_time_s'] of the first call (wall clock; "
          "min / median)")
    print()
    print(f"{'ratio cftlab / plain numba':<28} {'wall (min)':>11} {'wall (med)':>11} {'CPU (min)':>10} "
          f"{'CPU (med)':>10}")
    for name in COMPILED:
        r = ratios[name]
        print(f"{name:<28} {r['wall_s_min']:>10.1f}x {r['wall_s_median']:>10.1f}x {r['cpu_s_min']:>9.1f}x "
              f"{r['cpu_s_median']:>9.1f}x")
    print("(panda is a 7-dof URDF loop of 6 arms; the baseline is the two-link paper loop)")
    print()
    c = res["check"]
    print(f"baseline = reference: RK4 at {c['dt']:g} s over {c['t_end']:g} s ({c['steps']} steps, seeds "
          f"{', '.join(map(str, c['seeds']))}): max |q, qd (baseline) - q, qd (ReferenceLoop)| = "
          f"{c['max_abs_diff_q_qd']:.3g} "
          f"(tolerance {c['tolerance']:g}: {'agree' if c['agree'] else 'DISAGREE'}); all states "
          f"{c['max_abs_diff_all_states']:.3g}; q, qd moved by up to {c['max_abs_change_q_qd']:.3g}; "
          f"ReferenceLoop {c['reference_s']:.2f} s, baseline {c['baseline_s']:.4f} s")
    print()
    w = max(len(t["target"]) for t in res["targets"])
    print(f"{'target (issue 26, item 2)':<{w}}  {'wall (med)':>10}  {'verdict':<8}  {'CPU (med)':>10}  verdict")
    print("-" * (w + 52))
    for t in res["targets"]:
        unit = "x" if "numba" in t["target"] else " s"
        print(f"{t['target']:<{w}}  {t['wall']:>8.2f}{unit:<2}  {'met' if t['wall_met'] else 'not met':<8}  "
              f"{t['cpu']:>8.2f}{unit:<2}  {'met' if t['cpu_met'] else 'not met'}")
    print("verdicts on the medians; the issue's targets are for a quiet machine, where wall ~ CPU")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--short", action="store_true", help="1 repeat (run by tests/test_benchmarks.py)")
    ap.add_argument("--repeat", type=int, default=None, help="repeats of every quantity (default 3, --short 1)")
    ap.add_argument("--json", type=Path, help="also write all numbers here")
    ap.add_argument("--case", choices=("simulate", "baseline"), help=argparse.SUPPRESS)
    ap.add_argument("--scenario", choices=COMPILED, help=argparse.SUPPRESS)
    ap.add_argument("--plugin-dir", help=argparse.SUPPRESS)
    ap.add_argument("--check", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.case == "simulate":
        print(json.dumps(case_simulate(args.scenario, args.plugin_dir)))
        return
    if args.case == "baseline":
        print(json.dumps(case_baseline(args.check)))
        return

    repeat = args.repeat or (1 if args.short else 3)
    t_start = time.perf_counter()
    load_before = os.getloadavg()
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    print(f"bench_compile.py, {repeat} repeat(s); python {platform.python_version()}, numba {numba.__version__}, "
          f"{cores} usable core(s)")
    print(f"load average before (1/5/15 min): {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f}")
    sys.stdout.flush()
    plugin_dir = tempfile.mkdtemp(prefix="cftlab-bench-plugin-")
    Path(plugin_dir, f"{PLUGIN_MODULE}.py").write_text(PLUGIN_SOURCE)
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in CASES}
    check: dict[str, Any] = {}
    try:
        for rep in range(repeat):
            for name in ("paper", "plugin", "panda", "baseline"):
                cache = tempfile.mkdtemp(prefix=f"cftlab-bench-{name}-")
                env = {**os.environ, "CFTLAB_CACHE_DIR": cache}
                env.pop("NUMBA_DISABLE_JIT", None)
                t0 = time.perf_counter()
                try:
                    if name == "baseline":
                        r = _child(["--case", "baseline", *(["--check"] if rep == 0 else [])], env)
                        check = r.pop("check", check)
                        runs[name].append(r)
                    else:
                        runs[name].append(_child(["--case", "simulate", "--scenario", name, "--plugin-dir",
                                                   plugin_dir], env))
                        if name == "paper":    # 4. a second process on the cache the first one filled
                            runs["warm"].append(_child(["--case", "simulate", "--scenario", "paper"], env))
                finally:
                    shutil.rmtree(cache, ignore_errors=True)
                print(f"  repeat {rep + 1}/{repeat} {name:<8} done in {time.perf_counter() - t0:6.1f} s "
                      f"(1-min load {os.getloadavg()[0]:.2f})", file=sys.stderr, flush=True)
    finally:
        shutil.rmtree(plugin_dir, ignore_errors=True)
    load_after = os.getloadavg()
    quantities = {name: _stats(runs[name]) for name in CASES}
    ratios = _ratios(quantities)
    res = {"repeat": repeat, "cores": cores, "python": platform.python_version(), "numba": numba.__version__,
           "load_before": list(load_before), "load_after": list(load_after), "quantities": quantities,
           "ratios": ratios, "check": check, "targets": _verdicts(quantities, ratios)}
    res["total_s"] = time.perf_counter() - t_start
    print()
    print_report(res)
    print()
    print(f"load average after (1/5/15 min): {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f}; "
          f"total {res['total_s']:.0f} s")
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))
    if not check.get("agree", False):
        raise SystemExit("the baseline kernel does not agree with ReferenceLoop")


if __name__ == "__main__":
    main()
