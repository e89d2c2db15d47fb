"""Benchmark of MuJoCo as the true plant (issue 30, item 2): cost per robot-step of
:class:`cftlab.plants.mujoco.MujocoNetwork` against cftlab's own compiled plant evaluation of the same model.

Everything is measured in this one invocation, repeated ``--repeat`` times (min and median printed), with the
machine's load (``uptime``) before and after.

1. **MuJoCo.** N Pandas (6 and 60) in one model, 1 kHz control: per control period one ``MujocoNetwork.step(tau,
   nstep)`` (torques scattered into ``qfrc_applied``, ``mj_step(m, d, nstep)``) and one read of ``q`` and ``qd``
   (the gathers the engine needs), ``--periods`` periods. Timestep 1 ms with 1 substep and 0.5 ms with 2
   substeps; integrators implicitfast (one dynamics evaluation per step) and RK4 (four); contacts on (each arm's
   self-collision, the default) and off. The torque is the gravity hold of the start pose, held (the arms sag
   slowly); the URDF's damping 0.003, joint limits on. Reported: wall time / (N x MuJoCo steps), and
   / (N x periods). ``mj_step`` alone (one call of ``nstep = periods``) shows the Python overhead per period.
2. **cftlab.** The plant terms of its closed loop for one robot-evaluation: M(q) (CRBA) and h(q, qd) (RNEA) by the
   robot's compiled laws (``Robot._terms_kernel.mass_bias``, the engine's ``engine/evals.py`` composed with the
   UrdfArm laws, the call ``benchmarks/bench_urdf.py`` times) at S states near the home pose, plus the
   Cholesky solve of M qdd = tau - h (``engine.linalg.spd_solve``, the robots' default ``solve`` law) in a
   compiled loop over the same states. Not included: the controller, the observer, the actuator, the integrator's
   vector updates. The engine evaluates this once per stage: rk4 4, rkc8 (the ``panda`` scenario) 8 per step.

    python benchmarks/bench_mujoco.py                  # about a minute
    python benchmarks/bench_mujoco.py --json benchmarks/results/mujoco/RESULT.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import time
from pathlib import Path

import numpy as np

PANDA = "example-robot-data:panda_description/urdf/panda.urdf"
JOINTS = [f"panda_joint{k}" for k in range(1, 8)]
LOCK = {"panda_finger_joint1": 0.02}
HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        return f"load average: {os.getloadavg()}"


def _stats(xs: list[float]) -> dict[str, float]:
    return {"min": min(xs), "median": statistics.median(xs)}


def mujoco_case(n: int, timestep: float, nstep: int, integrator: str, contacts: bool, periods: int,
                repeat: int) -> dict:
    from cftlab.plants.mujoco import MujocoNetwork

    mass = np.linspace(1.0, 1.1, n)
    t0 = time.perf_counter()
    net = MujocoNetwork(PANDA, JOINTS, n_robots=n, locked=LOCK, mass_scale=mass, timestep=timestep,
                        integrator=integrator, contacts=contacts)
    build = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    q0 = HOME + rng.uniform(-0.2, 0.2, (n, 7))
    tau = np.array([net.bias(i, q0[i], np.zeros(7)) for i in range(n)])   # the gravity hold of the start pose
    per_call, per_step_raw = [], []
    for _ in range(repeat):
        net.set_state(q0, np.zeros((n, 7)), time=0.0)
        t0 = time.perf_counter()
        for _ in range(periods):
            net.step(tau, nstep)
            q, qd = net.q, net.qd
        per_call.append(time.perf_counter() - t0)
        assert np.isfinite(q).all() and np.isfinite(qd).all()
        net.set_state(q0, np.zeros((n, 7)), time=0.0)
        net.data.qfrc_applied[net.dof_index] = tau
        t0 = time.perf_counter()
        net._mj.mj_step(net.model, net.data, periods * nstep)
        per_step_raw.append(time.perf_counter() - t0)
    steps = n * periods * nstep
    return {"n_robots": n, "timestep": timestep, "nstep": nstep, "integrator": integrator, "contacts": contacts,
            "periods": periods, "build_s": build, "ncon_end": int(net.data.ncon), "nefc_end": int(net.data.nefc),
            "wall_s": _stats(per_call),
            "us_per_robot_step": _stats([w / steps * 1e6 for w in per_call]),
            "us_per_robot_period": _stats([w / (n * periods) * 1e6 for w in per_call]),
            "us_per_robot_step_mj_step_only": _stats([w / steps * 1e6 for w in per_step_raw])}


def cftlab_case(S: int, repeat: int) -> dict:
    import numba as nb

    import cftlab as cft
    from cftlab.engine.linalg import spd_solve

    arm = cft.robots.from_urdf(PANDA, JOINTS, locked=LOCK, mass_scale=1.1)
    rng = np.random.default_rng(1)
    Q, QD = HOME + rng.uniform(-0.2, 0.2, (S, 7)), rng.uniform(-1, 1, (S, 7))
    tau = rng.uniform(-5, 5, (S, 7))
    mod = arm._terms_kernel
    P = arm.params()
    M, H, C = np.zeros((S, 7, 7)), np.zeros((S, 7)), np.zeros((S, 7, 7))
    F = np.zeros((1, 1))
    mod.mass_bias(P, Q[:2], QD[:2], M[:2], H[:2], C[:2], F)   # compile / load

    @nb.njit(cache=False, nogil=True)
    def solves(M, H, tau, W, X):
        for s in range(M.shape[0]):
            W[:, :] = M[s]
            b = tau[s] - H[s]
            spd_solve(W, b, X[s], 7)

    W, X = np.zeros((7, 7)), np.zeros((S, 7))
    solves(M[:2], H[:2], tau[:2], W, X[:2])
    mb, sv = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        mod.mass_bias(P, Q, QD, M, H, C, F)
        mb.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        solves(M, H, tau, W, X)
        sv.append(time.perf_counter() - t0)
    ref = np.linalg.solve(M, (tau - H)[..., None])[..., 0]
    assert np.allclose(X, ref, rtol=1e-9, atol=1e-9)
    tot = [a + b for a, b in zip(mb, sv, strict=True)]
    return {"states": S, "us_mass_bias": _stats([w / S * 1e6 for w in mb]),
            "us_solve": _stats([w / S * 1e6 for w in sv]),
            "us_per_robot_evaluation": _stats([w / S * 1e6 for w in tot])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--periods", type=int, default=500, help="control periods of 1 ms per repeat")
    ap.add_argument("--states", type=int, default=20000)
    ap.add_argument("--short", action="store_true", help="N = 6 only, fewer periods (a smoke test)")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    import mujoco

    up0 = _uptime()
    print(f"before: {up0}")
    cf = cftlab_case(2000 if a.short else a.states, a.repeat)
    cases = []
    sizes = (6,) if a.short else (6, 60)
    periods = 50 if a.short else a.periods
    for n in sizes:
        for integrator in ("implicitfast", "RK4"):
            for timestep, nstep in ((1e-3, 1), (5e-4, 2)):
                for contacts in (True, False):
                    cases.append(mujoco_case(n, timestep, nstep, integrator, contacts, periods, a.repeat))
    up1 = _uptime()
    print(f"after:  {up1}")
    print(f"\nMuJoCo {mujoco.__version__}, {os.cpu_count()} cores, repeat {a.repeat}, {periods} periods of 1 ms; "
          "microseconds, min / median")
    print(f"cftlab compiled plant, one robot-evaluation (M + h + Cholesky solve), {cf['states']} states: "
          f"{cf['us_per_robot_evaluation']['min']:.2f} / {cf['us_per_robot_evaluation']['median']:.2f} "
          f"(M + h {cf['us_mass_bias']['min']:.2f}, solve {cf['us_solve']['min']:.2f}); per 1 ms step: "
          f"rk4 (4 evaluations) {4 * cf['us_per_robot_evaluation']['min']:.1f}, rkc8 (8) "
          f"{8 * cf['us_per_robot_evaluation']['min']:.1f}")
    print("| N | integrator | step × substeps | contacts | per robot-step | per robot-period (1 ms) | "
          "mj_step alone, per robot-step | vs cftlab per evaluation |")
    print("|---|---|---|---|---|---|---|---|")
    for c in cases:
        s, p, r = c["us_per_robot_step"], c["us_per_robot_period"], c["us_per_robot_step_mj_step_only"]
        ratio = s["min"] / cf["us_per_robot_evaluation"]["min"]
        print(f"| {c['n_robots']} | {c['integrator']} | {c['timestep'] * 1e3:g} ms × {c['nstep']} | "
              f"{'on' if c['contacts'] else 'off'} | {s['min']:.2f} / {s['median']:.2f} | "
              f"{p['min']:.2f} / {p['median']:.2f} | {r['min']:.2f} / {r['median']:.2f} | {ratio:.1f}× |")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({
            "date": time.strftime("%Y-%m-%d %H:%M"), "uptime_before": up0, "uptime_after": up1,
            "cores": os.cpu_count(), "python": platform.python_version(), "mujoco": mujoco.__version__,
            "repeat": a.repeat, "periods": periods, "cftlab": cf, "mujoco_cases": cases}, indent=1))


if __name__ == "__main__":
    main()
