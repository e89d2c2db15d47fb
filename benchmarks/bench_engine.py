"""Benchmark of the simulation engines: the numpy path against the compiled (numba) path.

Every case runs in its own subprocess (so that its peak resident memory is its own) and prints one
JSON line; the parent prints a table with wall time, steps/s, robot-steps/s, peak memory and the
speed-up against the numpy path measured in the same invocation, and the cost exponent in N.

    python benchmarks/bench_engine.py            # full mode (minutes; run by hand)
    python benchmarks/bench_engine.py --short    # small sizes, for CI (keeps this script from rotting)

Medians over ``--repeat`` runs are quoted (compile time is measured separately, once per process).
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FULL = [
    # name, kind (paper | gen), size, backend, t_end, batch, stream
    ("paper-numpy", "paper", 10, "numpy", 15.0, 1, False),
    ("paper-numba", "paper", 10, "numba", 15.0, 1, False),
    ("N100-numpy", "gen", 100, "numpy", 1.0, 1, False),
    ("N100-numba", "gen", 100, "numba", 5.0, 1, False),
    ("N1000-numpy", "gen", 1000, "numpy", 0.1, 1, False),
    ("N1000-numba", "gen", 1000, "numba", 1.0, 1, False),
    ("N10000-numpy", "gen", 10000, "numpy", 0.01, 1, False),
    ("N10000-numba", "gen", 10000, "numba", 0.2, 1, False),
    ("N10000-numba-2s-stream", "gen", 10000, "numba", 2.0, 1, True),
    ("batch256-numba", "paper", 10, "numba", 15.0, 256, False),
]
SHORT = [
    ("paper-numpy", "paper", 10, "numpy", 0.05, 1, False),
    ("paper-numba", "paper", 10, "numba", 0.5, 1, False),
    ("N100-numpy", "gen", 100, "numpy", 0.01, 1, False),
    ("N100-numba", "gen", 100, "numba", 0.1, 1, False),
    ("N1000-numba", "gen", 1000, "numba", 0.01, 1, False),
    ("batch8-numba", "paper", 10, "numba", 0.5, 8, False),
]


def scenario_for(kind: str, size: int, t_end: float):
    import cftlab as cft
    from cftlab.scenarios import generate

    if kind == "paper":
        sc = cft.load_scenario("paper")
    else:
        k = max(1, size // 100) if size >= 100 else 1
        sc = generate(k, size // k, seed=0)
    rec = 0.01 if t_end >= 0.02 else 0.0005
    return sc.with_overrides({"simulation.t_end": t_end, "simulation.record_every": rec})


def run_case(name: str, kind: str, size: int, backend: str, t_end: float, batch: int, stream: bool,
             repeat: int) -> dict:
    import cftlab as cft

    sc = scenario_for(kind, size, t_end)
    compile_s = None
    if backend == "numba":
        t0 = time.perf_counter()
        cft.simulate_batch(sc.with_overrides({"simulation.t_end": 0.001, "simulation.record_every": 0.0005}),
                           list(range(batch)), backend="numba", progress=False)
        compile_s = time.perf_counter() - t0
    walls = []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            if stream:
                res = [cft.simulate(sc, 0, backend=backend, progress=False, stream_to=Path(tmp) / "r.nc")]
            else:
                res = cft.simulate_batch(sc, list(range(batch)), backend=backend, progress=False)
            walls.append(time.perf_counter() - t0)
            sim = [float(r.ds.attrs["wall_time_s"]) for r in res][0]
    steps = round(t_end / sc.simulation.dt)
    wall = statistics.median(walls)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"name": name, "kind": kind, "N": size, "backend": backend, "t_end": t_end, "batch": batch,
            "stream": stream, "steps": steps, "wall_s": wall, "sim_s": sim, "compile_s": compile_s,
            "steps_per_s": steps / wall, "robot_steps_per_s": steps * size * batch / wall, "peak_rss_mb": peak_mb,
            "repeat": repeat}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--short", action="store_true", help="small sizes (CI)")
    ap.add_argument("--repeat", type=int, default=None, help="runs per case (median quoted)")
    ap.add_argument("--case", help=argparse.SUPPRESS)
    ap.add_argument("--json", type=Path, help="also write the results here")
    args = ap.parse_args()
    cases = SHORT if args.short else FULL
    repeat = args.repeat or (1 if not args.short else 1)
    if args.case:
        c = next(c for c in cases if c[0] == args.case)
        print(json.dumps(run_case(*c, repeat=repeat)))
        return
    import importlib.util

    has_numba = importlib.util.find_spec("numba") is not None
    results = []
    for c in cases:
        if c[3] == "numba" and not has_numba:
            print(f"skipping {c[0]}: numba is not installed", file=sys.stderr)
            continue
        cmd = [sys.executable, __file__, "--case", c[0], "--repeat", str(repeat)] + (["--short"] if args.short else [])
        out = subprocess.run(cmd, check=True, capture_output=True, text=True)
        results.append(json.loads(out.stdout.strip().splitlines()[-1]))
        r = results[-1]
        print(f"  {r['name']:<24} wall {r['wall_s']:8.3f} s", file=sys.stderr)
    # speed-ups against the numpy path of the same size (per step and per sample)
    base = {(r["kind"], r["N"]): r for r in results if r["backend"] == "numpy"}
    for r in results:
        b = base.get((r["kind"], r["N"]))
        r["speedup_vs_numpy"] = (r["robot_steps_per_s"] / b["robot_steps_per_s"]) if b else None
    hdr = (f"{'case':<24} {'N':>6} {'B':>4} {'steps':>7} {'wall s':>9} {'steps/s':>10} {'robot-steps/s':>14} "
           f"{'peak MB':>8} {'compile s':>9} {'x numpy':>8}")
    print(hdr)
    print("-" * len(hdr))
    for r in results:
        sp = f"{r['speedup_vs_numpy']:.1f}" if r["speedup_vs_numpy"] else "-"
        cs = f"{r['compile_s']:.1f}" if r["compile_s"] is not None else "-"
        print(f"{r['name']:<24} {r['N']:>6} {r['batch']:>4} {r['steps']:>7} {r['wall_s']:>9.3f} "
              f"{r['steps_per_s']:>10.1f} {r['robot_steps_per_s']:>14.3g} {r['peak_rss_mb']:>8.0f} {cs:>9} {sp:>8}")
    gen = sorted((r for r in results if r["kind"] == "gen" and r["backend"] == "numba" and not r["stream"]),
                 key=lambda r: r["N"])
    if len(gen) >= 2:
        x = [math.log(r["N"]) for r in gen]
        y = [math.log(r["wall_s"] / r["steps"]) for r in gen]
        mx, my = sum(x) / len(x), sum(y) / len(y)
        slope = sum((a - mx) * (b - my) for a, b in zip(x, y)) / sum((a - mx) ** 2 for a in x)
        print(f"cost exponent in N (numba, time per step, N = {gen[0]['N']}..{gen[-1]['N']}): {slope:.2f}")
    pn = next((r for r in results if r["name"] == "paper-numpy"), None)
    for r in results:
        if r["kind"] == "paper" and r["batch"] > 1 and pn:
            per = r["wall_s"] / r["batch"] / (r["steps"])
            per_np = pn["wall_s"] / pn["steps"]
            print(f"{r['name']}: {per_np / per:.1f}x faster per sample-step than separate numpy runs")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
