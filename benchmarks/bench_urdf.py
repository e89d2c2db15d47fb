"""Benchmark of the URDF arms: compiled dynamics against Pinocchio, per-DOF² cost against the two-link arm, and
closed-loop robot-steps/s for 10 Pandas.

Everything is measured in this one invocation (the baselines too), repeated ``--repeat`` times; the tables quote
the minimum and the median (rates and ratios from the minimum), with the machine load before and after.

1. ``dynamics``: M(q) + bias C(q, q̇)q̇ + g(q) at S random states, in a compiled loop over the engine's own laws
   (CRBA + RNEA for URDF arms; the closed forms for the two-link arm), against Pinocchio's ``crba`` +
   ``nonLinearEffects`` called from Python on the same states. Pinocchio's time includes its Python binding
   overhead per call (two calls per evaluation); ``pin_loop_overhead`` measures it with ``pin.neutral``.
2. ``closed loop``: the packaged ``panda`` scenario widened to 10 arms (2 clusters of 5), each scenario's own
   integrator (rkc8 for ``panda``, rkc6 for ``ur5``, rkc10 for ``paper``: printed per row) at h = 1e-4,
   ``System.run`` over 2000 steps after a warm-up; the same for ``ur5`` (6 arms) and ``paper`` (10 two-link arms).

    python benchmarks/bench_urdf.py            # about a minute once the kernels are compiled
    python benchmarks/bench_urdf.py --short    # fewer states and steps (run by tests/test_benchmarks.py)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np

PANDA = "example-robot-data:panda_description/urdf/panda.urdf"
UR5 = "example-robot-data:ur_description/urdf/ur5_robot.urdf"
PANDA_JOINTS = [f"panda_joint{k}" for k in range(1, 8)]



def _times(fn, repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _compiled_eval(robot, S: int, repeat: int, seed: int = 0) -> tuple[list[float], np.ndarray, np.ndarray]:
    """Seconds per evaluation of M + bias by the laws the loop calls (list over repeats), and the states used."""
    d = robot.dof
    rng = np.random.default_rng(seed)
    Q, QD = rng.uniform(-2, 2, (S, d)), rng.uniform(-2, 2, (S, d))
    mod = robot._terms_kernel   # engine/evals.py composed with the robot's laws (features per state, as the loop)
    M, H, C = np.zeros((S, d, d)), np.zeros((S, d)), np.zeros((S, d, d))
    P = robot.params()
    F = np.zeros((max(robot.n_features, 1), 1))
    mod.mass_bias(P, Q[:2], QD[:2], M[:2], H[:2], C[:2], F)   # compile / load
    walls = _times(lambda: mod.mass_bias(P, Q, QD, M, H, C, F), repeat)
    return [w / S for w in walls], Q, QD


def _pinocchio_eval(path: str, joints: list[str] | None, Q: np.ndarray, QD: np.ndarray, repeat: int):
    import pinocchio as pin

    from cftlab.model.robots.urdf import resolve_path

    model = pin.buildModelFromUrdf(str(resolve_path(path)))
    if joints is not None:
        lock = [model.getJointId(n) for n in model.names[1:] if n not in joints]
        q0 = pin.neutral(model)
        model = pin.buildReducedModel(model, lock, q0)
    data = model.createData()
    S = Q.shape[0]
    Qs = [np.ascontiguousarray(q) for q in Q]
    QDs = [np.ascontiguousarray(v) for v in QD]

    def run():
        for q, v in zip(Qs, QDs, strict=True):
            pin.crba(model, data, q)
            pin.nonLinearEffects(model, data, q, v)

    def neutral():
        for _ in range(S):
            pin.neutral(model)
            pin.neutral(model)

    walls = _times(run, repeat)
    over = _times(neutral, repeat)
    return [w / S for w in walls], [w / S for w in over]


def _closed_loop(name: str, n_per_cluster: int | None, steps: int, repeat: int) -> dict:
    import cftlab as cft
    from cftlab.config.build import sample_initial

    sc = cft.load_scenario(name)
    if n_per_cluster is not None:   # widen the scenario: n robots per cluster, same structure
        raw = sc.to_dict()
        K = len(raw["graph"]["clusters"])
        n = n_per_cluster
        raw["graph"]["n_robots"] = K * n
        raw["graph"]["clusters"] = [[k * n + j + 1 for j in range(n)] for k in range(K)]
        edges = []
        for k in range(K):
            ids = raw["graph"]["clusters"][k]
            edges += [[ids[j], ids[j + 1], 1.0] for j in range(n - 1)] + [[ids[0], ids[-1], 1.0]]
        edges += [[1, n + 2, 1.0], [2, n + 2, -1.0]]
        raw["graph"]["edges"] = edges
        raw["graph"]["pinning"] = [[k * n + 1, 1.0] for k in range(K)]
        off = raw["formation"]["offsets"]
        raw["formation"]["offsets"] = [off[j % len(off)] for j in range(K * n)]
        raw["robots"]["true"]["mass_scale"] = [1.0]
        sc = cft.Scenario.from_dict(raw)
    model = sc.build(check_graph=False)
    q0, qd0 = sample_initial(sc, 0)[:2]
    x0 = np.ascontiguousarray(model.initial_state(q0, qd0)[None])
    dt = 1e-4
    model.run(x0.copy(), 0, 20, dt, 20, True, "serial")   # compile / load
    walls = _times(lambda: model.run(x0.copy(), 0, steps, dt, steps, True, "serial"), repeat)
    N = model.n_robots
    return {"scenario": name, "integrator": model.tableau.name, "N": N, "d": model.dof, "steps": steps,
            "min_s": min(walls),
            "median_s": statistics.median(walls), "robot_steps_per_s": steps * N / min(walls)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--short", action="store_true")
    ap.add_argument("--repeat", type=int, default=None)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    repeat = a.repeat or (2 if a.short else 5)
    S = 2000 if a.short else 20000
    steps = 300 if a.short else 2000

    import cftlab as cft
    from cftlab.model.robots.two_link import TwoLinkArm, paper_parameters

    load0 = os.getloadavg()
    arms = {"panda": (cft.robots.from_urdf(PANDA, PANDA_JOINTS, locked={"panda_finger_joint1": 0.02}), PANDA,
                      PANDA_JOINTS),
            "ur5": (cft.robots.from_urdf(UR5), UR5, None)}
    two = TwoLinkArm.from_physical(**{k: v[:1] for k, v in paper_parameters("true").items()})
    dyn = {}
    t2, _, _ = _compiled_eval(two, S, repeat)
    dyn["two_link"] = {"d": 2, "ours_us": [w * 1e6 for w in t2]}
    for name, (arm, path, joints) in arms.items():
        ours, Q, QD = _compiled_eval(arm, S, repeat)
        pin_t, over = _pinocchio_eval(path, joints, Q, QD, repeat)
        dyn[name] = {"d": arm.dof, "ours_us": [w * 1e6 for w in ours], "pin_us": [w * 1e6 for w in pin_t],
                     "pin_overhead_us": [w * 1e6 for w in over]}
    loops = [_closed_loop("panda", 5, steps, repeat), _closed_loop("ur5", None, steps, repeat),
             _closed_loop("paper", None, steps, repeat)]
    load1 = os.getloadavg()

    print(f"machine load (1-min average) before {load0[0]:.2f}, after {load1[0]:.2f}; {repeat} repeats, "
          "min / median")
    print("\nM(q) + bias per evaluation (µs)")
    print(f"{'robot':10} {'d':>2} {'cftlab':>16} {'Pinocchio':>16} {'ratio':>7} {'pin call cost':>14} "
          f"{'per d² vs 2-link':>17}")
    base = min(dyn["two_link"]["ours_us"]) / 4
    for name, r in dyn.items():
        o = r["ours_us"]
        line = f"{name:10} {r['d']:>2} {min(o):7.3f} / {statistics.median(o):6.3f}"
        if "pin_us" in r:
            p = r["pin_us"]
            r["ratio_to_pinocchio"] = min(o) / min(p)
            line += (f" {min(p):7.3f} / {statistics.median(p):6.3f} {r['ratio_to_pinocchio']:7.2f} "
                     f"{min(r['pin_overhead_us']):14.3f}")
        else:
            line += f" {'':>16} {'':>7} {'':>14}"
        r["per_dof2_vs_two_link"] = (min(o) / r["d"] ** 2) / base
        line += f" {r['per_dof2_vs_two_link']:17.2f}"
        print(line)
    print("  ratio = cftlab / Pinocchio (target <= 5); Pinocchio is called from Python, two calls per evaluation, "
          "and 'pin call cost' is two pin.neutral calls")
    print("\nclosed loop, h = 1e-4, each scenario's own integrator, System.run (s)")
    print(f"{'scenario':10} {'integrator':>10} {'N':>3} {'d':>2} {'steps':>6} {'min':>8} {'median':>8} "
          f"{'robot-steps/s':>14}")
    for r in loops:
        print(f"{r['scenario']:10} {r['integrator']:>10} {r['N']:>3} {r['d']:>2} {r['steps']:>6} {r['min_s']:8.3f} "
              f"{r['median_s']:8.3f} "
              f"{r['robot_steps_per_s'] / 1e6:11.3f} M")
    pr = loops[0]["robot_steps_per_s"] / loops[2]["robot_steps_per_s"]
    print(f"  10 Pandas vs 10 two-link arms: {1 / pr:.1f}x the cost per robot-step")
    if a.json:
        a.json.write_text(json.dumps({"load": [load0[0], load1[0]], "dynamics": dyn, "closed_loop": loops}, indent=1))


if __name__ == "__main__":
    main()
