"""Fixed-time study: is the settling time bounded independently of the initial condition?

For magnitudes ``M = 10^k`` and three families of initial conditions, every robot starts with errors of
norm ``M`` in uniformly random directions:

* ``observer``: only the observer is wrong (``x_hat_i(0) = x_{0,k}(0) + M u``, likewise v̂, â), the robots
  sit on their slots (``q_i(0) = r_i + x_{0,k}(0)``, ``q̇_i(0) = v_{0,k}(0)``);
* ``tracking``: only the tracking errors (``q_i(0) = r_i + x_{0,k}(0) + M u``, ``q̇_i(0) = v_{0,k}(0) + M u'``)
  with exact estimates (``x_hat_i(0) = x_{0,k}(0)``, ...);
* ``both``: both at once.

Each sample's observer settling time (max|x~|,|v~|,|a~| < ``observer_tol``) and tracking settling times
(all |e_i| within ±0.1 and ±0.01) are compared with the bounds T_e, T_l, T_f (cftlab.bounds). Runs use an
error-controlled integrator: by default the linearly implicit ros34pw2 at rtol 1e-4 (cftlab.engine.rosenbrock),
which the stiffness of magnitudes 10³-10⁴ needs (explicit bs3 at rtol 1e-6 is the other choice); the first
sample of every (family, magnitude) is run again at a 10x tighter tolerance, and the change of its settling
times is the step-size evidence. Diverged runs are reported, never dropped silently.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["FAMILIES", "fixed_time_study", "plot_study"]

FAMILIES = ("observer", "tracking", "both")


def _unit(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    u = rng.normal(size=shape)
    return u / np.linalg.norm(u, axis=-1, keepdims=True)


def _initial(model, magnitude: float, family: str = "both"):
    gamma = model.leaders.gamma(0.0)[model.cluster_of]  # (N, 3, d)
    N, d = model.layout.n_robots, model.layout.dof
    track = family in ("tracking", "both")
    obs = family in ("observer", "both")

    def draw(seed: int):
        rng = np.random.default_rng(seed)
        q0 = model.offsets + gamma[:, 0] + (magnitude * _unit(rng, (N, d)) if track else 0.0)
        qd0 = gamma[:, 1] + (magnitude * _unit(rng, (N, d)) if track else 0.0)
        xi0 = gamma + (magnitude * _unit(rng, (N, 3, d)) if obs else 0.0)
        return q0, qd0, xi0

    return draw


def _times(ds, observer_tol: float) -> dict[str, Any]:
    from .metrics import observer_convergence_time, tracking_time

    return {"observer_time": observer_convergence_time(ds, observer_tol),
            "tracking_time_0_1": tracking_time(ds, 0.1), "tracking_time_0_01": tracking_time(ds, 0.01),
            "final_max_abs_e": float(np.abs(ds["e"].isel(time=-1)).max())}


def _one_magnitude(scenario_toml: str, k: float, seeds: list[int], observer_tol: float, family: str = "both",
                   convergence: bool = False) -> list[dict[str, Any]]:
    import tomllib
    import warnings

    from .config import Scenario
    from .errors import CftlabError, StiffnessWarning
    from .simulation import simulate_batch_tolerant

    sc = Scenario.from_dict(tomllib.loads(scenario_toml), source="study")
    M = 10.0**k
    draw = _initial(sc.build(), M, family)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StiffnessWarning)   # counted in the rows instead
        res = simulate_batch_tolerant(sc, seeds, progress=False, initial=draw)
    rows = []
    for j, seed in enumerate(seeds):
        r = res[seed]
        row: dict[str, Any] = {"family": family, "k": k, "magnitude": M, "sample": j, "seed": seed}
        if isinstance(r, str):
            row.update(status="diverged", error=r, observer_time=None, tracking_time_0_1=None,
                       tracking_time_0_01=None, final_max_abs_e=None)
        else:
            row.update(status="ok", error="", **_times(r.ds, observer_tol),
                       steps_accepted=r.ds.attrs.get("steps_accepted"), step_min=r.ds.attrs.get("step_min"),
                       stiff_stretches=r.ds.attrs.get("stiff_stretches"))
        rows.append(row)
    if convergence and rows and rows[0]["status"] == "ok" and sc.simulation.adaptive:
        from .convergence import tightened

        tight = sc.with_overrides(tightened(sc.simulation, 10.0))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", StiffnessWarning)
                r2 = simulate_batch_tolerant(tight, seeds[:1], progress=False, initial=draw)[seeds[0]]
        except CftlabError as exc:  # pragma: no cover - reported, not raised
            r2 = str(exc)
        base = rows[0]
        if isinstance(r2, str):
            base["convergence"] = f"tight run failed: {r2}"
        else:
            t2 = _times(r2.ds, observer_tol)
            diffs = {}
            for key in ("observer_time", "tracking_time_0_1", "tracking_time_0_01"):
                a, b = base[key], t2[key]
                diffs[f"d_{key}"] = None if (a is None) != (b is None) else (0.0 if a is None else abs(a - b))
            base.update(diffs, convergence="ok")
    return rows


def fixed_time_study(scenario: Any, ks: Sequence[float] = (-2, -1, 0, 1, 2, 3, 4), samples: int = 5, seed: int = 0,
                     observer_tol: float = 1e-2, workers: int = 1, progress: bool = True,
                     families: Sequence[str] = FAMILIES, integrator: str | None = "ros34pw2",
                     rtol: float | None = None, atol: float | None = None, record_every: float | None = None
                     ) -> dict[str, Any]:
    """Run the study; returns ``{"rows": [...], "per_magnitude": [...], "bounds": {...}, "verdicts": {...}}``.

    ``integrator = None`` keeps the scenario's own integrator and step (the study of earlier releases).
    ``rtol`` defaults to 1e-4 for ros34pw2 and 1e-6 for the explicit pairs, ``atol`` to ``rtol / 100``.
    """
    if rtol is None:
        rtol = 1e-4 if integrator == "ros34pw2" else 1e-6
    if atol is None:
        atol = rtol / 100
    from .bounds import paper_times
    from .config import load_scenario
    from .errors import ConfigError
    from .simulation import StepBar
    from .sweep import sample_seeds

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    bad = [f for f in families if f not in FAMILIES]
    if bad or not families:
        raise ConfigError(f"--families: {bad[0] if bad else 'none given'!r} is not a family "
                          f"(expected some of {', '.join(FAMILIES)})")
    over: dict[str, Any] = {}
    if integrator is not None:
        over.update({"simulation.integrator": integrator, "simulation.rtol": rtol, "simulation.atol": atol})
    if record_every is not None:
        over["simulation.record_every"] = record_every
    if over:
        sc = sc.with_overrides(over)
    toml_text = sc.to_toml()
    jobs = []
    for fi, fam in enumerate(families):
        seeds_all = sample_seeds(seed + 1000 * fi, samples * len(ks))
        jobs += [(toml_text, float(k), seeds_all[i * samples:(i + 1) * samples], observer_tol, fam,
                  sc.simulation.adaptive) for i, k in enumerate(ks)]
    rows: list[dict[str, Any]] = []
    with StepBar("fixed-time study (family x magnitude)", len(jobs), progress) as bar:
        if workers > 1 and len(jobs) > 1:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor, as_completed

            with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
                futs = [pool.submit(_one_magnitude, *j) for j in jobs]
                for fut in as_completed(futs):
                    rows.extend(fut.result())
                    bar.advance()
        else:
            for j in jobs:
                rows.extend(_one_magnitude(*j))
                bar.advance()
    order = {f: i for i, f in enumerate(families)}
    rows.sort(key=lambda r: (order[r["family"]], r["k"], r["sample"]))
    bounds = paper_times(sc)
    per = []
    for fam in families:
        for k in ks:
            rk = [r for r in rows if r["k"] == float(k) and r["family"] == fam]
            conv = [r for r in rk if r.get("convergence") == "ok"]
            dmax = None
            if conv:
                vals = [r[f"d_{m}"] for m in ("observer_time", "tracking_time_0_1", "tracking_time_0_01")
                        for r in conv]
                dmax = None if any(v is None for v in vals) else max(vals)
            per.append({"family": fam, "k": float(k), "magnitude": 10.0**k, "n": len(rk),
                        "diverged": sum(r["status"] == "diverged" for r in rk),
                        **{f"{m}_{stat}": _stat(rk, m, stat) for m in ("observer_time", "tracking_time_0_1",
                                                                       "tracking_time_0_01")
                           for stat in ("median", "max")},
                        "not_settled_0_1": sum(r["status"] == "ok" and r["tracking_time_0_1"] is None for r in rk),
                        "step_min": min((r["step_min"] for r in rk if r.get("step_min") is not None), default=None),
                        "convergence_max_change": dmax})
    verdicts = {fam: _verdict([p for p in per if p["family"] == fam], bounds, sc.simulation.t_end, fam)
                for fam in families}
    return {"rows": rows, "per_magnitude": per, "bounds": bounds, "verdicts": verdicts,
            "verdict": " | ".join(f"{f}: {v}" for f, v in verdicts.items()), "families": list(families),
            "scenario": sc.name, "changes": _changes(sc),
            "t_end": sc.simulation.t_end, "observer_tol": observer_tol, "samples": samples, "seed": seed,
            "integrator": sc.simulation.integrator,
            "rtol": sc.simulation.rtol if sc.simulation.adaptive else None,
            "dt": None if sc.simulation.adaptive else sc.simulation.dt}


def _changes(sc: Any) -> list[str]:
    """``key = value`` for every scenario entry (outside ``simulation``) that differs from the packaged scenario of
    the same name: a study of a modified scenario says so in its file and figure."""
    from .config import load_scenario
    from .errors import CftlabError

    try:
        base = load_scenario(sc.name).to_dict()
    except CftlabError:
        return []

    def flat(d: Any, pre: str = "") -> dict[str, Any]:
        if isinstance(d, dict):
            out: dict[str, Any] = {}
            for k, v in d.items():
                out.update(flat(v, f"{pre}{k}."))
            return out
        return {pre[:-1]: d}

    a, b = flat(sc.to_dict()), flat(base)
    return [f"{k} = {a.get(k)}" for k in sorted(set(a) | set(b))
            if not k.startswith(("simulation.", "name", "description")) and a.get(k) != b.get(k)]


def _stat(rows: list[dict[str, Any]], key: str, stat: str) -> float | None:
    v = [r[key] for r in rows if r["status"] == "ok" and r[key] is not None]
    if not v:
        return None
    return float(np.median(v) if stat == "median" else np.max(v))


def _verdict(per: list[dict[str, Any]], bounds: dict[str, dict[str, float]], t_end: float, family: str) -> str:
    """One sentence per family: diverged / settled, growth with the magnitude, against T_e and T_f."""
    div = sum(p["diverged"] for p in per)
    uns = sum(p["not_settled_0_1"] for p in per)
    mx = [p["tracking_time_0_1_max"] for p in per]
    obs = [p["observer_time_max"] for p in per]
    tf_p, te = bounds["paper"]["T_f"], bounds["paper"]["T_e"]
    parts = []
    if div:
        parts.append(f"{div} run(s) diverged numerically")
    fin = [(p["k"], m) for p, m in zip(per, mx, strict=True) if m is not None]
    parts.append("max entry into ±0.1 per magnitude: " + ", ".join(
        f"10^{p['k']:g}: {'never' if m is None else f'{m:.2f} s'}" for p, m in zip(per, mx, strict=True)))
    obs_ok = [o for o in obs if o is not None]
    if obs_ok:
        parts.append(f"observer settles by {max(obs_ok):.2f} s at most (T_e = {te:.3f} s: "
                     f"{'within' if max(obs_ok) <= te else 'exceeded'})")
    beyond = [k for k, m in fin if m > tf_p]
    if uns or beyond:
        ks = sorted({p["k"] for p in per if p["not_settled_0_1"]} | set(beyond))
        parts.append(f"NOT uniformly bounded: from 10^{ks[0]:g} on the tracking settling time exceeds T_f = "
                     f"{tf_p:.2f} s or the run does not settle within {t_end:g} s ({uns} run(s) never settled)")
    elif fin:
        grow = fin[-1][1] / fin[0][1] if fin[0][1] else math.inf
        parts.append(f"every run settled within T_f = {tf_p:.2f} s; the max settling time grows "
                     f"{'by a factor ' + format(grow, '.2f') if math.isfinite(grow) else 'from 0'} over the magnitudes")
    return "; ".join(parts)


def plot_study(study: dict[str, Any], out_png: str | Path | None = None):
    """Settling times against the initial magnitude, one panel per family, with the T_e, T_l, T_f lines."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fams = study.get("families", ["both"])
    fig, axes = plt.subplots(1, len(fams), figsize=(5.2 * len(fams), 4.6), constrained_layout=True, sharey=True,
                             squeeze=False)
    b = study["bounds"]
    t_end = study["t_end"]
    for ax, fam in zip(axes[0], fams, strict=True):
        rows = [r for r in study["rows"] if r["status"] == "ok" and r.get("family", "both") == fam]
        for key, label, mk in (("observer_time", "observer (|x̃|,|ṽ|,|ã| < tol)", "o"),
                               ("tracking_time_0_1", "all |e_i| < 0.1", "s"),
                               ("tracking_time_0_01", "all |e_i| < 0.01", "^")):
            x = [r["magnitude"] for r in rows if r[key] is not None]
            y = [r[key] for r in rows if r[key] is not None]
            ax.scatter(x, y, marker=mk, s=18, alpha=0.6, label=label)
            xn = [r["magnitude"] for r in rows if r[key] is None and key == "tracking_time_0_1"]
            if xn:
                ax.scatter(xn, [t_end] * len(xn), marker="v", color="k", s=24,
                           label=f"never within ±0.1 in {t_end:g} s ({len(xn)})")
        div = [r for r in study["rows"] if r["status"] == "diverged" and r.get("family", "both") == fam]
        if div:
            ax.scatter([r["magnitude"] for r in div], [t_end] * len(div), marker="x", color="r",
                       label=f"diverged ({len(div)}, drawn at t_end)")
        pm = [p for p in study["per_magnitude"] if p.get("family", "both") == fam]
        kmin, kmax = min(p["k"] for p in pm), max(p["k"] for p in pm)
        x_text = 10 ** (kmax + 0.25)   # labels right of the last magnitude (the legend sits at the left)
        for val, lab, ls in ((b["paper"]["T_e"], "$T_e$", ":"), (b["paper"]["T_f"], "$T_f$ (paper)", "-"),
                             (b["classical"]["T_f"], "$T_f$ (classical)", "-.")):
            ax.axhline(val, color="k", ls=ls, lw=1)
            ax.text(x_text, val, lab, va="bottom", ha="left", fontsize=8)
        ax.set_xscale("log")
        ax.set_xlim(10 ** (kmin - 0.4), 10 ** (kmax + 1.9))
        ax.set_xticks([10.0 ** p["k"] for p in pm])   # the magnitudes run, not the labels' margin
        ax.minorticks_off()
        ax.set_xlabel("initial error magnitude (rad, rad/s)")
        ax.set_title({"observer": "observer errors only", "tracking": "tracking errors only (exact estimates)",
                      "both": "observer and tracking errors"}.get(fam, fam), fontsize=10)
        ax.legend(fontsize=7, loc="upper left")
    axes[0][0].set_ylabel("settling time (s)")
    how = (f"{study.get('integrator')} rtol {study['rtol']:g}" if study.get("rtol") else
           f"{study.get('integrator', 'rk4')} dt {study.get('dt')}")
    what = study.get("scenario", "")
    if study.get("changes"):
        what += " with " + ", ".join(study["changes"])
    title = (f"Fixed-time study of {what}: settling time vs initial magnitude ({study['samples']} samples per "
             f"point, {how})" if what else f"Fixed-time study: settling time vs initial magnitude "
             f"({study['samples']} samples per point, {how})")
    if len(fams) == 1:   # one panel: the title in three lines fits its width
        title = title.replace(": settling time", ":\nsettling time", 1).replace(" (", "\n(", 1)
    fig.suptitle(title, fontsize=11)
    if out_png is not None:
        fig.savefig(out_png, dpi=130)
    return fig


def write_study(study: dict[str, Any], out: str | Path) -> None:
    """Write ``study.csv``, ``study.json``, ``study.png`` and ``study.pdf`` into ``out``."""
    import csv

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fields: list[str] = []
    for r in study["rows"]:
        fields += [k for k in r if k not in fields]
    with (out / "study.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, restval="")
        w.writeheader()
        for r in study["rows"]:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})
    summary = {k: v for k, v in study.items() if k != "rows"}
    (out / "study.json").write_text(json.dumps(summary, indent=1) + "\n")
    fig = plot_study(study, out / "study.png")
    fig.savefig(out / "study.pdf")
