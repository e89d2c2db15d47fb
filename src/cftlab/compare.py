"""Controller comparison over seeds: the measured version of the paper's Table 3 (and Fig. 11).

Each controller runs on the same scenario, the same seeds (so the same initial states) and the same
observer; only ``controller.kind`` changes. Metrics are :func:`cftlab.metrics.comparison_metrics`.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError

__all__ = ["METRICS", "compare", "parse_seeds", "plot_compare", "write_compare"]

METRICS = [
    ("tracking_time", "entry into ±0.1", "s"),
    ("final_error", "final max |e|", "rad"),
    ("rms_error_after", "RMS e after 5 s", "rad"),
    ("peak_torque", "peak |τ|", "N m"),
    ("control_energy", "∫‖τ‖² dt", "N² m² s"),
    ("chattering", "TV(τ)/s/robot after 5 s", "N m/s"),
    ("observer_time", "observer settled", "s"),
]


MAX_SEEDS = 100_000


def parse_seeds(text: str) -> list[int]:
    """``"0-9"`` -> 0..9, ``"1,4,7"`` -> [1, 4, 7], ``"0-2,8"`` -> [0, 1, 2, 8]."""
    seeds: list[int] = []
    count = 0
    ranges: list[tuple[int, int]] = []
    bad = ConfigError(f"--seeds = {text!r}: expected e.g. 0-9 or 1,4,7 (non-negative integers)")
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part[1:]:
                a, b = (int(x) for x in part.split("-", 1))
            elif part:
                a = b = int(part)
            else:
                continue
        except ValueError:
            raise bad from None
        if b < a or a < 0:
            raise bad
        ranges.append((a, b))
        count += b - a + 1
    if count > MAX_SEEDS:   # counted before any list is made (0-99999999999 would not fit in memory)
        raise ConfigError(f"--seeds = {text!r}: {count:,} seeds; expected at most {MAX_SEEDS:,} (each one is a "
                          "simulation)")
    for a, b in ranges:
        seeds.extend(range(a, b + 1))
    if not seeds or min(seeds) < 0:
        raise ConfigError(f"--seeds = {text!r}: expected at least one non-negative integer")
    if max(seeds) >= 2**63:
        raise ConfigError(f"--seeds = {text!r}: seed {max(seeds)} is not below 2**63 (the rule of simulation.seed)")
    return seeds


def compare(scenario: Any, controllers: Sequence[str], seeds: Sequence[int], record_every: float | None = 0.002,
            progress: bool = True, return_results: bool = False) -> dict[str, Any]:
    """Simulate every controller on every seed; returns per-seed rows and mean ± std per controller."""
    from .config import load_scenario
    from .metrics import comparison_metrics
    from .registry import CONTROLLERS as CONTROLLER_KINDS
    from .simulation import StepBar, simulate_batch_tolerant

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    for c in controllers:
        if c not in CONTROLLER_KINDS:
            raise ConfigError(f"--controllers: {c!r} is not one of {', '.join(CONTROLLER_KINDS)}")
    over = {"simulation.record_every": record_every} if record_every else {}
    rows: list[dict[str, Any]] = []
    results: dict[str, dict[int, Any]] = {}
    with StepBar("compare (controllers)", len(controllers), progress) as bar:
        for c in controllers:
            sc_c = sc.with_overrides({"controller.kind": c, **over})
            res = simulate_batch_tolerant(sc_c, seeds, progress=False)
            results[c] = res
            for s in seeds:
                r = res[int(s)]
                if isinstance(r, str):
                    rows.append({"controller": c, "seed": int(s), "status": "diverged", "error": r})
                else:
                    rows.append({"controller": c, "seed": int(s), "status": "ok", "error": "",
                                 **comparison_metrics(r.ds)})
            bar.advance()
    summary = {}
    for c in controllers:
        rc = [r for r in rows if r["controller"] == c and r["status"] == "ok"]
        agg: dict[str, Any] = {"n_ok": len(rc), "n_diverged": sum(r["controller"] == c and r["status"] != "ok"
                                                                  for r in rows)}
        for key, _, _ in METRICS:
            vals = [r[key] for r in rc if r.get(key) is not None]
            agg[f"{key}_mean"] = float(np.mean(vals)) if vals else None
            agg[f"{key}_std"] = float(np.std(vals)) if vals else None
            agg[f"{key}_n"] = len(vals)
        summary[c] = agg
    out = {"rows": rows, "summary": summary, "controllers": list(controllers), "seeds": [int(s) for s in seeds]}
    if return_results:
        out["results"] = results
    return out


def _fmt(m: float | None, s: float | None) -> str:
    if m is None:
        return "never"
    mag = max(abs(m), 1e-300)
    digits = 3 if 1e-2 <= mag < 1e4 else 2
    fmt = f".{digits}g"
    return f"{m:{fmt}} ± {s:{fmt}}" if s is not None else f"{m:{fmt}}"


def table_rows(comp: dict[str, Any]) -> list[list[str]]:
    rows = []
    for key, label, unit in METRICS:
        row = [f"{label} ({unit})"]
        for c in comp["controllers"]:
            a = comp["summary"][c]
            cell = _fmt(a[f"{key}_mean"], a[f"{key}_std"])
            if a[f"{key}_n"] < a["n_ok"]:
                cell += f" [{a['n_ok'] - a[f'{key}_n']} never]"
            row.append(cell)
        rows.append(row)
    rows.append(["diverged runs"] + [str(comp["summary"][c]["n_diverged"]) for c in comp["controllers"]])
    return rows


def plot_compare(comp: dict[str, Any]):
    """Bar chart (mean ± std over seeds) of every metric, one panel per metric; returns the figure."""
    from .plots import _plt, style

    plt = _plt()
    ctr = comp["controllers"]
    with style():
        fig, axes = plt.subplots(2, 4, figsize=(12, 5.6), constrained_layout=True)
        for ax, (key, label, unit) in zip(axes.flat, METRICS, strict=False):
            m = [comp["summary"][c][f"{key}_mean"] for c in ctr]
            s = [comp["summary"][c][f"{key}_std"] for c in ctr]
            x = np.arange(len(ctr))
            mm = [v if v is not None else math.nan for v in m]
            ss = [v if v is not None else 0.0 for v in s]
            ax.bar(x, mm, yerr=ss, color=[f"C{i}" for i in range(len(ctr))], capsize=3)
            ax.set_xticks(x, ctr, rotation=30, ha="right", fontsize=7)
            ax.set_title(label)
            ax.set_ylabel(unit)
            if all(v is not None and v > 0 for v in m) and max(mm) / max(min(mm), 1e-300) > 50:
                ax.set_yscale("log")
        axes.flat[-1].axis("off")
        axes.flat[-1].text(0, 0.5, f"mean ± std over seeds {comp['seeds'][0]}..{comp['seeds'][-1]}\n"
                                   f"({len(comp['seeds'])} seeds; every controller sees\nthe same initial states)",
                           fontsize=8)
        fig.suptitle("Controller comparison (measured Table 3)")
    return fig


def write_compare(comp: dict[str, Any], out: str | Path) -> list[Path]:
    """Write ``compare.csv`` (per seed), ``compare_summary.csv`` (mean, std) and ``compare.png``/``.pdf``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fields = ["controller", "seed", "status"] + [k for k, _, _ in METRICS] + ["error"]
    with (out / "compare.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, restval="")
        w.writeheader()
        for r in comp["rows"]:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in fields})
    with (out / "compare_summary.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["metric", "unit", *[f"{c} {s}" for c in comp["controllers"] for s in ("mean", "std")]])
        for key, _label, unit in METRICS:
            w.writerow([key, unit, *[comp["summary"][c][f"{key}_{s}"] for c in comp["controllers"]
                                     for s in ("mean", "std")]])
    fig = plot_compare(comp)
    paths = [out / "compare.csv", out / "compare_summary.csv"]
    for fmt in ("png", "pdf"):
        fig.savefig(out / f"compare.{fmt}")
        paths.append(out / f"compare.{fmt}")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return paths
