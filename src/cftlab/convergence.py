r"""Convergence evidence for one run: the same scenario and seed again with a tighter tolerance or a smaller step.

``convergence(sc, seed)`` runs the scenario as given and a refined run: an adaptive integrator with
``rtol`` and ``atol`` divided by ``factor``, a fixed step with ``dt`` divided by ``factor`` (default 10 for
both). Both record on a fine grid (``record_every``, default 1 ms when it divides the step),
so settling times resolve to it. It reports every headline metric of both runs, with their absolute
and relative change, and the largest difference of :math:`e_i(t)` over the run. The criteria of
docs/numerics.md are checked: metrics change by < 1 % (or by less than :data:`ABS_FLOOR`), times by
< 2 ms, and :math:`\max_t|e_i(t)-e_i^{\rm refined}(t)|` < :data:`E_TOL` (1e-3 rad) over the whole run, so
that the figures of the transient are converged too, not only the final numbers. ``reasons`` lists every
criterion that failed, in words. A metric whose exact value is 0 (:data:`ZERO_METRICS`: the observer's final
error, 0 once it has settled on leaders it models exactly) has no relative change to test: what is computed is
a floor the method leaves (it scales as h² for rkc10, RK4 and Heun alike, docs/numerics.md). It also passes when
both runs put it below :data:`ZERO_FLOOR`, 0.1 % of the observer's settling tolerance; before the observer
has settled (a short run) the ordinary rule applies.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["ABS_FLOOR", "E_TOL", "METRICS", "TIME_METRICS", "ZERO_FLOOR", "ZERO_METRICS", "convergence", "tightened"]

ABS_FLOOR = 1e-6   # rad, rad/s, N m: a change below it passes
E_TOL = 1e-3       # rad (m for prismatic joints): the largest change of e(t) over the run that passes
ZERO_METRICS = ("final_max_abs_xtilde",)   # exact value 0: judged by its size, not by its change
ZERO_FLOOR = 1e-5  # rad: 0.1 % of the observer's settling tolerance 1e-2 (metrics.summary's observer_tol)

TIME_METRICS = ("observer_time", "observer_time_x", "observer_time_v", "tracking_time", "tracking_time_fine")
METRICS = (*TIME_METRICS, "final_max_abs_e", "final_max_abs_ed", "final_max_abs_xtilde", "peak_abs_tau",
           "peak_abs_tau_after", "final_varpi_max")


def tightened(s: Any, factor: float) -> dict[str, Any]:
    """Overrides dividing ``rtol`` and ``atol`` (every block of it) of the simulation table ``s`` by ``factor``."""
    atol = {k: v / factor for k, v in s.atol.items()} if isinstance(s.atol, dict) else s.atol / factor
    return {"simulation.rtol": s.rtol / factor, "simulation.atol": atol}


def _grid(sc: Any, record_every: float | None, steps: list[float]) -> float:
    """The fine record grid: ``record_every`` if given, else 1 ms when it is a whole multiple of every step."""
    if record_every is not None:
        return float(record_every)
    fine = min(1e-3, sc.simulation.record_every)
    for h in steps:
        k = round(fine / h)
        if k < 1 or abs(k * h - fine) > 1e-9 * fine:
            return float(sc.simulation.record_every)
    return fine


def convergence(scenario: Any, seed: int | None = None, factor: float | None = None,
                record_every: float | None = None, progress: bool = False) -> dict[str, Any]:
    """Run ``scenario`` and its refinement; returns ``{"base", "refined", "metrics", "max_abs_de", "passed", ...}``.

    Parameters
    ----------
    scenario : Scenario or str
    seed : int, optional
        Default: the scenario's ``simulation.seed``.
    factor : float, optional
        Tolerance divisor (adaptive) or step divisor (fixed step; must give a step that still divides ``t_end``),
        default 10 for both.
    record_every : float, optional
        Recording interval of both runs (default 1 ms when possible).
    """
    from .config import load_scenario
    from .simulation import simulate

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    s = sc.simulation
    seed = s.seed if seed is None else int(seed)
    if s.adaptive:
        f = 10.0 if factor is None else float(factor)
        refine = tightened(s, f)
        what = {"kind": "tolerance", "base": {"rtol": s.rtol, "atol": s.atol},
                "refined": {"rtol": refine["simulation.rtol"], "atol": refine["simulation.atol"]}}
        steps: list[float] = []
    else:
        f = 10.0 if factor is None else float(factor)
        refine = {"simulation.dt": s.dt / f}
        what = {"kind": "step", "base": {"dt": s.dt}, "refined": {"dt": s.dt / f}}
        steps = [s.dt, s.dt / f]
    if not (f > 1 and math.isfinite(f)):
        from .errors import ConfigError

        raise ConfigError(f"factor = {factor}: expected a number > 1")
    rec = _grid(sc, record_every, steps)
    base_sc = sc.with_overrides({"simulation.record_every": rec})
    ref_sc = base_sc.with_overrides(refine)
    a = simulate(base_sc, seed, progress=progress)
    b = simulate(ref_sc, seed, progress=progress)
    sa, sb = a.summary(), b.summary()
    rows = []
    ok = True
    reasons: list[str] = []
    for m in METRICS:
        if m not in sa and m not in sb:   # a metric of another controller (final_varpi_max: HFNA's varpi_hat)
            continue
        va, vb = sa.get(m), sb.get(m)
        if va is None and vb is None:
            rows.append({"metric": m, "base": None, "refined": None, "abs_change": 0.0, "rel_change": 0.0,
                         "passed": True})
            continue
        if va is None or vb is None:
            rows.append({"metric": m, "base": va, "refined": vb, "abs_change": None, "rel_change": None,
                         "passed": False})
            ok = False
            reasons.append(f"{m} is {'never reached' if va is None else f'{va:.4g}'} in the base run and "
                           f"{'never reached' if vb is None else f'{vb:.4g}'} in the refined one")
            continue
        d = abs(float(va) - float(vb))
        rel = d / abs(float(vb)) if vb else (0.0 if d == 0 else math.inf)
        if m in TIME_METRICS:
            passed = d < 2e-3 + 1e-12
        else:
            passed = rel < 0.01 or d < ABS_FLOOR or (m in ZERO_METRICS and max(abs(va), abs(vb)) < ZERO_FLOOR)
        ok = ok and passed
        if not passed:
            reasons.append(f"{m} changes by {d * 1e3:.3g} ms (limit 2 ms)" if m in TIME_METRICS else
                           f"{m} changes by {rel:.2%} (limit 1 %)")
        rows.append({"metric": m, "base": va, "refined": vb, "abs_change": d, "rel_change": rel, "passed": passed})
    ea = a.ds["e"].values.astype(float)
    eb = b.ds["e"].values.astype(float)
    de = float(np.abs(ea - eb).max())
    t_worst = float(a.ds["time"].values[int(np.abs(ea - eb).max(axis=(1, 2)).argmax())])
    if not de < E_TOL:
        ok = False
        reasons.append(f"max |Δe(t)| = {de:.3g} rad at t = {t_worst:g} s (limit {E_TOL:g} rad)")
    cost = {"base_wall_s": float(a.ds.attrs["wall_time_s"]), "refined_wall_s": float(b.ds.attrs["wall_time_s"])}
    for key in ("steps_accepted", "steps_rejected", "rhs_evaluations"):
        if key in a.ds.attrs:
            cost[f"base_{key}"] = int(a.ds.attrs[key])
            cost[f"refined_{key}"] = int(b.ds.attrs[key])
    return {"scenario": sc.name, "seed": seed, "integrator": s.integrator, "refinement": what, "factor": f,
            "record_every": rec, "metrics": rows, "max_abs_de": de, "max_abs_de_at": t_worst, "cost": cost,
            "criteria": f"metrics change < 1 % (or < {ABS_FLOOR:g} in absolute terms), times < 2 ms, "
                        f"or for {', '.join(ZERO_METRICS)} (exact value 0) < {ZERO_FLOOR:g} in both runs; "
                        f"max |Δe(t)| < {E_TOL:g} rad",
            "passed": bool(ok), "reasons": reasons}
