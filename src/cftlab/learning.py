r"""Learning study: does the neural-adaptive compensation pay off, and where? (docs/claims.md).

A grid over the adaptation rate :math:`\alpha_1` and the robust gain :math:`\beta` of a scenario's HFNA
controller, ``samples`` seeded initial draws per point, against ``ft-no-compensation`` (the same law without
:math:`\hat K^{\mathsf T}\varphi` and :math:`\hat\varpi`, Fig. 11a) at every :math:`\beta`. Each sample is
reduced in its worker, at full recorded resolution, to :func:`cftlab.metrics.learning_metrics`. RMS e and RMS
ε after 5 s, peak :math:`|\tau|` including the transient, the growth of :math:`\hat\varpi` over the last 5 s.

The two controllers run as two seeded, resumable sweeps (``cftlab.sweep``) in ``out/hfna`` and
``out/ft-no-compensation``, with the same seeds: the comparison is paired. ft-no-compensation does not
depend on :math:`\alpha_1` and runs once per :math:`\beta`. Output::

    learning.csv    one row per (beta, alpha1): means over the seeds of both controllers and their ratio
    learning.json   the grid, seeds, scenario and the same table
    learning.png    heat maps (also .pdf)
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["learning_study", "plot_learning", "sample_metrics"]

BASELINE = "ft-no-compensation"
METRICS = ("rms_error_after", "peak_torque", "rms_eps_after", "rms_F_after", "eps_ratio", "varpi_growth",
           "chattering", "tracking_time")


def sample_metrics(ds: Any) -> dict[str, Any]:
    """The per-sample reduction of the study (:func:`cftlab.metrics.learning_metrics` with its defaults)."""
    from .metrics import learning_metrics

    return learning_metrics(ds)



def _read(out: Path) -> list[dict[str, Any]]:
    with (out / "metrics.csv").open() as fh:
        return list(csv.DictReader(fh))


def learning_study(scenario: Any, alpha1: Sequence[float] = (0.1, 1.0, 10.0, 100.0, 1000.0),
                   beta: Sequence[float] = (1.0, 5.0, 10.0, 20.0, 50.0), samples: int = 3, seed: int = 0,
                   out: str | Path = "runs/learning", workers: int = 1, scheduler: str | None = None,
                   record_every: float | None = None, progress: bool = True) -> dict[str, Any]:
    """Run (or resume) the study; returns ``{"table": [...], "alpha1", "beta", "samples", "seed", ...}``.

    Parameters
    ----------
    scenario : Scenario or str
        Its controller table gives every other gain (``kind`` is set to ``hfna`` and ``ft-no-compensation``).
    alpha1, beta : sequence of float
        The grid (:math:`\\alpha_1\\ge0`, :math:`\\beta\\ge0`).
    samples, seed : int
        Seeded initial draws per grid point (``cftlab.sweep.sample_seeds``).
    record_every : float, optional
        Recording interval of the runs the metrics are computed from (default: every step, so that the peak
        torque of the transient is not missed).
    """
    from .config import load_scenario
    from .errors import ConfigError
    from .sweep import mean_of, run_sweep, write_study

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    alpha1, beta = [float(a) for a in alpha1], [float(b) for b in beta]
    for name, vals in (("alpha1", alpha1), ("beta", beta)):
        if not vals:
            raise ConfigError(f"--{name}: expected at least one value")
        if len(set(vals)) != len(vals):
            raise ConfigError(f"--{name} = {vals}: a value is given twice")
    base = {"simulation.record_every": record_every if record_every is not None else sc.simulation.dt}
    hfna = sc.with_overrides({**base, "controller.kind": "hfna"})
    ftnc = sc.with_overrides({**base, "controller.kind": BASELINE})
    out = Path(out)
    batch = min(samples, 8)
    stats = {}
    for name, s, grid in (("hfna", hfna, [("controller.beta", beta), ("controller.alpha1", alpha1)]),
                          (BASELINE, ftnc, [("controller.beta", beta)])):
        stats[name] = run_sweep(s, samples, seed, out / name, grid=grid, workers=workers, scheduler=scheduler,
                                batch=batch, progress=progress, summarize=sample_metrics)
    rows_h, rows_f = _read(out / "hfna"), _read(out / BASELINE)
    table = []
    for b in beta:
        fb = [r for r in rows_f if float(r["controller.beta"]) == b]
        fok = [r for r in fb if r["status"] == "ok"]
        for a in alpha1:
            hb = [r for r in rows_h if float(r["controller.beta"]) == b and float(r["controller.alpha1"]) == a]
            hok = [r for r in hb if r["status"] == "ok"]
            row: dict[str, Any] = {"beta": b, "alpha1": a, "samples": samples,
                                   "hfna_failed": len(hb) - len(hok), "baseline_failed": len(fb) - len(fok)}
            for m in METRICS:
                row[f"hfna_{m}"] = mean_of(hok, m)
                row[f"baseline_{m}"] = mean_of(fok, m)
            row["hfna_settled"] = sum(r["tracking_time"] not in (None, "") for r in hok)
            row["baseline_settled"] = sum(r["tracking_time"] not in (None, "") for r in fok)
            he, fe = row["hfna_rms_error_after"], row["baseline_rms_error_after"]
            row["error_ratio"] = he / fe if he is not None and fe else None
            table.append(row)
    res = {"scenario": sc.name, "alpha1": alpha1, "beta": beta, "samples": samples, "seed": seed,
           "baseline": BASELINE, "record_every": base["simulation.record_every"], "table": table,
           "sweeps": {k: {kk: v[kk] for kk in ("total", "ok", "failed", "computed", "skipped")}
                      for k, v in stats.items()}}
    write_study(res, out, "learning", plot_learning)
    return res



def _grid(res: dict[str, Any], key: str) -> np.ndarray:
    A, B = res["alpha1"], res["beta"]
    Z = np.full((len(B), len(A)), np.nan)
    for r in res["table"]:
        v = r[key]
        if v is not None and math.isfinite(v):
            Z[B.index(r["beta"]), A.index(r["alpha1"])] = v
    return Z


def plot_learning(res: dict[str, Any]):
    """Heat maps over (alpha1, beta): RMS e of hfna and its ratio to ft-no-compensation, peak |tau|, RMS eps / RMS F."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm, TwoSlopeNorm
    from matplotlib.ticker import FuncFormatter

    A, B = res["alpha1"], res["beta"]
    panels = (("hfna_rms_error_after", "hfna: RMS e after 5 s (rad)", "viridis", "log", "{:.1e}"),
              ("error_ratio", f"RMS e ratio hfna / {res['baseline']}", "RdBu_r", "ratio", "{:.2g}"),
              ("hfna_peak_torque", "hfna: peak |τ| incl. transient (N·m)", "magma", "log", "{:.0f}"),
              ("hfna_eps_ratio", "hfna: RMS ε / RMS F after 5 s", "cividis", "lin", "{:.2f}"))
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.4), constrained_layout=True)
    for ax, (key, title, cmap, scale, fmt) in zip(axes.flat, panels, strict=True):
        Z = _grid(res, key)
        fin = Z[np.isfinite(Z)]
        norm = None
        if fin.size and scale == "log" and fin.min() > 0:
            norm = LogNorm(vmin=fin.min(), vmax=max(fin.max(), fin.min() * 1.01))
        elif fin.size and scale == "ratio" and fin.min() > 0:
            lo, hi = min(fin.min(), 0.99), max(fin.max(), 1.01)
            norm = TwoSlopeNorm(vcenter=0.0, vmin=math.log10(lo), vmax=math.log10(hi))
            Z = np.log10(Z)
        im = ax.imshow(Z, origin="lower", aspect="auto", cmap=cmap, norm=norm)
        im.autoscale_None()  # the limits from the data now, before the cell colours are read below
        cb = fig.colorbar(im, ax=ax, shrink=0.9)
        if scale == "ratio":
            cb.set_label("log10 of the ratio (< 0: compensation helps)")
        elif scale == "log":
            plain = FuncFormatter(lambda v, _: f"{v:g}")
            cb.ax.yaxis.set_major_formatter(plain)
            if norm is not None and norm.vmax < 10 * norm.vmin:  # less than a decade: label the minor ticks too
                cb.ax.yaxis.set_minor_formatter(plain)
                cb.ax.tick_params(which="minor", labelsize=7)
        raw = _grid(res, key)
        for (i, j), v in np.ndenumerate(raw):
            if np.isfinite(v):
                r, g, b_, _ = im.cmap(im.norm(Z[i, j]))
                ink = "k" if 0.299 * r + 0.587 * g + 0.114 * b_ > 0.5 else "w"  # readable on the cell's colour
                ax.text(j, i, fmt.format(v), ha="center", va="center", fontsize=8, color=ink)
            else:
                ax.text(j, i, "failed", ha="center", va="center", fontsize=8, color="r")
        ax.set_xticks(range(len(A)), [f"{a:g}" for a in A])
        ax.set_yticks(range(len(B)), [f"{b:g}" for b in B])
        ax.set_xlabel("adaptation rate α₁")
        ax.set_ylabel("robust gain β")
        ax.set_title(title, fontsize=10)
    fig.suptitle(f"Learning study of {res['scenario']}: mean over {res['samples']} seeds per cell "
                 f"(root seed {res['seed']}); {res['baseline']} does not depend on α₁", fontsize=11)
    return fig
