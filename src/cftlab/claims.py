r"""The paper's claims (Figs. 5-11 and the text), measured: ``cftlab claims``, the claims table of docs/claims.md.

Each claim is measured in two regimes, the packaged ``paper`` scenario (the paper's gains) and
``paper-learning`` (designed gains, docs/model.md §6.7). Both run ``hfna`` and ``ft-no-compensation``,
recorded at every step and averaged over the seeds. A claim counts as *reproduced* when its measured
criterion holds; the criteria are written in :data:`CRITERIA`. Nothing here is a stored number: the
table is computed on every call.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["CRITERIA", "REGIMES", "claims_table", "markdown", "measure"]

REGIMES = ("paper", "paper-learning")
KINDS = ("hfna", "ft-no-compensation")
CRITERIA = {
    "observer": "max over seeds of the observer settling time (max |x̃|, |ṽ|, |ã| < 1e-2) <= T_e (eq. (15))",
    "band": "every seed: all |e_i| inside ±0.1 rad for good by 4.5 s (Fig. 7)",
    "error": "mean RMS e after 5 s, hfna / ft-no-compensation <= 0.5 (Fig. 11, text)",
    "smooth": "mean torque total variation per second and robot after 5 s, hfna / ft-no-compensation <= 0.9 "
              "(Fig. 11)",
    "eps": "RMS ε over the last 5 s <= 0.05 RMS F and <= 0.5 of RMS ε over 5-10 s (Fig. 10: ε -> 0)",
    "khat": "max over seeds and robots of ||K̂_i||_F within the last 5 s <= 1.01 x its max before (no upward "
            "drift; Fig. 9)",
    "varpi": "max over seeds and robots of the growth of ϖ̂_i over the last 5 s < 1 % (Fig. 9)",
}


def _window_rms(ds: Any, name: str, t0: float, t1: float) -> float:
    t = ds["time"].values
    m = (t >= t0) & (t <= t1)
    return float(np.sqrt(np.mean(ds[name].values[m] ** 2)))


def _khat_peaks(ds: Any, window: float = 5.0) -> tuple[float, float]:
    """max over robots of ||K_hat_i||_F before and within the last ``window`` seconds."""
    t = ds["time"].values
    k = ds["Khat_norm"].values.astype(float)
    j = int(np.searchsorted(t, t[-1] - window - 1e-9))
    return float(k[:j].max()), float(k[j:].max())


def measure(regime: str, seeds: Sequence[int], progress: bool = False) -> dict[str, Any]:
    """Run one regime's two controllers over ``seeds``; the per-seed metrics the claims are judged on."""
    from .bounds import observer_time
    from .config import load_scenario
    from .metrics import learning_metrics, summary
    from .simulation import simulate_batch

    sc = load_scenario(regime)
    out: dict[str, Any] = {"T_e": observer_time(sc), "t_end": sc.simulation.t_end}
    for kind in KINDS:
        rs = simulate_batch(sc.with_overrides({"controller.kind": kind}), list(seeds),
                            record_every=sc.simulation.dt, progress=progress)
        rows = []
        for r in rs:
            ds = r.ds
            row = {**learning_metrics(ds), "observer_time": summary(ds)["observer_time"],
                   "rms_eps_5_10": _window_rms(ds, "eps", 5.0, 10.0),
                   "rms_eps_last": _window_rms(ds, "eps", sc.simulation.t_end - 5.0, sc.simulation.t_end),
                   "rms_F_last": _window_rms(ds, "F", sc.simulation.t_end - 5.0, sc.simulation.t_end)}
            if "Khat_norm" in ds and kind == "hfna":
                row["khat_peak_early"], row["khat_peak_late"] = _khat_peaks(ds)
            rows.append(row)
        out[kind] = rows
    return out


def _mean(rows: list[dict[str, Any]], key: str) -> float:
    return float(np.mean([r[key] for r in rows]))


def _verdict(ok: bool) -> str:
    return "reproduced" if ok else "not reproduced"


def claims_table(seeds: Sequence[int] = (0, 1, 2, 3, 4), progress: bool = False) -> list[dict[str, str]]:
    """One row per claim and regime: ``claim, figure, regime, measured, verdict, criterion``."""
    rows: list[dict[str, str]] = []
    for regime in REGIMES:
        m = measure(regime, seeds, progress)
        h, f = m["hfna"], m["ft-no-compensation"]

        def add(key: str, claim: str, fig: str, measured: str, ok: bool, regime: str = regime) -> None:
            rows.append({"claim": claim, "figure": fig, "regime": regime, "measured": measured,
                         "verdict": _verdict(ok), "criterion": CRITERIA[key]})

        obs = [r["observer_time"] for r in h]
        obs_max = max(o if o is not None else np.inf for o in obs)
        add("observer", f"observer converges within T_e = {m['T_e']:.3f} s", "eq. (15), Figs. 6, 8",
            f"settles by {obs_max:.3f} s (max over seeds)", obs_max <= m["T_e"])
        tt = [r["tracking_time"] for r in h]
        tmax = max(x if x is not None else np.inf for x in tt)
        add("band", "all |e_i| within ±0.1 by about 4.5 s", "Fig. 7",
            f"by {tmax:.2f} s (max over seeds)" if np.isfinite(tmax) else "not every seed settles", tmax <= 4.5)
        eh, ef = _mean(h, "rms_error_after"), _mean(f, "rms_error_after")
        add("error", "compensation gives a smaller tracking error", "Fig. 11, text",
            f"RMS e after 5 s {eh:.2e} vs {ef:.2e} rad without (ratio {eh / ef:.3g})", eh / ef <= 0.5)
        ch, cf = _mean(h, "chattering"), _mean(f, "chattering")
        add("smooth", "compensation gives a smoother torque", "Fig. 11",
            f"TV(τ) {ch:.3g} vs {cf:.3g} N·m/s per robot without (ratio {ch / cf:.3g}); peak |τ| "
            f"{_mean(h, 'peak_torque'):.0f} vs {_mean(f, 'peak_torque'):.0f} N·m", ch / cf <= 0.9)
        e_last, e_mid, F_last = _mean(h, "rms_eps_last"), _mean(h, "rms_eps_5_10"), _mean(h, "rms_F_last")
        add("eps", "the approximation error ε_i converges to 0", "Fig. 10",
            f"RMS ε {e_mid:.3g} (5-10 s), {e_last:.3g} (last 5 s) N·m; RMS F {F_last:.3g} N·m",
            e_last <= 0.05 * F_last and e_last <= 0.5 * e_mid)
        k0, k1 = max(r["khat_peak_early"] for r in h), max(r["khat_peak_late"] for r in h)
        add("khat", "K̂_i stays bounded", "Fig. 9", f"max ||K̂_i||_F {k0:.3g} before the last 5 s, {k1:.3g} "
            "within them (max over seeds and robots)", bool(np.isfinite(k1) and k1 <= 1.01 * k0))
        vg = max(r["varpi_growth"] for r in h)
        add("varpi", "ϖ̂_i stays bounded", "Fig. 9",
            f"max ϖ̂_i at the end {max(r['varpi_final_max'] for r in h):.3g}, growth over the last 5 s "
            f"{100 * vg:.2g} % (max over seeds and robots)", vg < 0.01)
    return rows


def markdown(rows: list[dict[str, str]]) -> str:
    """The claims table as Markdown (docs/claims.md)."""
    lines = ["| claim | source | regime | measured | verdict |", "|---|---|---|---|---|"]
    for r in rows:
        cells = [r["claim"], r["figure"], f"`{r['regime']}`", r["measured"], f"**{r['verdict']}**"]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines)
