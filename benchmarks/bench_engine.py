"""Benchmark of the compiled cftlab engine against the plain-numpy reference loop, and of the issue's targets.

Every case runs in its own subprocess (``--case NAME``), so its peak resident memory
(``resource.getrusage(RUSAGE_SELF).ru_maxrss`` in the child) is its own; the child prints one JSON line and
the parent prints the tables: the machine load (``os.getloadavg``) before and after, one row per timed
quantity, the derived numbers (compiled/numpy ratio, cost exponent in N, batch scaling, slowdown under load)
and every target of the issue next to the measured value with "met" / "not met".

Cases (full mode; ``--short`` uses much shorter horizons and smaller batches):

1. ``paper``      the paper scenario at the paper's step (N = 10, 15 s, RK4, h = 5e-4; the packaged default is
                  rkc10 at 5e-4 since issue 10, 2.5x the evaluations): ``cft.simulate`` after a warm-up call in the
                  same process, and ``System.run`` alone over all 30000 steps;
2. ``numpy``      ``tests/reference/paper_loop.py`` (``ReferenceLoop``, RK4) on the paper scenario for 0.5 s;
3. ``gen-N``      generated networks ``generate(K, 10)`` for N = 100, 1000, 10000 (2000 / 1000 / 1000 steps: at
                  N = 10,000 the fixed cost of cft.simulate, about 0.3 s of building and TOML, stays a small part
                  of the rate);
4. ``batch256``   ``simulate_batch`` of 256 paper samples over 15 s: rate, peak RSS, RSS per sample and the
                  per-sample time against one sample;
5. ``batch2``     2 samples against 1 sample (both cores used from B = 2);
6. ``batch2-loaded``  the same with the other core busy (a ``while True: pass`` subprocess, killed after);
6b. ``robots-loaded``  ``System.run`` of the N = 10,000 network in robots mode and serially with the other core busy;
7. ``compile``    the first ``cft.simulate("paper", t_end=0.01)`` of a process with an empty
                  ``CFTLAB_CACHE_DIR`` (cold compile), then a second process with the same directory (cache hit);
8. ``cli``        ``cftlab run paper --out TMP --no-progress --dt 5e-4`` (RK4) warm, after a run filling the cache, and
                  ``python -X importtime -c "import cftlab.cli"``.

Timed quantities are repeated (full: 3 times, the 0.3-s paper case 7 times, short: once; ``--repeat`` sets the
count, at least the paper case's); the tables quote the
minimum and the median, and rates (robot-steps/s = steps x robots x samples / wall) are computed from the
minimum. Target verdicts use the median (the minimum is shown beside it).

    python benchmarks/bench_engine.py                    # full mode (several minutes; run by hand)
    python benchmarks/bench_engine.py --short --json r.json   # < 1 min, run by tests/test_benchmarks.py
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DT = 5e-4
PAPER_N = 10

CONFIG = {
    "full": {"paper_t": 15.0, "numpy_t": 0.5, "gen_steps": {100: 2000, 1000: 1000, 10000: 1000},
             "batch": 256, "batch_t": 15.0, "b2_t": 15.0, "loaded_steps": 200, "cli_t_end": None, "repeat": 3,
             "paper_repeat": 7},
    "short": {"paper_t": 0.5, "numpy_t": 0.05, "gen_steps": {100: 200, 1000: 100, 10000: 20},
              "batch": 16, "batch_t": 0.5, "b2_t": 0.5, "loaded_steps": 20, "cli_t_end": 0.5, "repeat": 1,
              "paper_repeat": 1},
}
ROBOTS_PER_CLUSTER = 10
CASES = ("paper", "numpy", "gen-100", "gen-1000", "gen-10000", "batch", "batch2", "batch2-loaded", "robots-loaded",
         "compile", "cli")

TARGETS = {
    "paper_s": 0.3,            # paper run integrates in <= 0.3 s
    "n10000_rate": 1.5e6,      # N = 10,000: >= 1.5 M robot-steps/s
    "batch_rate": 1.8e6,       # batch of 256: >= 1.8 M robot-steps/s
    "cli_s": 2.0,              # cftlab run paper <= 2 s warm
    "batch_mb_per_sample": 4.0,  # <= 4 MB per paper sample
    "compile_s": 60.0,         # cold compile <= 60 s
}


# ============================================================================================ child side
def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: KiB


def _children_peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024


def _repeat(fn, repeat: int) -> list[float]:
    walls = []
    for _ in range(repeat):
        gc.collect()
        t0 = time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t0)
        del out
    gc.collect()
    return walls


def _row(label: str, walls: list[float], n: int | None = None, batch: int | None = None,
         steps: int | None = None) -> dict:
    """One timed quantity: min / median of the walls and, with a size, robot-steps/s from the minimum."""
    r: dict = {"label": label, "min_s": min(walls), "median_s": statistics.median(walls), "walls_s": walls}
    if n is not None and steps is not None:
        b = batch or 1
        r.update(N=n, B=b, steps=steps, robot_steps_per_s=steps * n * b / min(walls),
                 robot_steps_per_s_median=steps * n * b / statistics.median(walls))
    return r


def _paper(t_end: float):
    import cftlab as cft

    # issue 8's targets are RK4 at the paper's step h = 5e-4 (the packaged default is now rkc10, README "Numerical
    # trust"); the stability check is off so that its Arnoldi iterations are not timed
    return cft.load_scenario("paper", {"simulation.t_end": t_end, "simulation.dt": 5e-4, "simulation.integrator": "rk4",
                                       "simulation.stability_check": False})


def _kernel_row(sc, label: str, repeat: int, mode: str = "serial") -> dict:
    """``System.run`` alone in ``mode`` over the scenario's whole horizon, after a warm call."""
    import numpy as np

    model = sc.build()
    s = sc.simulation
    n, stride = round(s.t_end / s.dt), round(s.record_every / s.dt)
    x0 = np.ascontiguousarray(model.initial_state(*sc.sample_initial(0))[None])
    model.run(x0.copy(), 0, stride, s.dt, stride, True, mode)                # warm (kernel load, first call)

    def once():
        X = x0.copy()
        return model.run(X, 0, n, s.dt, stride, True, mode)
    return _row(label, _repeat(once, repeat), model.layout.n_robots, 1, n)


