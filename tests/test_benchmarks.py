"""The benchmark scripts keep running: ``benchmarks/bench_engine.py --short`` and ``bench_urdf.py --short`` end to
end (regression checks of the scripts; the numbers themselves are in benchmarks/results/).

Slow tier (``-m slow``, run by ``.ci/run`` after the README's test command): each script compiles its kernels in
a fresh cache directory, minutes on a loaded 2-core machine. The time limit only catches a hang.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
HANG = 3600   # seconds: a hung script, not a slow machine

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_engine.py"
CASES = ("paper", "numpy", "gen-100", "gen-1000", "gen-10000", "batch", "batch2", "batch2-loaded", "robots-loaded",
         "compile", "cli")


def _numbers(obj, path="") -> list[tuple[str, float]]:
    """Every numeric leaf (booleans excluded) of a JSON value, with its path."""
    if isinstance(obj, bool):
        return []
    if isinstance(obj, int | float):
        return [(path, float(obj))]
    if isinstance(obj, dict):
        return [x for k, v in obj.items() for x in _numbers(v, f"{path}.{k}")]
    if isinstance(obj, list):
        return [x for j, v in enumerate(obj) for x in _numbers(v, f"{path}[{j}]")]
    return []


def test_bench_engine_short(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run([sys.executable, str(BENCH), "--short", "--json", str(out)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=HANG)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "target (issue)" in proc.stdout
    res = json.loads(out.read_text())
    assert res["mode"] == "short"
    assert set(res["cases"]) == set(CASES)
    for name in CASES:
        case = res["cases"][name]
        assert case["rows"], name
        nums = _numbers(case, name)
        assert nums, name
        bad = [(p, v) for p, v in nums if not (math.isfinite(v) and v > 0)]
        assert not bad, bad
        for row in case["rows"]:
            assert row["min_s"] <= row["median_s"]
    for k, v in res["derived"].items():
        assert math.isfinite(v) and v > 0, (k, v)
    assert res["derived"]["compiled_over_numpy"] > 5
    assert res["derived"]["compiled_kernel_over_numpy"] > 5
    assert len(res["targets"]) == 6
    assert all(t["verdict"].startswith(("met", "not met")) for t in res["targets"])


def test_bench_urdf_short(tmp_path):
    """``benchmarks/bench_urdf.py --short`` runs end to end and reports every ratio (regression check of the
    script; the numbers themselves are in README.md)."""
    out = tmp_path / "urdf.json"
    script = BENCH.parent / "bench_urdf.py"
    proc = subprocess.run([sys.executable, str(script), "--short", "--repeat", "1", "--json", str(out)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=HANG)
    assert proc.returncode == 0, proc.stderr[-4000:]
    res = json.loads(out.read_text())
    for name in ("panda", "ur5"):
        r = res["dynamics"][name]
        assert r["ratio_to_pinocchio"] > 0 and math.isfinite(r["ratio_to_pinocchio"])
        assert r["per_dof2_vs_two_link"] > 0
    assert [r["scenario"] for r in res["closed_loop"]] == ["panda", "ur5", "paper"]
    assert res["closed_loop"][0]["N"] == 10 and res["closed_loop"][0]["d"] == 7
    assert "ratio = cftlab / Pinocchio" in proc.stdout


def test_bench_compile_short(tmp_path):
    """``benchmarks/bench_compile.py --short`` runs end to end (regression check of the script, not of the
    numbers, which depend on the machine's load): every time and ratio it reports is finite and positive, every
    target has a verdict, and its plain-numba baseline kernel of the paper loop agrees with the numpy oracle
    ``ReferenceLoop`` within the tolerance the script states."""
    out = tmp_path / "compile.json"
    script = BENCH.parent / "bench_compile.py"
    proc = subprocess.run([sys.executable, str(script), "--short", "--json", str(out)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=HANG)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "target (issue 26, item 2)" in proc.stdout
    res = json.loads(out.read_text())
    assert res["repeat"] == 1
    assert set(res["quantities"]) == {"paper", "plugin", "panda", "warm", "baseline"}
    for name, q in res["quantities"].items():
        for kind in ("wall_s", "cpu_s"):
            for stat in ("min", "median"):
                v = q[kind][stat]
                assert math.isfinite(v) and v > 0, (name, kind, stat, v)
        for run in q["runs"]:
            nums = [(p, v) for p, v in _numbers(run, name) if not p.endswith("compile_time_s") or name != "warm"]
            bad = [(p, v) for p, v in nums if not (math.isfinite(v) and v > 0)]
            assert not bad, bad
    for name in ("paper", "plugin", "panda"):
        assert res["quantities"][name]["compile_time_s"]["min"] > 0
    assert res["quantities"]["plugin"]["runs"][0]["controller"] == "bench-smc"
    bad = [(p, v) for p, v in _numbers(res["ratios"], "ratios") if not (math.isfinite(v) and v > 0)]
    assert not bad, bad
    assert len(res["targets"]) == 7
    for t in res["targets"]:
        assert math.isfinite(t["wall"]) and t["wall"] > 0 and math.isfinite(t["cpu"]) and t["cpu"] > 0, t
    assert all(math.isfinite(v) and v >= 0 for v in res["load_before"] + res["load_after"])
    check = res["check"]
    assert check["agree"] is True
    assert 0 <= check["max_abs_diff_q_qd"] <= check["tolerance"] <= 1e-9
    assert check["max_abs_change_q_qd"] > 1e-3   # the horizon is long enough for the states to move
