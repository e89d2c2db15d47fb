"""Side-by-side run speed of two engines: one timed case per process, for alternating A/B runs.

Usage: ``python benchmarks/bench_ab.py CASE REPEAT``; prints one JSON line (min / median seconds, a checksum
of the records so that the two engines can be seen to compute the same numbers). Run the previous engine from
another checkout with ``PYTHONPATH=<checkout>/src`` and its own ``CFTLAB_CACHE_DIR``, alternating with this
one, in the same minutes (the machine is shared and noisy; quote the minimum)::

    for case in paper_run paper_sim gen10k_robots gen10k_serial panda_sim; do
      for i in 1 2; do
        PYTHONPATH=../old/src CFTLAB_CACHE_DIR=/tmp/kc-old python benchmarks/bench_ab.py $case 5
        python benchmarks/bench_ab.py $case 5
      done
    done

Cases: ``paper_run`` (``System.run`` of the paper scenario, RK4 at 5e-4 s, 30,000 steps, stability check off),
``paper_sim`` / ``panda_sim`` (``cft.simulate`` of the packaged scenario as shipped), ``gen10k_robots`` /
``gen10k_serial`` (``System.run`` of ``generate(1000, 10)``, 10,000 robots, 200 steps, in that mode).
"""

from __future__ import annotations

import json
import statistics
import sys
import time

import numpy as np

DT = 5e-4


def _kernel(sc, mode: str, repeat: int) -> tuple[list[float], float]:
    """Walls of ``System.run`` over the scenario's horizon after a warm call, and a checksum of the records."""
    model = sc.build()
    s = sc.simulation
    n, stride = round(s.t_end / s.dt), round(s.record_every / s.dt)
    x0 = np.ascontiguousarray(model.initial_state(*sc.sample_initial(0))[None])
    model.run(x0.copy(), 0, stride, s.dt, stride, True, mode)
    walls, out = [], None
    for _ in range(repeat):
        X = x0.copy()
        t = time.perf_counter()
        out = model.run(X, 0, n, s.dt, stride, True, mode)
        walls.append(time.perf_counter() - t)
    return walls, float(np.abs(out[0]).sum())


def main() -> None:
    import cftlab as cft
    from cftlab.scenarios import generate

    case, repeat = sys.argv[1], int(sys.argv[2])
    if case == "paper_run":
        sc = cft.load_scenario("paper", {"simulation.dt": DT, "simulation.integrator": "rk4",
                                         "simulation.stability_check": False})
        walls, chk = _kernel(sc, "serial", repeat)
    elif case in ("paper_sim", "panda_sim"):
        name = case.split("_")[0]
        cft.simulate(name, t_end=0.01, progress=False)
        walls = []
        for _ in range(repeat):
            t = time.perf_counter()
            r = cft.simulate(name, progress=False)
            walls.append(time.perf_counter() - t)
        chk = float(np.abs(r.ds["q"].values).sum())
    elif case in ("gen10k_robots", "gen10k_serial"):
        walls, chk = _kernel(generate(1000, 10, seed=0, t_end=200 * DT, dt=DT), case.split("_")[1], repeat)
    else:
        raise SystemExit(f"case {case!r}: expected paper_run, paper_sim, panda_sim, gen10k_robots or gen10k_serial")
    print(json.dumps({"case": case, "engine": cft.__file__, "min": min(walls), "median": statistics.median(walls),
                      "checksum": chk}))


if __name__ == "__main__":
    main()