def case_paper(cfg: dict, repeat: int) -> dict:
    import cftlab as cft

    T = cfg["paper_t"]
    repeat = max(repeat, cfg["paper_repeat"])   # a 0.3-s case on a noisy host: more samples for its median
    sc = _paper(T)
    t0 = time.perf_counter()
    cft.simulate(sc, seed=0, t_end=0.01, progress=False)                   # warm-up (compile or cache load)
    warm = time.perf_counter() - t0
    steps = round(T / DT)
    rows = [_row(f"cft.simulate paper {T:g} s", _repeat(lambda: cft.simulate(sc, seed=0, progress=False), repeat),
                 PAPER_N, 1, steps),
            _kernel_row(sc, f"System.run alone serial, {steps} steps", repeat)]
    return {"rows": rows, "warmup_s": warm, "peak_rss_mb": _peak_mb()}


def case_numpy(cfg: dict, repeat: int) -> dict:
    import tomllib
    from importlib import resources

    sys.path.insert(0, str(REPO))
    from tests.reference.paper_loop import ReferenceLoop

    data = tomllib.loads((resources.files("cftlab") / "scenarios" / "paper.toml").read_text())
    ref = ReferenceLoop(data)
    T = cfg["numpy_t"]
    st = ref.initial(0)
    ref.integrate(st, DT, DT)                                                 # warm-up: one step
    walls = _repeat(lambda: ref.integrate(st, T, DT, "rk4"), repeat)
    return {"rows": [_row(f"ReferenceLoop RK4 paper {T:g} s", walls, ref.N, 1, round(T / DT))],
            "peak_rss_mb": _peak_mb()}


