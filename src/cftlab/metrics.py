"""Headline metrics of a run (issue: foundation, item 5), computed from a result Dataset.

Settling times are "the first recorded time after which the quantity stays below the tolerance
until the end"; ``None`` means it never settled within the horizon. Resolution = ``record_every``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import xarray as xr
from numpy.typing import NDArray

__all__ = ["comparison_metrics", "learning_metrics", "observer_convergence_time", "settle_time", "summary",
           "tracking_time"]


def settle_time(t: NDArray[np.float64], err: NDArray[np.float64], tol: float) -> float | None:
    """First ``t[k]`` such that ``err[j] < tol`` for every ``j >= k``; None if ``err[-1] >= tol``."""
    err = np.asarray(err, dtype=float)
    bad = np.flatnonzero(~(err < tol))
    if bad.size == 0:
        return float(t[0])
    k = bad[-1] + 1
    return None if k >= len(t) else float(t[k])


def _max_abs(da: xr.DataArray) -> NDArray[np.float64]:
    dims = [d for d in da.dims if d != "time"]
    return np.abs(da).max(dim=dims).values


def observer_convergence_time(ds: xr.Dataset, tol: float = 1e-2,
                              quantities: tuple[str, ...] = ("x", "v", "a")) -> float | None:
    """Time after which ``max_i |x~_i|`` (and ``|v~_i|``, ``|a~_i|`` as listed) stay below ``tol``."""
    err = np.max([_max_abs(ds[f"{q}tilde"]) for q in quantities], axis=0)
    return settle_time(ds["time"].values, err, tol)


def tracking_time(ds: xr.Dataset, band: float = 0.1) -> float | None:
    """Time after which every component of every ``e_i = q_i - r_i - x_{0,k}`` stays within ``±band``."""
    return settle_time(ds["time"].values, _max_abs(ds["e"]), band)


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def summary(ds: xr.Dataset, observer_tol: float = 1e-2, band: float = 0.1, fine_band: float = 0.01,
            after: float = 5.0) -> dict[str, Any]:
    """Dictionary of headline metrics (JSON-ready: floats or None)."""
    t = ds["time"].values
    late = t >= after
    tau = np.abs(ds["tau"].values)
    out: dict[str, Any] = {
        "observer_time_x": observer_convergence_time(ds, observer_tol, ("x",)),
        "observer_time_v": observer_convergence_time(ds, observer_tol, ("v",)),
        "observer_time_a": observer_convergence_time(ds, observer_tol, ("a",)),
        "observer_time": observer_convergence_time(ds, observer_tol),
        "observer_tol": observer_tol,
        "tracking_time": tracking_time(ds, band),
        "tracking_band": band,
        "tracking_time_fine": tracking_time(ds, fine_band),
        "tracking_band_fine": fine_band,
        "final_time": float(t[-1]),
        "control": str(ds.attrs.get("sampling", "continuous")),   # the controller's rate (docs/model.md §13)
        "plant": str(ds.attrs.get("plant", "cftlab")),            # the true plant: cftlab's or MuJoCo's
        "final_max_abs_e": float(np.abs(ds["e"].isel(time=-1)).max()),
        "final_max_abs_ed": float(np.abs(ds["ed"].isel(time=-1)).max()),
        "final_max_abs_xtilde": float(np.abs(ds["xtilde"].isel(time=-1)).max()),
        "peak_abs_tau": float(tau.max()),
        "peak_abs_tau_after": float(tau[late].max()) if late.any() else None,
        "after": after,
        # settled: every |e_i| inside the band from some time on until the end of the run
        "settled": tracking_time(ds, band) is not None,
    }
    if "varpi" in ds:   # a controller with an adaptive bound (HFNA's varpi_hat)
        out["final_varpi_max"] = float(ds["varpi"].isel(time=-1).max())
    out = {k: _clean(v) for k, v in out.items()}
    if "event_t0" in ds.attrs:
        import json

        out["event_labels"] = json.loads(ds.attrs["event_labels"])
        out["index_base"] = int(ds.attrs.get("index_base", 0))
        out["intervals"] = interval_metrics(ds, observer_tol, band, fine_band)
    return out


def interval_metrics(ds: xr.Dataset, observer_tol: float = 1e-2, band: float = 0.1,
                     fine_band: float = 0.01) -> list[dict[str, Any]]:
    """Per interval of the events (docs/model.md §12): the active events, the graph assumptions, max |e| and
    max |x̃| at the interval's end, the times to re-settle into ±band and ±fine_band after the interval starts
    (None: not within the interval), and the clusters whose observer has not converged (max |x̃|, |ṽ|, |ã| of
    their robots over the interval's last tenth above ``observer_tol``)."""
    import json

    t = ds["time"].values
    e = np.abs(ds["e"].values).max(axis=(1, 2))
    obs = np.max([np.abs(ds[k].values).max(axis=2) for k in ("xtilde", "vtilde", "atilde")], axis=0)   # (T, N)
    cl = ds["cluster"].values
    labels = json.loads(ds.attrs["event_labels"])
    starts = np.atleast_1d(ds.attrs["event_starts"])
    base = int(ds.attrs.get("index_base", 0))
    active = json.loads(ds.attrs["event_active"])
    assume = json.loads(ds.attrs["event_assumptions"])
    out = []
    for k, (a, b) in enumerate(zip(np.atleast_1d(ds.attrs["event_t0"]), np.atleast_1d(ds.attrs["event_t1"]),
                                   strict=True)):
        last = k == len(active) - 1
        m = (t >= a) & ((t <= b) if last else (t < b))
        if not m.any():
            continue
        idx = np.flatnonzero(m)
        tt, ee = t[idx], e[idx]
        tail = idx[tt >= a + 0.9 * (tt[-1] - a)]
        bad = sorted({int(c) for c in np.unique(cl) if obs[np.ix_(tail, np.flatnonzero(cl == c))].max() > observer_tol})
        prev = set(active[k - 1]) if k else set()
        out.append({"t0": float(a), "t1": float(b), "events": [labels[j] for j in active[k]],
                    "changes": [f"+E{j + base}" for j in active[k] if j not in prev and starts[j] == a]
                    + [f"-E{j + base}" for j in sorted(prev - set(active[k]))],
                    "assumptions": assume[k] or "ok", "max_abs_e_end": float(ee[-1]),
                    "max_abs_xtilde_end": float(np.abs(ds["xtilde"].values[idx[-1]]).max()),
                    "resettle_time": _resettle(tt, ee, a, band), "resettle_band": band,
                    "resettle_time_fine": _resettle(tt, ee, a, fine_band), "resettle_band_fine": fine_band,
                    "observer_not_converged": bad})
    return out


def _resettle(tt: NDArray[np.float64], ee: NDArray[np.float64], a: float, band: float) -> float | None:
    """Time after ``a`` from which ``ee`` stays within ``band`` to the end of the samples (None: never)."""
    out_band = np.flatnonzero(ee > band)
    if out_band.size == 0:
        return 0.0
    if out_band[-1] + 1 < ee.size:
        return float(tt[out_band[-1] + 1] - a)
    return None


def comparison_metrics(ds: xr.Dataset, band: float = 0.1, after: float = 5.0,
                       observer_tol: float = 1e-2) -> dict[str, Any]:
    r"""The measured version of the paper's Table 3 for one run.

    * ``tracking_time``: entry into ±band (stays until the end);
    * ``final_error``: max |e_i| at the end;
    * ``rms_error_after``: RMS of all e_i over t >= ``after``;
    * ``peak_torque``: max |tau|;
    * ``control_energy``: :math:`\int_0^T\sum_i\|\tau_i\|^2dt` (trapezoid on the recorded samples);
    * ``chattering``: total variation of tau per second per robot after ``after``,
      :math:`\frac{1}{N(T-t_a)}\sum_{t_k\ge t_a}\sum_{i,j}|\tau_{ij}(t_{k+1})-\tau_{ij}(t_k)|` (on the recorded
      samples, so it depends on ``record_every``);
    * ``observer_time``: observer convergence time at ``observer_tol``.
    """
    t = ds["time"].values
    tau = ds["tau"].values
    e = ds["e"].values
    late = t >= after
    N = tau.shape[1]
    span = t[-1] - max(after, t[0])
    energy = float(np.trapezoid((tau**2).sum(axis=(1, 2)), t))
    tv = np.abs(np.diff(tau[late], axis=0)).sum() if late.sum() > 1 else np.nan
    out = {
        "tracking_time": tracking_time(ds, band),
        "final_error": float(np.abs(e[-1]).max()),
        "rms_error_after": float(np.sqrt(np.mean(e[late] ** 2))) if late.any() else None,
        "peak_torque": float(np.abs(tau).max()),
        "control_energy": energy,
        "chattering": float(tv / (N * span)) if span > 0 else None,
        "observer_time": observer_convergence_time(ds, observer_tol),
    }
    return {k: _clean(v) for k, v in out.items()}


def learning_metrics(ds: xr.Dataset, after: float = 5.0, window: float = 5.0) -> dict[str, Any]:
    r"""The quantities behind the learning claims of Figs. 9-11 (``cftlab study learning``, docs/claims.md).

    * ``rms_error_after``: RMS of all :math:`e_i` over :math:`t\ge` ``after``;
    * ``peak_torque``: max :math:`|\tau|` over the whole run (transient included; on the recorded samples);
    * ``rms_F_after``, ``rms_eps_after``: RMS of the lumped uncertainty :math:`F_i` and of the network's
      residual :math:`\varepsilon_i=F_i-\hat K_i^{\mathsf T}\varphi_i` over :math:`t\ge` ``after``, and
      ``eps_ratio`` = their ratio (1 without compensation, and for a controller that records no ``eps``);
    * ``varpi_growth``: the largest relative growth over the robots of :math:`\hat\varpi_i` over the last
      ``window`` seconds, :math:`\max_i(\hat\varpi_i(T)-\hat\varpi_i(T-w))/\hat\varpi_i(T-w)`
      (None when :math:`\hat\varpi\equiv0`), and ``varpi_final_max``, ``khat_final_max`` (max over robots of
      :math:`\hat\varpi_i(T)`, :math:`\|\hat K_i(T)\|_F`);
    * ``chattering``: as in :func:`comparison_metrics`.
    """
    t = ds["time"].values
    late = t >= after
    F = ds["F"].values[late]
    eps = ds["eps"].values[late] if "eps" in ds else F   # no learned part: eps = F
    rms_f = float(np.sqrt(np.mean(F**2))) if late.any() else math.nan
    rms_eps = float(np.sqrt(np.mean(eps**2))) if late.any() else math.nan
    growth = vfin = None
    if "varpi" in ds:
        v = ds["varpi"].values.astype(float)
        j = int(np.searchsorted(t, t[-1] - window - 1e-9))
        vfin = float(v[-1].max())
        if np.abs(v[j]).max() > 0:
            with np.errstate(divide="ignore", invalid="ignore"):
                g = (v[-1] - v[j]) / np.abs(v[j])
            growth = float(np.nanmax(np.where(v[j] != 0, g, np.nan)))
    if "Khat_norm" in ds:
        kfin = float(ds["Khat_norm"].isel(time=-1).max())
    elif "Khat" in ds:
        kfin = float(np.sqrt((ds["Khat"].isel(time=-1) ** 2).sum(("neuron", "axis"))).max())
    else:
        kfin = None
    cm = comparison_metrics(ds, after=after)
    out = {"rms_error_after": cm["rms_error_after"], "peak_torque": cm["peak_torque"],
           "rms_F_after": rms_f, "rms_eps_after": rms_eps,
           "eps_ratio": rms_eps / rms_f if rms_f > 0 else math.nan, "varpi_growth": growth,
           "varpi_final_max": vfin, "khat_final_max": kfin, "chattering": cm["chattering"],
           "tracking_time": cm["tracking_time"], "after": after, "window": window}
    return {k: _clean(v) for k, v in out.items()}
