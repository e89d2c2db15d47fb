"""Fixed-time study: is the settling time bounded independently of the initial condition?

For magnitudes ``M = 10^k`` the initial tracking errors ``e_i(0)``, ``ė_i(0)`` and observer errors
``x~_i(0)``, ``v~_i(0)``, ``a~_i(0)`` of every robot are drawn with norm ``M`` in uniformly random
directions (``q_i(0) = r_i + x_{0,k}(0) + M u``, ``x_hat_i(0) = x_{0,k}(0) + M u'``, ...). Each sample's
observer settling time (max|x~|,|v~|,|a~| < ``observer_tol``) and tracking settling times (all
|e_i| within ±0.1 and ±0.01) are measured and compared with the bounds T_e, T_l, T_f (cftlab.bounds).
Diverged runs are reported, never dropped silently.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["fixed_time_study", "plot_study"]


def _unit(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    u = rng.normal(size=shape)
    return u / np.linalg.norm(u, axis=-1, keepdims=True)


def _initial(model, magnitude: float):
    gamma = model.leaders.gamma(0.0)[model.cluster_of]  # (N, 3, d)
    N, d = model.layout.n_robots, model.layout.dof

    def draw(seed: int):
        rng = np.random.default_rng(seed)
        q0 = model.offsets + gamma[:, 0] + magnitude * _unit(rng, (N, d))
        qd0 = gamma[:, 1] + magnitude * _unit(rng, (N, d))
        xi0 = gamma + magnitude * _unit(rng, (N, 3, d))
        return q0, qd0, xi0

    return draw


def _one_magnitude(scenario_toml: str, k: float, seeds: list[int], observer_tol: float) -> list[dict[str, Any]]:
    import tomllib

    from .config import Scenario
    from .metrics import observer_convergence_time, tracking_time
    from .simulation import simulate_batch_tolerant

    sc = Scenario.from_dict(tomllib.loads(scenario_toml), source="study")
    M = 10.0**k
    res = simulate_batch_tolerant(sc, seeds, progress=False, initial=_initial(sc.build(), M))
    rows = []
    for j, seed in enumerate(seeds):
        r = res[seed]
        row: dict[str, Any] = {"k": k, "magnitude": M, "sample": j, "seed": seed}
        if isinstance(r, str):
            row.update(status="diverged", error=r, observer_time=None, tracking_time_0_1=None,
                       tracking_time_0_01=None, final_max_abs_e=None)
        else:
            ds = r.ds
            row.update(status="ok", error="", observer_time=observer_convergence_time(ds, observer_tol),
                       tracking_time_0_1=tracking_time(ds, 0.1), tracking_time_0_01=tracking_time(ds, 0.01),
                       final_max_abs_e=float(np.abs(ds["e"].isel(time=-1)).max()))
        rows.append(row)
    return rows


def fixed_time_study(scenario: Any, ks: Sequence[float] = (-2, -1, 0, 1, 2, 3), samples: int = 20, seed: int = 0,
                     observer_tol: float = 1e-2, workers: int = 1, progress: bool = True) -> dict[str, Any]:
    """Run the study; returns ``{"rows": [...], "per_magnitude": [...], "bounds": {...}, "verdict": str}``."""
    from .bounds import paper_times
    from .config import load_scenario
    from .simulation import StepBar
    from .sweep import sample_seeds

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    toml_text = sc.to_toml()
    seeds_all = sample_seeds(seed, samples * len(ks))
    jobs = [(toml_text, float(k), seeds_all[i * samples:(i + 1) * samples], observer_tol) for i, k in enumerate(ks)]
    rows: list[dict[str, Any]] = []
    with StepBar("fixed-time study (magnitudes)", len(jobs), progress) as bar:
        if workers > 1 and len(jobs) > 1:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
                for part in pool.map(_one_magnitude, *zip(*jobs, strict=True)):
                    rows.extend(part)
                    bar.advance()
        else:
            for j in jobs:
                rows.extend(_one_magnitude(*j))
                bar.advance()
    bounds = paper_times(sc)
    per = []
    for k in ks:
        rk = [r for r in rows if r["k"] == float(k)]
        per.append({"k": float(k), "magnitude": 10.0**k, "n": len(rk),
                    "diverged": sum(r["status"] == "diverged" for r in rk),
                    **{f"{m}_{stat}": _stat(rk, m, stat) for m in ("observer_time", "tracking_time_0_1",
                                                                   "tracking_time_0_01") for stat in ("median", "max")},
                    "not_settled_0_1": sum(r["status"] == "ok" and r["tracking_time_0_1"] is None for r in rk)})
    verdict = _verdict(per, bounds, sc.simulation.t_end)
    return {"rows": rows, "per_magnitude": per, "bounds": bounds, "verdict": verdict,
            "t_end": sc.simulation.t_end, "observer_tol": observer_tol, "samples": samples, "seed": seed}


def _stat(rows: list[dict[str, Any]], key: str, stat: str) -> float | None:
    v = [r[key] for r in rows if r["status"] == "ok" and r[key] is not None]
    if not v:
        return None
    return float(np.median(v) if stat == "median" else np.max(v))


def _verdict(per: list[dict[str, Any]], bounds: dict[str, dict[str, float]], t_end: float) -> str:
    div = sum(p["diverged"] for p in per)
    uns = sum(p["not_settled_0_1"] for p in per)
    mx = [p["tracking_time_0_1_max"] for p in per]
    obs = [p["observer_time_max"] for p in per]
    parts = []
    fin = [m for m in mx if m is not None]
    if fin:
        parts.append("max tracking settling time (±0.1) per magnitude: "
                     + ", ".join(f"10^{p['k']:g}: {'-' if m is None else f'{m:.2f} s'}" for p, m in zip(per, mx,
                                                                                                     strict=True)))
    parts.append("max observer settling time per magnitude: "
                 + ", ".join(f"10^{p['k']:g}: {'-' if o is None else f'{o:.2f} s'}" for p, o in zip(per, obs,
                                                                                                  strict=True)))
    tf_p, tf_c = bounds["paper"]["T_f"], bounds["classical"]["T_f"]
    te = bounds["paper"]["T_e"]
    if div or uns:
        parts.append(f"{div} run(s) diverged and {uns} did not settle into ±0.1 within {t_end:g} s: the settling "
                     "time is NOT shown bounded over these magnitudes")
    else:
        grow = (fin[-1] / fin[0]) if fin and fin[0] else math.nan
        within = all(m <= tf_p for m in fin)
        parts.append(f"every run settled; the max settling time grows by a factor {grow:.2f} from the smallest "
                     f"to the largest magnitude; {'all' if within else 'not all'} within T_f = {tf_p:.2f} s "
                     f"(paper convention; classical {tf_c:.2f} s)")
    obs_ok = [o for o in obs if o is not None]
    if obs_ok:
        parts.append(f"observer: max {max(obs_ok):.2f} s vs T_e = {te:.3f} s "
                     f"({'within' if max(obs_ok) <= te else 'EXCEEDS'} the bound)")
    return "; ".join(parts)


def plot_study(study: dict[str, Any], out_png: str | Path | None = None):
    """Settling times against the initial magnitude with the T_e, T_l, T_f lines; returns the figure."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.8), constrained_layout=True)
    rows = [r for r in study["rows"] if r["status"] == "ok"]
    for key, label, mk in (("observer_time", "observer (|x̃|,|ṽ|,|ã| < tol)", "o"),
                           ("tracking_time_0_1", "tracking |e| < 0.1", "s"),
                           ("tracking_time_0_01", "tracking |e| < 0.01", "^")):
        x = [r["magnitude"] for r in rows if r[key] is not None]
        y = [r[key] for r in rows if r[key] is not None]
        ax.scatter(x, y, marker=mk, s=18, alpha=0.6, label=label)
    b = study["bounds"]
    x_text = 10 ** min(p["k"] for p in study["per_magnitude"])
    for val, lab, ls in ((b["paper"]["T_e"], "$T_e$", ":"), (b["paper"]["T_l"], "$T_l$ (paper)", "--"),
                         (b["paper"]["T_f"], "$T_f$ (paper)", "-"), (b["classical"]["T_f"], "$T_f$ (classical)", "-.")):
        ax.axhline(val, color="k", ls=ls, lw=1)
        ax.text(x_text, val, f" {lab}", va="bottom", fontsize=8)
    div = [r for r in study["rows"] if r["status"] == "diverged"]
    if div:
        ax.scatter([r["magnitude"] for r in div], [study["t_end"]] * len(div), marker="x", color="r",
                   label=f"diverged ({len(div)}, drawn at t_end)")
    ax.set_xscale("log")
    ax.set_xlabel("initial error magnitude $\\|e_i(0)\\|, \\|\\tilde\\xi_i(0)\\|$ (rad, rad/s)")
    ax.set_ylabel("settling time (s)")
    ax.set_title("Fixed-time study: settling time vs initial magnitude")
    ax.legend(fontsize=8, loc="upper left")
    if out_png is not None:
        fig.savefig(out_png, dpi=130)
    return fig


def write_study(study: dict[str, Any], out: str | Path) -> None:
    """Write ``study.csv``, ``study.json``, ``study.png`` and ``study.pdf`` into ``out``."""
    import csv

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with (out / "study.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(study["rows"][0]))
        w.writeheader()
        for r in study["rows"]:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})
    summary = {k: v for k, v in study.items() if k != "rows"}
    (out / "study.json").write_text(json.dumps(summary, indent=1) + "\n")
    fig = plot_study(study, out / "study.png")
    fig.savefig(out / "study.pdf")