def case_gen(cfg: dict, repeat: int, N: int) -> dict:
    import cftlab as cft
    from cftlab.scenarios import generate

    steps = cfg["gen_steps"][N]
    K = N // ROBOTS_PER_CLUSTER
    t0 = time.perf_counter()
    sc = generate(K, ROBOTS_PER_CLUSTER, seed=0, t_end=steps * DT, dt=DT)
    gen_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    cft.simulate(sc, seed=0, t_end=0.01, progress=False)                   # warm-up
    warm = time.perf_counter() - t0
    auto = sc.build().choose_mode(1)                                        # the mode cft.simulate picks
    name = f"{K}x{ROBOTS_PER_CLUSTER}"
    rows = [_row(f"cft.simulate {name} (mode {auto})", _repeat(lambda: cft.simulate(sc, seed=0, progress=False),
                                                                 repeat), N, 1, steps),
            _kernel_row(sc, f"System.run alone {name} serial", repeat)]
    if auto != "serial":
        rows.append(_kernel_row(sc, f"System.run alone {name} {auto}", repeat, auto))
    return {"rows": rows, "N": N, "generate_s": gen_s, "warmup_s": warm, "peak_rss_mb": _peak_mb()}


def case_batch(cfg: dict, repeat: int) -> dict:
    import cftlab as cft

    B, T = cfg["batch"], cfg["batch_t"]
    sc = _paper(T)
    steps = round(T / DT)
    cft.simulate_batch(sc, [0, 1], t_end=0.01, progress=False)             # warm-up (threaded path)
    one = _row("1 sample (same process)", _repeat(lambda: cft.simulate_batch(sc, [0], progress=False), repeat),
               PAPER_N, 1, steps)
    gc.collect()
    before = _peak_mb()
    seeds = list(range(B))
    walls = _repeat(lambda: cft.simulate_batch(sc, seeds, progress=False), repeat)
    peak = _peak_mb()
    row = _row(f"simulate_batch {B} x paper {T:g} s", walls, PAPER_N, B, steps)
    return {"rows": [row, one], "B": B, "peak_rss_mb": peak, "rss_before_batch_mb": before,
            "mb_per_sample": peak / B, "mb_per_sample_incremental": max(peak - before, 1e-9) / B,
            "per_sample_ratio": (row["min_s"] / B) / one["min_s"],
            "per_sample_ratio_median": (row["median_s"] / B) / one["median_s"]}


def _b1_b2(sc, steps: int, repeat: int, tag: str) -> list[dict]:
    import cftlab as cft

    r1 = _row(f"1 sample{tag}", _repeat(lambda: cft.simulate_batch(sc, [0], progress=False), repeat), PAPER_N, 1, steps)
    r2 = _row(f"2 samples{tag}", _repeat(lambda: cft.simulate_batch(sc, [0, 1], progress=False), repeat),
              PAPER_N, 2, steps)
    return [r1, r2]


def case_batch2(cfg: dict, repeat: int) -> dict:
    import cftlab as cft

    T = cfg["b2_t"]
    sc = _paper(T)
    cft.simulate_batch(sc, [0, 1], t_end=0.01, progress=False)
    r1, r2 = _b1_b2(sc, round(T / DT), repeat, "")
    return {"rows": [r1, r2], "speedup_b2_vs_b1": r2["robot_steps_per_s"] / r1["robot_steps_per_s"],
            "peak_rss_mb": _peak_mb()}


def case_batch2_loaded(cfg: dict, repeat: int) -> dict:
    import cftlab as cft

    T = cfg["b2_t"]
    sc = _paper(T)
    steps = round(T / DT)
    cft.simulate_batch(sc, [0, 1], t_end=0.01, progress=False)
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.5)                                                      # let the busy loop get scheduled
        r1, r2 = _b1_b2(sc, steps, repeat, ", other core busy")
        r2s = _row("2 samples serial mode, other core busy",
                   _repeat(lambda: cft.simulate_batch(sc, [0, 1], progress=False, mode="serial"), repeat),
                   PAPER_N, 2, steps)
        load = os.getloadavg()[0]
    finally:
        busy.kill()
        busy.wait()
    return {"rows": [r1, r2, r2s], "loadavg_1min_during": max(load, 1e-9), "peak_rss_mb": _peak_mb()}


