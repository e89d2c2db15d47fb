"""Benchmark of the linearly implicit integrator on a stiff fixed-time-study sample (issue: numerical trust).

The sample: the paper scenario with constant deadzone slopes (g = 1 right, 0.8 left), tracking family of
``cftlab study fixed-time`` at magnitude 10^k (default 10^4: every robot starts 10^4 rad and rad/s off its
slot, exact estimates), the study's first seed, over ``--t-end`` seconds (default 10). As the adaptive bound
grows, the boundary layer's modes reach about -1e7 1/s (docs/model.md §Integration). In the same invocation:

1. ``bs3``       explicit Bogacki-Shampine 3(2) at ``--rtol`` (held at its stability limit there);
2. ``ros34pw2``  the Rosenbrock-W method at the same rtol (atol = rtol / 100 for both).

Each is run ``--repeat`` times (default 1: the bs3 run takes tens of seconds); the table quotes steps,
evaluations, the minimum and median wall time, the ratio bs3 / ros34pw2 and the largest difference of the
recorded e(t) between the two (records every 0.01 s). The machine load is printed before and after.

    python benchmarks/bench_stiff.py [--k 4] [--t-end 10] [--rtol 1e-4] [--repeat 1] [--json out.json]

Measured (2026-12-15, load 0.9-1.0, one repeat): 10 s: bs3 11,978,110 steps in 140.2 s, ros34pw2 49,872 steps in
24.6 s (5.7x, 240x fewer steps), e(t) within 3.4 rad of |e| ~ 1e4. The first 5 s only (before the stiff stretch):
bs3 289,689 steps in 3.4 s, ros34pw2 19,953 steps in 9.8 s (bs3 2.9x faster: its loop is compiled, ros34pw2's is
Python around compiled evaluations).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
import warnings
from pathlib import Path

import numpy as np


def _run(integrator: str, k: float, t_end: float, rtol: float):
    import cftlab as cft
    from cftlab.errors import StiffnessWarning
    from cftlab.study import _initial
    from cftlab.sweep import sample_seeds

    sc = cft.load_scenario("paper", {"simulation.integrator": integrator, "simulation.rtol": rtol,
                                     "simulation.atol": rtol / 100, "simulation.t_end": t_end,
                                     "actuator.right": [1.0, 0.0, 0.0], "actuator.left": [0.8, 0.0, 0.0]})
    seed = sample_seeds(1000, 1)[0]   # the tracking family's first seed (study.py: seed + 1000 * family index)
    draw = _initial(sc.build(), 10.0**k, "tracking")
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StiffnessWarning)
        ds = cft.simulate(sc, seed, progress=False, initial=draw).ds
    return time.perf_counter() - t0, ds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--k", type=float, default=4.0, help="magnitude exponent (10^k)")
    ap.add_argument("--t-end", type=float, default=10.0)
    ap.add_argument("--rtol", type=float, default=1e-4)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    print(f"bench_stiff.py: tracking family at 10^{a.k:g}, {a.t_end:g} s, rtol {a.rtol:g}; "
          f"load average before {os.getloadavg()[0]:.2f}")
    _run("ros34pw2", a.k, 0.01, a.rtol)   # warm-up: kernel cache load
    _run("bs3", a.k, 0.01, a.rtol)
    rows, e = {}, {}
    for name in ("bs3", "ros34pw2"):
        walls = []
        for _ in range(a.repeat):
            w, ds = _run(name, a.k, a.t_end, a.rtol)
            walls.append(w)
        e[name] = ds["e"].values.astype(float)
        rows[name] = {"wall_min_s": min(walls), "wall_median_s": statistics.median(walls),
                      "steps_accepted": int(ds.attrs["steps_accepted"]),
                      "steps_rejected": int(ds.attrs["steps_rejected"]),
                      "rhs_evaluations": int(ds.attrs["rhs_evaluations"]), "step_min": float(ds.attrs["step_min"])}
    print(f"{'integrator':<10} {'steps':>10} {'rejected':>9} {'evaluations':>12} {'min step':>9} {'min s':>8} "
          f"{'median s':>9}")
    for name, r in rows.items():
        print(f"{name:<10} {r['steps_accepted']:>10} {r['steps_rejected']:>9} {r['rhs_evaluations']:>12} "
              f"{r['step_min']:>9.1e} {r['wall_min_s']:>8.2f} {r['wall_median_s']:>9.2f}")
    ratio = rows["bs3"]["wall_min_s"] / rows["ros34pw2"]["wall_min_s"]
    de = float(np.abs(e["bs3"] - e["ros34pw2"]).max())
    scale = float(np.abs(e["bs3"]).max())
    steps = rows["bs3"]["steps_accepted"] / rows["ros34pw2"]["steps_accepted"]
    print(f"bs3 / ros34pw2 wall (min): {ratio:.2f}x; steps {steps:.0f}x; max |e_bs3 - e_ros| = {de:.3g} rad "
          f"(max |e| {scale:.4g} rad)")
    print(f"load average after {os.getloadavg()[0]:.2f}")
    if a.json:
        a.json.write_text(json.dumps({"rows": rows, "ratio": ratio, "max_abs_de": de, "args": vars(a)}, default=str,
                                     indent=1) + "\n")


if __name__ == "__main__":
    main()
