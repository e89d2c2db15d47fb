r"""Sampling-period study: how the tracking degrades when the controller is digital (docs/model.md §13).

For each controller period :math:`T` (``controller.period``: the law at :math:`t_k=kT` on the sampled state, its
torque held between samples) and for the continuous controller (the baseline, :math:`T=0`), ``samples`` seeded
initial draws, as seeded, resumable sweeps (``cftlab.sweep``) with the same seeds, so the comparison is paired.
With ``delay`` every period is run a second time with one period of computation delay (``controller.delay``).
Every run of the study integrates with one step ``dt`` (:func:`study_dt`: the largest step that divides every
period and the record interval and is not above the scenario's), so that the runs differ by the hold only; the
scenario's integrator is kept. The runs record every 1 ms (or the scenario's interval when it is shorter): the
chattering is measured on the records, and a 10 ms record of a 1 ms hold sees one in ten of its jumps (on the
paper, seed 0, T = 1 ms: 2.7e3 N·m/s on 10 ms records, 1.0e5 on 1 ms records; the errors agree to 1e-5).
Each sample is reduced in its worker to :func:`sample_metrics`. Output::

    sampling.csv      one row per (period, delay): means over the seeds, and the failed (diverged) samples
    sampling.json     the periods, seeds, dt, scenario and the same table
    sampling.png      one panel per metric against T on log axes, the continuous baseline as a horizontal line,
                      the delayed controller as a second line (also .pdf)
    continuous/, period-<T>ms/, period-<T>ms-delay/   the sweeps
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["METRICS", "plot_sampling", "sample_metrics", "sampling_study", "study_dt"]

METRICS = ("final_max_abs_e", "rms_error_after", "tracking_time", "chattering", "peak_torque")
LABELS = {"final_max_abs_e": "final max |e| (rad)", "rms_error_after": "RMS e after t_a (rad)",
          "tracking_time": "all |e| within ±0.1 from (s)", "chattering": "TV(τ) per s after t_a (N·m/s)",
          "peak_torque": "max |τ| commanded (N·m)"}
AFTER = 5.0        # s: the transient's end for the RMS error and the chattering (half the run if that is shorter)
MAX_REFINE = 100   # the study's step may be at most this many times smaller than the scenario's
RECORD = 1e-3      # s: the study records at least this often, so that the chattering of a hold of >= 1 ms is exact


def sample_metrics(ds: Any) -> dict[str, Any]:
    r"""The per-sample reduction of the study (in the worker, at full recorded resolution).

    :func:`cftlab.metrics.comparison_metrics` with ``after`` :math:`t_a=\min(5\,\mathrm{s}, T_{end}/2)`: the final
    max :math:`|e|`, the RMS of every :math:`e_i` over :math:`t\ge t_a`, the time all :math:`|e|` enter ±0.1 for
    good (None: never), the chattering (total variation of τ per second per robot over :math:`t\ge t_a`, on the
    recorded samples) and the max :math:`|\tau|` (the commanded torque, before the deadzone and any saturation).

    Parameters
    ----------
    ds : xarray.Dataset
        One sample's result.

    Returns
    -------
    dict
        ``final_max_abs_e``, ``rms_error_after``, ``tracking_time``, ``chattering``, ``peak_torque``, ``after``.
    """
    from .metrics import comparison_metrics

    after = min(AFTER, 0.5 * float(ds["time"].values[-1]))
    m = comparison_metrics(ds, after=after)
    return {"final_max_abs_e": m["final_error"], "rms_error_after": m["rms_error_after"],
            "tracking_time": m["tracking_time"], "chattering": m["chattering"], "peak_torque": m["peak_torque"],
            "after": after}


def _rational(v: float) -> Fraction:
    return Fraction(v).limit_denominator(10**12)


def study_dt(dt: float, periods: Sequence[float], record_every: float) -> float:
    r"""The study's integrator step: the largest :math:`h\le` ``dt`` that divides every period and the record
    interval (e.g. the paper's 5e-4 s with a period of 1e-4 s gives 1e-4 s).

    Parameters
    ----------
    dt : float
        The scenario's step (s).
    periods : sequence of float
        The controller periods (s, > 0).
    record_every : float
        The record interval (s).

    Returns
    -------
    float
    """
    from .errors import ConfigError

    g = _rational(record_every)
    for p in periods:
        r = _rational(p)
        g = Fraction(math.gcd(g.numerator * r.denominator, r.numerator * g.denominator), g.denominator * r.denominator)
    h = g / math.ceil(g / _rational(dt))
    if _rational(dt) / h > MAX_REFINE:
        raise ConfigError(f"--periods = {', '.join(f'{p * 1e3:g}' for p in periods)} ms: the largest step that "
                          f"divides every period and simulation.record_every = {record_every:g} s is "
                          f"{float(h):.3g} s, {float(_rational(dt) / h):.3g} times below simulation.dt = {dt:g} s "
                          f"(at most {MAX_REFINE}x); choose periods that are multiples of a common step")
    return float(h)


def _ms(period: float) -> str:
    return f"{period * 1e3:g}"


def sampling_study(sc: Any, periods: Sequence[float] = (1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2), *,
                   samples: int = 3, seed: int = 0, out: str | Path = "runs/sampling", delay: bool = False,
                   workers: int = 1, scheduler: str | None = None, t_end: float | None = None,
                   record_every: float | None = None, progress: bool = True) -> dict[str, Any]:
    """Run (or resume) the study; returns ``{"table": [...], "periods", "dt", "seeds", ...}``.

    Parameters
    ----------
    sc : Scenario or str
        The base scenario: its controller is made continuous for the baseline (``controller.period``,
        ``controller.delay`` and ``[sensors]`` removed) and sampled at each period otherwise (its ``[sensors]``
        and ``observer.period`` kept); its step is :func:`study_dt`, its stability check is off.
    periods : sequence of float
        The controller periods T (s, > 0; the continuous baseline T = 0 is always included).
    samples, seed : int
        Seeded initial draws per point, and the root seed (``cftlab.sweep.sample_seeds``).
    out : str or Path
        The study's directory (resumable: finished samples are not computed again).
    delay : bool
        Also run every period with one period of computation delay.
    workers, scheduler :
        As in :func:`cftlab.sweep.run_sweep`.
    t_end : float, optional
        The horizon (s; default: the scenario's).
    record_every : float, optional
        The record interval (s; default: the scenario's or 1 ms, whichever is shorter). The chattering is exact
        for periods that are multiples of it, and a lower bound for shorter ones.
    progress : bool
        Show the sweeps' progress bars.

    Returns
    -------
    dict
        ``scenario``, ``periods`` (s), ``delay``, ``samples``, ``seed``, ``seeds`` (per sample), ``t_end``,
        ``dt``, ``scenario_dt``, ``integrator``, ``record_every``, ``saturation`` (``actuator.saturation``, None:
        none), ``after``, ``table`` (one row per (period, delay): ``period_ms``
        (0: continuous), ``delay``, ``samples``, ``failed``, the means of :data:`METRICS` over the samples that
        did not diverge, ``settled`` (samples within ±0.1 at the end)), ``sweeps``.
    """
    from .config import load_scenario
    from .errors import ConfigError, ScenarioError
    from .sweep import mean_of, run_sweep, sample_seeds, write_study

    sc = load_scenario(sc) if isinstance(sc, str) else sc
    ps = [float(p) for p in periods]
    if not ps:
        raise ConfigError("--periods: expected at least one period")
    if any(not math.isfinite(p) or p <= 0 for p in ps):
        raise ConfigError(f"--periods = {', '.join(_ms(p) for p in ps)} ms: expected periods > 0 (the continuous "
                          "baseline is always included)")
    if len(set(ps)) != len(ps):
        raise ConfigError(f"--periods = {', '.join(_ms(p) for p in ps)} ms: a period is given twice")
    ps = [float(_rational(p)) for p in sorted(ps)]
    seeds = sample_seeds(seed, samples)
    raw = sc.to_dict()
    simcfg = raw["simulation"]
    if t_end is not None:
        simcfg["t_end"] = float(t_end)
    simcfg["record_every"] = float(record_every) if record_every is not None else \
        min(float(simcfg["record_every"]), RECORD)
    sc_dt = float(simcfg["dt"])
    dt = study_dt(sc_dt, ps, float(simcfg["record_every"]))
    simcfg["dt"] = dt
    simcfg["stability_check"] = False
    ctrl0 = {k: v for k, v in raw["controller"].items() if k not in ("period", "delay")}

    def scenario_of(period: float, delayed: bool) -> Any:
        if period == 0.0:
            base = {k: v for k, v in raw.items() if k != "sensors"}
            return type(sc).from_dict({**base, "controller": ctrl0}, sc.source)
        ctrl = {**ctrl0, "period": period, "delay": delayed}
        try:
            return type(sc).from_dict({**raw, "controller": ctrl}, sc.source)
        except ScenarioError as exc:  # name the user's option, not the key the study made of it
            raise ConfigError(f"--periods = {_ms(period)} ms: {exc}") from None

    points = [(0.0, False)] + [(p, False) for p in ps] + ([(p, True) for p in ps] if delay else [])
    scenarios = {pt: scenario_of(*pt) for pt in points}   # every scenario is valid before anything runs
    out = Path(out)
    batch = min(samples, 8)
    stats: dict[str, Any] = {}
    table: list[dict[str, Any]] = []
    for period, delayed in points:
        name = "continuous" if period == 0.0 else f"period-{_ms(period)}ms" + ("-delay" if delayed else "")
        stats[name] = run_sweep(scenarios[(period, delayed)], samples, seed, out / name, batch=batch,
                                workers=workers, scheduler=scheduler, progress=progress, summarize=sample_metrics)
        with (out / name / "metrics.csv").open() as fh:
            rows = list(csv.DictReader(fh))
        ok = [r for r in rows if r["status"] == "ok"]
        row: dict[str, Any] = {"period_ms": period * 1e3, "delay": delayed, "samples": samples,
                               "failed": len(rows) - len(ok)}
        for m in METRICS:
            row[m] = mean_of(ok, m)
        row["settled"] = sum(r["tracking_time"] not in (None, "") for r in ok)
        table.append(row)
    res = {"scenario": sc.name, "periods": ps, "delay": bool(delay), "samples": samples, "seed": seed,
           "seeds": seeds, "t_end": float(simcfg["t_end"]), "dt": dt, "scenario_dt": sc_dt,
           "integrator": simcfg["integrator"], "record_every": float(simcfg["record_every"]),
           "saturation": raw.get("actuator", {}).get("saturation"),
           "after": min(AFTER, 0.5 * float(simcfg["t_end"])), "table": table,
           "sweeps": {k: {kk: v[kk] for kk in ("total", "ok", "failed", "computed", "skipped")}
                      for k, v in stats.items()}}
    write_study(res, out, "sampling", plot_sampling)
    return res


def plot_sampling(res: dict[str, Any]):
    """One panel per metric against the period on log axes: the sampled controller (and, when run, with one
    period of delay) as lines, the continuous baseline as a horizontal dashed line; the settling time is the mean
    over the seeds that settled (a missing point: none did)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    import matplotlib.ticker
    from matplotlib.transforms import blended_transform_factory

    fig, axs = plt.subplots(2, 3, figsize=(11.5, 6.6), constrained_layout=True)
    axes = axs.ravel()
    periods = [p * 1e3 for p in res["periods"]]
    base = next(r for r in res["table"] if r["period_ms"] == 0.0)
    styles = [(False, "zero-order hold", "C0", "o")] + ([(True, "hold + one-period delay", "C3", "s")]
                                                        if res["delay"] else [])
    rec = f"{res['record_every'] * 1e3:g} ms"
    for ax, m in zip(axes, METRICS, strict=False):
        finite = []
        for delayed, label, color, marker in styles:
            rows = [r for r in res["table"] if r["period_ms"] > 0 and r["delay"] == delayed]
            xs = [r["period_ms"] for r in rows]
            ys = [np.nan if r[m] is None else r[m] for r in rows]
            ax.plot(xs, ys, marker=marker, ms=4, lw=1.3, color=color, label=label)
            for x, y, r in zip(xs, ys, rows, strict=True):
                if r["failed"] and np.isfinite(y):
                    ax.annotate(f"{r['failed']} diverged", (x, y), fontsize=6, color=color)
            never = [x for x, y in zip(xs, ys, strict=True) if not np.isfinite(y)]
            if m == "tracking_time" and never:   # no seed settled: marked at the top of the panel
                ax.plot(never, [0.96 - 0.05 * delayed] * len(never), ls="none", marker="x", color=color, ms=5,
                        transform=blended_transform_factory(ax.transData, ax.transAxes),
                        label="no seed settled" if not delayed else None)
            finite += [y for y in ys if np.isfinite(y) and y > 0]
        if base[m] is not None:
            ax.axhline(base[m], color="0.35", ls="--", lw=1.1, label="continuous")
            finite.append(base[m])
        ax.set_xscale("log")
        ax.set_xlim(periods[0] / 1.4, periods[-1] * 1.4)
        ax.set_xticks(periods, [f"{p:g}" for p in periods], fontsize=8)
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        if m != "tracking_time" and finite and all(v > 0 for v in finite):
            ax.set_yscale("log")
        if not finite:
            ax.text(0.5, 0.5, "no data (never within ±0.1)", transform=ax.transAxes, ha="center", va="center",
                    fontsize=7, color="0.4")
        ax.set_xlabel("controller period T (ms)")
        title = LABELS[m].replace("t_a", f"{res['after']:g} s")
        ax.set_title(title + (f"\non {rec} records" if m == "chattering" else
                              "\nmean over the seeds that settled" if m == "tracking_time" else ""), fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    legend = axes[-1]
    legend.axis("off")
    handles, labels = axes[0].get_legend_handles_labels()
    extra = [(h, lab) for h, lab in zip(*axes[2].get_legend_handles_labels(), strict=True) if lab not in labels]
    handles, labels = handles + [h for h, _ in extra], labels + [lab for _, lab in extra]
    legend.legend(handles, labels, loc="upper left", fontsize=9, frameon=False)
    failed = sum(r["failed"] for r in res["table"])
    legend.text(0.0, 0.5, f"{res['scenario']}, {res['t_end']:g} s, {res['integrator']} at dt = {res['dt']:g} s\n"
                f"records every {rec}\nmean over {res['samples']} seeds (root seed {res['seed']})\n"
                + (f"actuator.saturation = {res['saturation']}\n" if res.get("saturation") is not None else "")
                + f"diverged samples: {failed}", transform=legend.transAxes, fontsize=8.5, va="top")
    fig.suptitle(f"Sampled-data control of {res['scenario']}: the controller period against the continuous loop",
                 fontsize=11)
    return fig