def case_robots_loaded(cfg: dict, repeat: int) -> dict:
    """N = 10,000: robots mode against serial, both with the other core busy (each thread's share follows its
    measured speed, so robots mode should degrade to about the serial time, not below it)."""
    from cftlab.scenarios import generate

    steps = cfg["loaded_steps"]
    sc = generate(10000 // ROBOTS_PER_CLUSTER, ROBOTS_PER_CLUSTER, seed=0, t_end=steps * DT, dt=DT)
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.5)
        rows = [_kernel_row(sc, "System.run 1000x10 robots, other core busy", repeat, "robots"),
                _kernel_row(sc, "System.run 1000x10 serial, other core busy", repeat, "serial")]
        load = os.getloadavg()[0]
    finally:
        busy.kill()
        busy.wait()
    return {"rows": rows, "loadavg_1min_during": max(load, 1e-9), "peak_rss_mb": _peak_mb()}


_FIRST_RUN = """\
import json, resource, time
t0 = time.perf_counter()
import cftlab as cft
cft.simulate("paper", seed=0, t_end=0.01, progress=False)
t1 = time.perf_counter()
print(json.dumps({"first_simulate_s": t1 - t0,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def case_compile(cfg: dict, repeat: int) -> dict:
    cold, hit, files, rss = [], [], [], []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix="cftlab-cold-") as tmp:
            env = {**os.environ, "CFTLAB_CACHE_DIR": tmp}
            for dest in (cold, hit):
                t0 = time.perf_counter()
                out = subprocess.run([sys.executable, "-c", _FIRST_RUN], env=env, check=True, capture_output=True,
                                     text=True)
                proc = time.perf_counter() - t0
                r = json.loads(out.stdout.strip().splitlines()[-1])
                dest.append((r["first_simulate_s"], proc))
                rss.append(r["peak_rss_mb"])
            files.append(sum(1 for p in Path(tmp).rglob("*") if p.is_file()))
    rows = [_row("first simulate, empty cache (cold compile)", [c[0] for c in cold]),
            _row("  whole process, empty cache", [c[1] for c in cold]),
            _row("first simulate, cache hit", [h[0] for h in hit]),
            _row("  whole process, cache hit", [h[1] for h in hit])]
    return {"rows": rows, "cache_files": min(files), "peak_rss_mb": max(rss)}


def _cftlab_exe() -> list[str]:
    exe = Path(sys.executable).parent / "cftlab"
    return [str(exe)] if exe.exists() else [sys.executable, "-c", "from cftlab.cli import main; main()"]


def _cache_listing() -> set[str]:
    root = os.environ.get("CFTLAB_CACHE_DIR") or str(
        Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "cftlab" / "kernels")
    p = Path(root)
    return {str(f) for f in p.rglob("*") if f.is_file()} if p.is_dir() else set()


def _import_total_s(stderr: str) -> tuple[float, float]:
    """(sum of the self times of every import, cumulative time of the top-level cftlab imports), seconds."""
    total = cft = 0.0
    for line in stderr.splitlines():
        if not line.startswith("import time:") or "[us]" in line:
            continue
        self_us, cum_us, name = line[len("import time:"):].split("|", 2)
        total += float(self_us)
        name = name[1:]                                   # nesting is shown by further leading spaces
        if name.startswith("cftlab"):
            cft += float(cum_us)
    return total / 1e6, cft / 1e6


def case_cli(cfg: dict, repeat: int) -> dict:
    """The whole command, warm: as packaged (rkc10 with its stability check: the issue's target is this
    command) and with the RK4 at 5e-4 s that the other targets use, alternating."""
    default = [*_cftlab_exe(), "run", "paper", "--no-progress"]
    rk4 = [*default, "--dt", "5e-4", "--set", "simulation.stability_check=false",
           "--set", 'simulation.integrator="rk4"']
    cmds = [default, rk4]
    if cfg["cli_t_end"] is not None:
        cmds = [[*c, "--t-end", str(cfg["cli_t_end"])] for c in cmds]
    walls: list[list[float]] = [[], []]
    with tempfile.TemporaryDirectory(prefix="cftlab-cli-") as tmp:
        for c in cmds:
            subprocess.run([*c, "--out", f"{tmp}/fill", "--force"], check=True, capture_output=True)   # fill the cache
        listing = _cache_listing()
        for j in range(repeat):
            for k, c in enumerate(cmds):
                t0 = time.perf_counter()
                subprocess.run([*c, "--out", f"{tmp}/run{k}-{j}"], check=True, capture_output=True)
                walls[k].append(time.perf_counter() - t0)
        recompiled = _cache_listing() - listing
    imp, imp_cft, imp_proc = [], [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-X", "importtime", "-c", "import cftlab.cli"], check=True,
                             capture_output=True, text=True)
        imp_proc.append(time.perf_counter() - t0)
        a, b = _import_total_s(out.stderr)
        imp.append(a)
        imp_cft.append(b)
    tail = f" --t-end {cfg['cli_t_end']:g}" if cfg["cli_t_end"] else ""
    rows = [_row("cftlab run paper --no-progress (warm; rkc10, stability check)" + tail, walls[0]),
            _row("  the same with RK4 at 5e-4 s, no stability check" + tail, walls[1]),
            _row("import cftlab.cli: -X importtime total", imp),
            _row("  of which cftlab.cli (top level, cumulative)", imp_cft),
            _row("  python -X importtime -c ... process", imp_proc)]
    note = (f"the kernel cache gained {len(recompiled)} file(s) during the timed runs (recompiled: "
            "cftlab's sources changed?)") if recompiled else "kernel cache unchanged during the timed runs"
    return {"rows": rows, "note": note, "peak_rss_mb": _children_peak_mb()}


def run_case(name: str, cfg: dict, repeat: int) -> dict:
    if name.startswith("gen-"):
        return case_gen(cfg, repeat, int(name[4:]))
    fn = {"paper": case_paper, "numpy": case_numpy, "batch": case_batch, "batch2": case_batch2,
          "batch2-loaded": case_batch2_loaded, "robots-loaded": case_robots_loaded, "compile": case_compile,
          "cli": case_cli}[name]
    return fn(cfg, repeat)


# ============================================================================================ parent side
def _fmt_rate(v: float | None) -> str:
    return "-" if v is None else f"{v / 1e6:.3f} M"


def _slope(xs: list[float], ys: list[float]) -> float:
    lx, ly = [math.log(x) for x in xs], [math.log(y) for y in ys]
    mx, my = statistics.fmean(lx), statistics.fmean(ly)
    return sum((a - mx) * (b - my) for a, b in zip(lx, ly, strict=True)) / sum((a - mx) ** 2 for a in lx)


def derive(cases: dict) -> dict:
    d: dict = {}
    p_sim, p_run = cases["paper"]["rows"]
    npy = cases["numpy"]["rows"][0]
    d["compiled_over_numpy"] = p_sim["robot_steps_per_s"] / npy["robot_steps_per_s"]
    d["compiled_kernel_over_numpy"] = p_run["robot_steps_per_s"] / npy["robot_steps_per_s"]
    gens = sorted((c for k, c in cases.items() if k.startswith("gen-")), key=lambda c: c["N"])
    Ns = [c["N"] for c in gens]
    d["cost_exponent_simulate"] = _slope(Ns, [c["rows"][0]["min_s"] / c["rows"][0]["steps"] for c in gens])
    d["cost_exponent_kernel"] = _slope(Ns, [c["rows"][1]["min_s"] / c["rows"][1]["steps"] for c in gens])
    b = cases["batch"]
    d["batch_rate"] = b["rows"][0]["robot_steps_per_s"]
    d["batch_per_sample_ratio"] = b["per_sample_ratio"]
    b2 = cases["batch2"]
    d["b2_speedup"] = b2["speedup_b2_vs_b1"]
    ld = cases["batch2-loaded"]
    d["b2_loaded_slowdown"] = ld["rows"][1]["min_s"] / b2["rows"][1]["min_s"]
    d["b2_loaded_slowdown_median"] = ld["rows"][1]["median_s"] / b2["rows"][1]["median_s"]
    d["b1_loaded_slowdown"] = ld["rows"][0]["min_s"] / b2["rows"][0]["min_s"]
    return d


def targets(cases: dict, short: bool) -> list[dict]:
    p_sim, p_run = cases["paper"]["rows"]
    g = cases["gen-10000"]["rows"][0]
    b = cases["batch"]
    cli, cli_rk4 = cases["cli"]["rows"][:2]
    cold = cases["compile"]["rows"][0]
    T = TARGETS
    out = [
        ("paper run integrates in <= 0.3 s", "<=", T["paper_s"], p_sim["median_s"], p_sim["min_s"],
         f"{p_sim['min_s']:.3f} / {p_sim['median_s']:.3f} s (System.run alone {p_run['min_s']:.3f} / "
         f"{p_run['median_s']:.3f} s)"),
        ("N = 10,000: >= 1.5 M robot-steps/s", ">=", T["n10000_rate"], g["robot_steps_per_s_median"],
         g["robot_steps_per_s"], f"{_fmt_rate(g['robot_steps_per_s'])} / {_fmt_rate(g['robot_steps_per_s_median'])}"
         " (System.run alone " + ", ".join(f"{r['label'].rsplit(' ', 1)[1]} {_fmt_rate(r['robot_steps_per_s'])}"
                                          for r in cases["gen-10000"]["rows"][1:]) + ")"),
        (f"batch of 256: >= 1.8 M robot-steps/s (B = {b['B']})", ">=", T["batch_rate"],
         b["rows"][0]["robot_steps_per_s_median"], b["rows"][0]["robot_steps_per_s"],
         f"{_fmt_rate(b['rows'][0]['robot_steps_per_s'])} / {_fmt_rate(b['rows'][0]['robot_steps_per_s_median'])}"),
        ("`cftlab run paper` <= 2 s warm", "<=", T["cli_s"], cli["median_s"], cli["min_s"],
         f"{cli['min_s']:.2f} / {cli['median_s']:.2f} s (with RK4 at 5e-4: {cli_rk4['min_s']:.2f} / "
         f"{cli_rk4['median_s']:.2f} s)"),
        ("batch memory <= 4 MB per paper sample", "<=", T["batch_mb_per_sample"], b["mb_per_sample"],
         b["mb_per_sample"], f"{b['mb_per_sample']:.2f} MB (peak RSS / B; above the pre-batch peak: "
         f"{b['mb_per_sample_incremental']:.2f} MB)"),
        ("cold compile <= 60 s", "<=", T["compile_s"], cold["median_s"], cold["min_s"],
         f"{cold['min_s']:.1f} / {cold['median_s']:.1f} s"),
    ]
    rows = []
    for name, op, target, med, mn, text in out:
        ok = med <= target if op == "<=" else med >= target
        ok_min = mn <= target if op == "<=" else mn >= target
        verdict = "met" if ok else ("not met (the minimum meets it)" if ok_min else "not met")
        if name.startswith("batch memory") and not ok and b["mb_per_sample_incremental"] <= target:
            verdict = "not met on peak RSS / B (met on the increment above the pre-batch peak)"
        if short:
            verdict += " [short mode: indicative only]"
        rows.append({"target": name, "measured": text, "verdict": verdict, "met": ok})
    return rows


def _cpu_snapshot() -> tuple[float, float, float] | None:
    """(wall, busy CPU seconds of the whole machine from /proc/stat, CPU seconds of our waited-for children)."""
    try:
        with open("/proc/stat") as f:
            vals = [int(v) for v in f.readline().split()[1:9]]
    except (OSError, ValueError):
        return None
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    busy = (sum(vals) - vals[3] - vals[4]) / os.sysconf("SC_CLK_TCK")          # minus idle and iowait
    return time.perf_counter(), busy, ru.ru_utime + ru.ru_stime


def _foreign_cores(a, b) -> float | None:
    """Mean number of cores used by processes other than this benchmark between two snapshots."""
    if a is None or b is None or b[0] <= a[0]:
        return None
    return max(0.0, (b[1] - a[1]) - (b[2] - a[2])) / (b[0] - a[0])


def print_report(res: dict) -> None:
    cases, d = res["cases"], res["derived"]
    hdr = (f"{'case':<14} {'timed quantity':<50} {'N':>6} {'B':>4} {'steps':>6} {'min s':>9} {'median s':>9} "
           f"{'robot-steps/s':>14} {'peak MB':>8} {'other cores':>11}")
    print(hdr)
    print("-" * len(hdr))
    for name, c in cases.items():
        for j, r in enumerate(c["rows"]):
            peak = f"{c['peak_rss_mb']:.0f}" if j == 0 else ""
            fo = res["foreign_cores"].get(name)
            other = ("-" if fo is None else f"{fo:.2f}") if j == 0 else ""
            print(f"{name if j == 0 else '':<14} {r['label']:<50} {r.get('N', '-'):>6} {r.get('B', '-'):>4} "
                  f"{r.get('steps', '-'):>6} {r['min_s']:>9.4f} {r['median_s']:>9.4f} "
                  f"{_fmt_rate(r.get('robot_steps_per_s')):>14} {peak:>8} {other:>11}")
    print()
    print("other cores: mean CPU use of processes outside this benchmark during the case (from /proc/stat)")
    busy = {k: v for k, v in res["foreign_cores"].items() if v is not None and v > 0.25}
    if busy:
        print(f"WARNING: other processes used {max(busy.values()):.2f} core(s) at most during "
              f"{', '.join(busy)} (of {res['cores']} usable): those timings are inflated, and the cases that "
              "use both cores (batch, batch2, batch2-loaded) do not show the engine's scaling.")
    print(f"robot-steps/s from the minimum wall; min and median over {res['repeat']} repeat(s) (the paper case: "
          f"{max(res['repeat'], CONFIG[res['mode']]['paper_repeat'])})")
    p = cases["paper"]
    print(f"paper: warm-up simulate (kernel compile or cache load) {p['warmup_s']:.2f} s")
    print(f"compiled / numpy reference (robot-steps/s, paper): cft.simulate {d['compiled_over_numpy']:.1f}x, "
          f"System.run alone {d['compiled_kernel_over_numpy']:.1f}x")
    gens = sorted((c for k, c in cases.items() if k.startswith("gen-")), key=lambda c: c["N"])
    print(f"cost exponent in N (log time-per-step vs log N, N = {gens[0]['N']}..{gens[-1]['N']}): "
          f"cft.simulate {d['cost_exponent_simulate']:.2f} (modes: "
          f"{', '.join(c['rows'][0]['label'].rsplit('mode ', 1)[1].rstrip(')') for c in gens)}), "
          f"System.run alone serial {d['cost_exponent_kernel']:.2f}")
    for c in gens:
        if len(c["rows"]) > 2:
            r1, r2 = c["rows"][1], c["rows"][2]
            print(f"N = {c['N']}: System.run {r2['label'].rsplit(' ', 1)[1]} mode is "
                  f"{r1['min_s'] / r2['min_s']:.2f}x as fast as serial (min), {r1['median_s'] / r2['median_s']:.2f}x "
                  "(median)")
    b = cases["batch"]
    print(f"batch of {b['B']}: {_fmt_rate(d['batch_rate'])} robot-steps/s, peak RSS {b['peak_rss_mb']:.0f} MB "
          f"= {b['mb_per_sample']:.2f} MB/sample ({b['mb_per_sample_incremental']:.2f} MB/sample above the "
          f"pre-batch peak of {b['rss_before_batch_mb']:.0f} MB); per-sample time / 1-sample time "
          f"{b['per_sample_ratio']:.3f} (min), {b['per_sample_ratio_median']:.3f} (median)")
    print(f"batch of 2 vs 1 sample: {d['b2_speedup']:.2f}x the robot-steps/s (2.0 = both cores fully used)")
    ld = cases["batch2-loaded"]
    print(f"other core busy: batch of 2 slowed down {d['b2_loaded_slowdown']:.2f}x (min), "
          f"{d['b2_loaded_slowdown_median']:.2f}x (median); 1 sample {d['b1_loaded_slowdown']:.2f}x; "
          f"serial mode B = 2 {ld['rows'][2]['min_s']:.3f} s vs threaded {ld['rows'][1]['min_s']:.3f} s "
          f"(1-min load during: {ld['loadavg_1min_during']:.2f})")
    rl = cases["robots-loaded"]["rows"]
    print(f"other core busy: N = 10000 robots mode {rl[0]['min_s']:.3f} s vs serial {rl[1]['min_s']:.3f} s (min; "
          f"{rl[0]['steps']} steps)")
    co = cases["compile"]
    print(f"cold compile: {co['rows'][0]['min_s']:.1f} s (min) / {co['rows'][0]['median_s']:.1f} s (median); cache "
          f"hit {co['rows'][2]['min_s']:.2f} / {co['rows'][2]['median_s']:.2f} s; {co['cache_files']} cache files")
    print(f"cli: {cases['cli']['note']}")
    print()
    w = max(len(t["target"]) for t in res["targets"])
    print(f"{'target (issue)':<{w}}  {'measured (min / median)':<70} verdict (on the median)")
    print("-" * (w + 95))
    for t in res["targets"]:
        print(f"{t['target']:<{w}}  {t['measured']:<70} {t['verdict']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--short", action="store_true", help="short horizons and small batches (< 60 s; run by tests)")
    ap.add_argument("--repeat", type=int, default=None, help="repeats of every timed quantity (full 3, short 1)")
    ap.add_argument("--json", type=Path, help="also write the numbers here")
    ap.add_argument("--case", choices=CASES, help=argparse.SUPPRESS)
    args = ap.parse_args()
    mode = "short" if args.short else "full"
    cfg = CONFIG[mode]
    repeat = args.repeat or cfg["repeat"]
    if args.case:
        print(json.dumps(run_case(args.case, cfg, repeat)))
        return

    t_start = time.perf_counter()
    load_before = os.getloadavg()
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    print(f"bench_engine.py, {mode} mode, {repeat} repeat(s); python {platform.python_version()}, {cores} usable "
          f"core(s), CFTLAB_THREADS = {os.environ.get('CFTLAB_THREADS', '(unset)')}")
    print(f"load average before (1/5/15 min): {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f}")
    sys.stdout.flush()
    cases, foreign = {}, {}
    for name in CASES:
        cmd = [sys.executable, __file__, "--case", name, "--repeat", str(repeat)] + (["--short"] if args.short else [])
        t0 = time.perf_counter()
        snap = _cpu_snapshot()
        out = subprocess.run(cmd, capture_output=True, text=True)
        foreign[name] = _foreign_cores(snap, _cpu_snapshot())
        if out.returncode != 0:
            sys.stderr.write(out.stderr)
            raise SystemExit(f"case {name} failed (exit {out.returncode})")
        cases[name] = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"  case {name:<14} done in {time.perf_counter() - t0:6.1f} s", file=sys.stderr, flush=True)
    load_after = os.getloadavg()
    res = {"mode": mode, "repeat": repeat, "cores": cores, "load_before": list(load_before),
           "load_after": list(load_after), "cases": cases, "foreign_cores": foreign}
    res["derived"] = derive(cases)
    res["targets"] = targets(cases, args.short)
    res["total_s"] = time.perf_counter() - t_start
    print()
    print_report(res)
    print()
    print(f"load average after (1/5/15 min): {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f}; "
          f"total {res['total_s']:.0f} s")
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
