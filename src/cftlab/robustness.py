r"""Robustness study: how the controllers degrade when the network is not ideal (docs/model.md §12).

One factor at a time, from the start of the run and on every robot and link: a communication delay τ
(``comm_delay``), measurement noise of standard deviation σ on q and 10σ on q̇ (``sensor_noise``), and a packet
loss probability p (``packet_loss``). Every controller runs the scenario without events (the value 0 of every
factor) and with each value of each factor, ``samples`` seeded initial draws per point, as seeded, resumable
sweeps (``cftlab.sweep``) with the same seeds, so the comparison is paired. Each sample is reduced in its worker to
:func:`sample_metrics`: the final max |e|, the RMS e after 5 s, the time all |e| enter ±0.1 for good, and the
chattering (total variation of τ per second after 5 s). Output::

    robustness.csv    one row per (controller, factor, value): means over the seeds
    robustness.json   the factors, controllers, seeds, scenario and the same table
    robustness.png    one column per factor, one row per metric, one line per controller (also .pdf)
    <controller>/<factor>-<value>/   the sweeps (``none`` for the event-free runs)
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["FACTORS", "plot_robustness", "robustness_study", "sample_metrics"]

FACTORS = {  # factor -> (event kind, key of the swept value, unit shown, scale to the event's unit)
    "delay": ("comm_delay", "delay", "ms", 1e-3),
    "noise": ("sensor_noise", "sigma_q", "rad (q; 10x on q̇)", 1.0),
    "loss": ("packet_loss", "p", "", 1.0),
}
METRICS = ("final_max_abs_e", "rms_error_after", "tracking_time", "chattering")
LABELS = {"final_max_abs_e": "final max |e| (rad)", "rms_error_after": "RMS e after 5 s (rad)",
          "tracking_time": "all |e| within ±0.1 from (s)", "chattering": "TV(τ) per s after 5 s (N·m/s)"}


def sample_metrics(ds: Any) -> dict[str, Any]:
    """The per-sample reduction of the study (computed at full recorded resolution in the worker)."""
    from .metrics import learning_metrics

    m = learning_metrics(ds)
    return {"final_max_abs_e": float(np.abs(ds["e"].isel(time=-1)).max()),
            "rms_error_after": m["rms_error_after"], "tracking_time": m["tracking_time"],
            "chattering": m["chattering"]}



def robustness_study(scenario: Any, controllers: Sequence[str] = ("hfna", "ft-no-compensation", "ntsm",
                                                                  "pd-consensus"),
                     delay_ms: Sequence[float] = (5.0, 10.0, 20.0, 50.0),
                     noise: Sequence[float] = (1e-4, 1e-3, 1e-2), loss: Sequence[float] = (0.1, 0.3, 0.5),
                     samples: int = 3, seed: int = 0, out: str | Path = "runs/robustness", workers: int = 1,
                     scheduler: str | None = None, t_end: float | None = None,
                     progress: bool = True) -> dict[str, Any]:
    """Run (or resume) the study; returns ``{"table": [...], "controllers", "factors", ...}``.

    Parameters
    ----------
    scenario : Scenario or str
        The base scenario (its own ``[[events]]`` are replaced; its stability check is turned off).
    controllers : sequence of str
        Controller kinds (``controller.kind``).
    delay_ms, noise, loss : sequence of float
        The values > 0 of each factor (0 is the event-free run): delay in ms, σ_q in rad, p.
    """
    from .config import load_scenario
    from .config.schema import switch_controller
    from .errors import ConfigError
    from .registry import CONTROLLERS
    from .sweep import mean_of, run_sweep, write_study

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    values = {"delay": [float(v) for v in delay_ms], "noise": [float(v) for v in noise],
              "loss": [float(v) for v in loss]}
    for name, vals in values.items():
        if len(set(vals)) != len(vals):
            raise ConfigError(f"--{name} = {vals}: a value is given twice")
        if any(v <= 0 for v in vals):
            raise ConfigError(f"--{name} = {vals}: expected values > 0 (0, the event-free run, is always included)")
    for c in controllers:
        if c not in CONTROLLERS:
            raise ConfigError(f"--controllers: {c!r} is not a controller kind (known: {', '.join(CONTROLLERS)})")
    raw = sc.to_dict()
    raw["events"] = []
    raw["simulation"]["stability_check"] = False
    if t_end is not None:
        raw["simulation"]["t_end"] = float(t_end)
    from .errors import ScenarioError

    def scenario_of(ctrl: str, factor: str | None, v: float) -> Any:
        base = {**raw, "controller": switch_controller(raw["controller"], ctrl)}
        if factor is None:
            return type(sc).from_dict(base, sc.source)
        kind, key, _, scale = FACTORS[factor]
        event: dict[str, Any] = {"kind": kind, "t": 0.0, key: v * scale}
        if kind == "sensor_noise":
            event["sigma_qd"] = 10 * v
        try:
            return type(sc).from_dict({**base, "events": [event]}, sc.source)
        except ScenarioError as exc:  # name the user's option, not the event key the study made of it
            import re

            rule = exc.message.split(": ", 1)[-1] if ": " in exc.message else exc.message
            rule = re.sub(r" \(in [^()]*\)$", "", rule)
            raise ConfigError(f"--{factor} = {v:g}: {rule} (as {kind}.{key} = {v * scale:g})") from None

    # every scenario of the study is validated before anything runs or any directory is made
    scenarios = {(ctrl, None, 0.0): scenario_of(ctrl, None, 0.0) for ctrl in controllers}
    for ctrl in controllers:
        for factor in FACTORS:
            for v in values[factor]:
                scenarios[(ctrl, factor, v)] = scenario_of(ctrl, factor, v)
    out = Path(out)
    batch = min(samples, 8)
    stats: dict[str, Any] = {}
    table: list[dict[str, Any]] = []

    def read(path: Path) -> list[dict[str, Any]]:
        with (path / "metrics.csv").open() as fh:
            return list(csv.DictReader(fh))

    for ctrl in controllers:
        none = scenarios[(ctrl, None, 0.0)]
        stats[f"{ctrl}/none"] = run_sweep(none, samples, seed, out / ctrl / "none", batch=batch, workers=workers,
                                          scheduler=scheduler, progress=progress, summarize=sample_metrics)
        rows0 = [r for r in read(out / ctrl / "none") if r["status"] == "ok"]
        for factor in FACTORS:
            if not values[factor]:
                continue
            for v in [0.0, *values[factor]]:
                if v == 0.0:
                    ok, failed = rows0, 0
                else:
                    s = scenarios[(ctrl, factor, v)]
                    path = out / ctrl / f"{factor}-{v:g}"
                    stats[f"{ctrl}/{factor}-{v:g}"] = run_sweep(s, samples, seed, path, batch=batch, workers=workers,
                                                                scheduler=scheduler, progress=progress,
                                                                summarize=sample_metrics)
                    rows = read(path)
                    ok = [r for r in rows if r["status"] == "ok"]
                    failed = len(rows) - len(ok)
                row: dict[str, Any] = {"controller": ctrl, "factor": factor, "value": v, "samples": samples,
                                       "failed": failed}
                for m in METRICS:
                    row[m] = mean_of(ok, m)
                row["settled"] = sum(r["tracking_time"] not in (None, "") for r in ok)
                table.append(row)
    res = {"scenario": sc.name, "controllers": list(controllers), "values": values, "samples": samples,
           "seed": seed, "t_end": raw["simulation"]["t_end"], "table": table,
           "sweeps": {k: {kk: v[kk] for kk in ("total", "ok", "failed", "computed", "skipped")}
                      for k, v in stats.items()}}
    write_study(res, out, "robustness", plot_robustness)
    return res



def plot_robustness(res: dict[str, Any]):
    """One column per factor, one row per metric, one line per controller (0 = the event-free run)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    factors = [f for f in FACTORS if res["values"].get(f)]
    fig, axes = plt.subplots(len(METRICS), len(factors), figsize=(4.2 * len(factors), 2.6 * len(METRICS)),
                             constrained_layout=True, squeeze=False)
    cmap = matplotlib.colormaps["tab10"]
    for j, f in enumerate(factors):
        xs = [0.0, *res["values"][f]]
        for i, m in enumerate(METRICS):
            ax = axes[i, j]
            finite = []
            for c, ctrl in enumerate(res["controllers"]):
                ys = []
                for v in xs:
                    r = next((r for r in res["table"] if r["controller"] == ctrl and r["factor"] == f
                              and r["value"] == v), None)
                    y = None if r is None else r[m]
                    ys.append(np.nan if y is None else y)
                ax.plot(range(len(xs)), ys, marker="o", ms=3.5, lw=1.2, color=cmap(c % 10), label=ctrl)
                finite += [y for y in ys if np.isfinite(y) and y > 0]
            ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
            if m != "tracking_time" and finite:
                ax.set_yscale("log")
            if not finite:
                ax.text(0.5, 0.5, "no data (run shorter than the metric's window, or never settled)",
                        transform=ax.transAxes, ha="center", va="center", fontsize=7, color="0.4")
            if j == 0:
                ax.set_ylabel(LABELS[m], fontsize=8)
            if i == len(METRICS) - 1:
                unit = FACTORS[f][2]
                ax.set_xlabel(f"{f}" + (f" ({unit})" if unit else ""))
            if i == 0:
                ax.set_title({"delay": "communication delay", "noise": "measurement noise",
                              "loss": "packet loss p"}[f], fontsize=10)
            ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"Robustness of {res['scenario']} ({res['t_end']:g} s): mean over {res['samples']} seeds "
                 f"(root seed {res['seed']}); missing points: never within ±0.1", fontsize=11)
    return fig
