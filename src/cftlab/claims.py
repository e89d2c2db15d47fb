r"""The paper's claims (Figs. 5-11 and the text) as statements of probability: ``cftlab claims`` (docs/claims.md).

Each claim is measured in two regimes, the packaged ``paper`` scenario (the paper's gains) and ``paper-learning``
(designed gains, docs/model.md §6.7), over ``N`` samples of a documented uncertainty distribution. A sample
draws, from its seed (:func:`cftlab.sweep.sample_seeds`):

* the initial state, uniformly from ``initial.q`` and ``initial.qd`` (``numpy.random.default_rng(seed)``, as
  every run does);
* the nominal model's error, the disturbance's phases and the graph's weights from the scenario's
  ``[uncertainty]`` table (:class:`cftlab.config.schema.UncertaintyCfg`; ``numpy.random.default_rng([seed, 1])``,
  a stream of its own), within Assumptions 1-2 (:func:`perturbation`).

On that perturbed system :func:`sample_task` runs every controller variant a claim is judged against
(:data:`VARIANTS`) and reduces each run, at full recorded resolution, to the numbers of :data:`CRITERIA`. Each
claim's criterion is then evaluated per sample; ``k`` of ``N`` samples meet it. The success probability gets a
95 % Wilson score interval (:func:`wilson`; :func:`clopper_pearson` is the exact alternative), and the verdict
(:func:`verdict`) is *reproduced* when the interval's lower end is at least :data:`THRESHOLD` (the claim holds on
at least 90 % of the distribution), *not reproduced* when its upper end is below it, else *inconclusive*.

Labels say what a verdict rests on:

* *holds by design*: the criterion is enforced by a designed mechanism of the regime (the projection of
  :math:`\hat K` onto :math:`\|\hat K\|_F\le K_{\max}`; the leakage of :math:`\hat\varpi`), named in the row;
* every comparison names its baseline, and is also made against the fair ones: the robust term alone with the
  matched gain :math:`\beta+\max\hat\varpi` (this sample's), with the paper's :math:`\beta=50`, and the
  ablations :math:`\alpha_1=0` (no learning) and :math:`\alpha_2=0` (no adaptive bound);
* a verdict that rests on the tanh boundary layer (a [D] substitution for the paper's sign, docs/model.md §10)
  says so, and the same criterion with the exact sign in both controllers is given beside it.

The samples are a seeded, resumable sweep per regime (:func:`cftlab.sweep.run_sweep` with ``task``), on local
processes or a Dask scheduler; the numbers do not depend on either.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["CONFIDENCE", "CRITERIA", "INTERVAL", "REGIMES", "THRESHOLD", "VARIANTS", "claims_by_size",
           "claims_table", "clopper_pearson", "markdown", "perturbation", "plot_sizes", "sample_task", "size_task",
           "verdict", "wilson"]

REGIMES = ("paper", "paper-learning")
THRESHOLD = 0.9      # a claim is reproduced when it holds on at least this fraction of the distribution
CONFIDENCE = 0.95
INTERVAL = "Wilson score"
PAPER_BETA = 50.0    # the paper's robust gain (eq. (6))
AFTER = 5.0          # s: the windows of the steady-state metrics (learning_metrics)
BAND_BY = 4.5        # s: Fig. 7's entry into ±0.1
ERROR_RATIO = 0.5    # "smaller tracking error": RMS e ratio at most this
SMOOTH_RATIO = 0.9   # "smoother torque": TV(tau) ratio at most this
# the exact sign chatters at the step by construction: its runs use a fixed step (the scenario's if it has one)
EXACT_SIGN_STEP = {"simulation.integrator": "rk4", "simulation.dt": 5e-4}

CRITERIA = {
    "observer": "observer settling time (max |x̃|, |ṽ|, |ã| < 1e-2) <= T_e (eq. (15))",
    "band": f"all |e_i| inside ±0.1 rad for good by {BAND_BY} s (Fig. 7)",
    "error": f"RMS e after {AFTER:g} s, hfna / baseline <= {ERROR_RATIO} (Fig. 11, text)",
    "smooth": f"torque total variation per second and robot after {AFTER:g} s, hfna / baseline <= {SMOOTH_RATIO} "
              "(Fig. 11)",
    "eps": "RMS ε over the last 5 s <= 0.05 RMS F and <= 0.5 of RMS ε over 5-10 s (Fig. 10: ε -> 0)",
    "khat": "max over robots of ||K̂_i||_F within the last 5 s <= 1.01 x its max before (no upward drift; Fig. 9)",
    "varpi": "max over robots of the growth of ϖ̂_i over the last 5 s < 1 % (Fig. 9)",
}


def _hfna_table(sc: Any) -> Any:
    """The HFNA gains the claims are measured with: the controller table when the scenario chooses an HFNA kind,
    else its ``[controller.hfna]`` table (or HFNA's defaults), as the variants switch to it."""
    from .registry import CONTROLLERS

    if CONTROLLERS[sc.controller.kind].table == "hfna":
        return sc.controller
    return sc.with_overrides({"controller.kind": "hfna"}).controller


def _variants(sc: Any) -> dict[str, dict[str, Any]]:
    """The controller variants of one regime: name -> overrides (``matched`` is filled per sample)."""
    c = _hfna_table(sc)
    beta = float(np.max(np.atleast_1d(c.beta)))
    v: dict[str, dict[str, Any]] = {
        "hfna": {"controller.kind": "hfna"},
        "designed": {"controller.kind": "ft-no-compensation"},
        "matched": {"controller.kind": "ft-no-compensation"},          # beta + max varpi_hat of this sample
        "paper_beta": {"controller.kind": "ft-no-compensation", "controller.beta": PAPER_BETA},
        "alpha1_0": {"controller.kind": "hfna", "controller.alpha1": 0.0},
        "alpha2_0": {"controller.kind": "hfna", "controller.alpha2": 0.0},
        "sign_hfna": {"controller.kind": "hfna", "controller.sign": "sign"},
        "sign_designed": {"controller.kind": "ft-no-compensation", "controller.sign": "sign"},
    }
    if beta == PAPER_BETA and np.ndim(c.beta) == 0:
        del v["paper_beta"]      # the designed baseline is the paper's gain
    if c.sign == "sign":
        del v["sign_hfna"], v["sign_designed"]
    return v


VARIANTS = ("hfna", "designed", "matched", "paper_beta", "alpha1_0", "alpha2_0", "sign_hfna", "sign_designed")
SIZE_VARIANTS = ("hfna", "matched", "sign_hfna", "sign_designed")     # the success-rate-against-size figure


# ---------------------------------------------------------------------------------------------- intervals
def wilson(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    r"""Wilson score interval of a binomial proportion :math:`k/n`:
    :math:`\big(\hat p+\tfrac{z^2}{2n}\pm z\sqrt{\hat p(1-\hat p)/n+z^2/(4n^2)}\big)/(1+z^2/n)`,
    :math:`z=\Phi^{-1}(\tfrac{1+c}{2})` (Wilson 1927)."""
    from scipy.stats import norm

    if not (n >= 1 and 0 <= k <= n):
        raise ValueError(f"wilson: k = {k}, n = {n}: expected 0 <= k <= n, n >= 1")
    z = float(norm.ppf((1 + confidence) / 2))
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (0.0 if k == 0 else max(0.0, mid - half)), (1.0 if k == n else min(1.0, mid + half))


def clopper_pearson(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    r"""Clopper-Pearson ("exact") interval: the :math:`\tfrac{1-c}{2}` and :math:`\tfrac{1+c}{2}` quantiles of
    :math:`\mathrm{Beta}(k, n-k+1)` and :math:`\mathrm{Beta}(k+1, n-k)` (0 and 1 at the ends)."""
    from scipy.stats import beta

    if not (n >= 1 and 0 <= k <= n):
        raise ValueError(f"clopper_pearson: k = {k}, n = {n}: expected 0 <= k <= n, n >= 1")
    a = (1 - confidence) / 2
    lo = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a, k + 1, n - k))
    return lo, hi


def verdict(lo: float, hi: float, threshold: float = THRESHOLD) -> str:
    """*reproduced* when the interval's lower end is at least ``threshold``, *not reproduced* when its upper end is
    below it, else *inconclusive*."""
    if lo >= threshold:
        return "reproduced"
    if hi < threshold:
        return "not reproduced"
    return "inconclusive"


# ---------------------------------------------------------------------------------------------- the draw
def perturbation(sc: Any, seed: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """The overrides of one sample's draw and the drawn values: ``(overrides, drawn)``.

    With ``rng = numpy.random.default_rng([seed, 1])``, in this order: per key of ``nominal_ratio`` (sorted) one
    ratio per robot, ``nominal.key = ratio x true.key``; one phase offset per axis added to ``disturbance.phase``;
    one factor per intra-cluster edge, per group of inter-cluster edges from one cluster into one robot (zero sums
    kept: Assumption 2) and per pinning gain. ``initial.q``, ``initial.qd`` are stretched by ``scale`` about their
    centres (the state itself is drawn by the run from ``default_rng(seed)``). No ``[uncertainty]`` table: no
    overrides.
    """
    unc = sc.uncertainty
    if unc is None:
        return {}, {}
    rng = np.random.default_rng([int(seed), 1])
    over: dict[str, Any] = {}
    drawn: dict[str, Any] = {}
    N = sc.graph.n_robots
    true = sc.robots.true.model_dump()
    for key in sorted(unc.nominal_ratio):
        lo, hi = unc.scaled(*unc.nominal_ratio[key])
        r = rng.uniform(lo, hi, size=N)
        t = np.broadcast_to(np.asarray(true[key], float), (N,))
        over[f"robots.nominal.{key}"] = [float(x) for x in r * t]
        drawn[f"nominal_ratio.{key}"] = [float(x) for x in r]
    if sc.disturbance.kind != "none":
        lo, hi = unc.scaled(*unc.disturbance_phase)
        dphi = rng.uniform(lo, hi, size=len(sc.disturbance.phase))
        over["disturbance.phase"] = [float(p + d) for p, d in zip(sc.disturbance.phase, dphi, strict=True)]
        drawn["disturbance_phase"] = [float(x) for x in dphi]
    lo, hi = unc.scaled(*unc.edge_weight)
    g = sc.graph
    cluster = {}
    for k, members in enumerate(g.clusters):
        for i in members:
            cluster[int(i)] = k
    groups: dict[tuple[int, ...], float] = {}
    edges = []
    for j, i, a in g.edges:
        key = (int(i), int(j)) if cluster[int(i)] == cluster[int(j)] else (int(i), -1 - cluster[int(j)])
        if key not in groups:
            groups[key] = float(rng.uniform(lo, hi))
        edges.append([int(j), int(i), float(a) * groups[key]])
    pin = [[int(i), float(b) * float(rng.uniform(lo, hi))] for i, b in g.pinning]
    over["graph.edges"] = edges
    over["graph.pinning"] = pin
    drawn["edge_factor_range"] = [min(groups.values(), default=1.0), max(groups.values(), default=1.0)]
    for name in ("q", "qd"):
        v = getattr(sc.initial, name)
        if not sc.initial.explicit(name):
            over[f"initial.{name}"] = list(unc.scaled(float(v[0]), float(v[1])))
    return over, drawn


# ---------------------------------------------------------------------------------------------- one sample
def _window_rms(t: np.ndarray, x: np.ndarray, t0: float, t1: float) -> float:
    m = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    return float(np.sqrt(np.mean(x[m].astype(float) ** 2)))


def _reduce(ds: Any, full: bool) -> dict[str, Any]:
    """One run reduced to the numbers the criteria use (learning_metrics, and for ``full`` the observer time, the
    ε windows, the K̂ peaks and the largest ϖ̂)."""
    from .metrics import learning_metrics, observer_convergence_time

    m = learning_metrics(ds, after=AFTER, window=5.0)
    out = {k: m[k] for k in ("rms_error_after", "chattering", "peak_torque", "eps_ratio", "varpi_growth",
                             "tracking_time")}
    if "varpi" in ds:
        out["varpi_max"] = float(ds["varpi"].values.max())
    if full:
        t = ds["time"].values
        T = float(t[-1])
        out["observer_time"] = observer_convergence_time(ds, 1e-2)
        out["rms_eps_5_10"] = _window_rms(t, ds["eps"].values, 5.0, 10.0)
        out["rms_eps_last"] = _window_rms(t, ds["eps"].values, T - 5.0, T)
        out["rms_F_last"] = _window_rms(t, ds["F"].values, T - 5.0, T)
        if "Khat_norm" in ds:
            k = ds["Khat_norm"].values.astype(float)
            j = int(np.searchsorted(t, T - 5.0 - 1e-9))
            out["khat_peak_early"], out["khat_peak_late"] = float(k[:j].max()), float(k[j:].max())
    return out


def _run(sc: Any, seed: int, over: dict[str, Any]) -> Any:
    from .simulation import simulate

    s = sc.with_overrides(over)
    rec = {"simulation.record_every": s.simulation.dt} if not s.simulation.adaptive else \
        {"simulation.record_every": 5e-4}
    return simulate(s.with_overrides(rec), seed, progress=False)


def _sample(sc: Any, seed: int, variants: Sequence[str]) -> dict[str, Any]:
    from .errors import SimulationDiverged

    over, drawn = perturbation(sc, seed)
    psc = sc.with_overrides(over) if over else sc
    vs = _variants(psc)
    out: dict[str, Any] = {"seed": int(seed)}
    for k, v in drawn.items():
        out[f"draw.{k}"] = v
    varpi_max = None
    for name in variants:
        if name not in vs:
            continue
        ov = dict(vs[name])
        if name == "matched":
            if varpi_max is None:
                out["matched.status"] = "hfna run failed"
                continue
            ov["controller.beta"] = float(np.max(np.atleast_1d(_hfna_table(psc).beta))) + varpi_max
            out["matched.beta"] = ov["controller.beta"]
        if name.startswith("sign_") and psc.simulation.adaptive:
            ov.update(EXACT_SIGN_STEP)
        try:
            r = _run(psc, seed, ov)
        except SimulationDiverged as exc:
            out[f"{name}.status"] = f"diverged: {exc}"
            continue
        out[f"{name}.status"] = "ok"
        for k, v in _reduce(r.ds, name == "hfna").items():
            out[f"{name}.{k}"] = v
        if name == "hfna":
            varpi_max = out.get("hfna.varpi_max", 0.0)
    return out


def sample_task(sc: Any, seed: int) -> dict[str, Any]:
    """One sample of ``cftlab claims``: the draw of :func:`perturbation` and every variant of :data:`VARIANTS`
    on it, as a flat dictionary ``{"variant.metric": value}`` (the task of :func:`cftlab.sweep.run_sweep`)."""
    return _sample(sc, seed, VARIANTS)


def size_task(sc: Any, seed: int) -> dict[str, Any]:
    """:func:`sample_task` with :data:`SIZE_VARIANTS` only (hfna, the matched baseline and the exact-sign pair):
    the samples of the success-rate-against-size figure."""
    return _sample(sc, seed, SIZE_VARIANTS)


# ---------------------------------------------------------------------------------------------- the claims
def _num(r: dict[str, Any], key: str) -> float | None:
    v = r.get(key)
    if v in (None, ""):
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _ratio(r: dict[str, Any], a: str, b: str, metric: str) -> float | None:
    x, y = _num(r, f"{a}.{metric}"), _num(r, f"{b}.{metric}")
    return None if x is None or not y else x / y


BASELINES = {   # variant -> how the table names it
    "designed": "ft-no-compensation, same β ({beta:g}{why})",
    "matched": "ft-no-compensation, matched β = {beta:g} + max ϖ̂ (per sample)",
    "paper_beta": f"ft-no-compensation, the paper's β = {PAPER_BETA:g}",
    "alpha1_0": "ablation: hfna with α1 = 0 (no learning)",
    "alpha2_0": "ablation: hfna with α2 = 0 (no adaptive bound ϖ̂)",
}


def _rules(sc: Any, T_e: float) -> list[dict[str, Any]]:
    """The claims of one regime: key, text, figure, the per-sample test and its labels."""
    c = _hfna_table(sc)
    beta = float(np.max(np.atleast_1d(c.beta)))
    why = ", the paper's" if beta == PAPER_BETA else ", chosen so that the robust term alone fails"
    tanh = c.sign == "tanh"
    cond = (f"the tanh boundary layer (controller.sign = tanh, width {c.boundary_layer:g}; a [D] substitution for "
            "the paper's sign, docs/model.md §10)") if tanh else None
    rules: list[dict[str, Any]] = [
        {"key": "observer", "claim": f"observer converges within T_e = {T_e:.3f} s", "figure": "eq. (15), Figs. 6, 8",
         "test": lambda r: None if "hfna.observer_time" not in r else
         (_num(r, "hfna.observer_time") is not None and _num(r, "hfna.observer_time") <= T_e + 1e-9),
         "value": lambda r: _num(r, "hfna.observer_time"), "unit": "s", "what": "observer settling time"},
        {"key": "band", "claim": f"all |e_i| within ±0.1 by about {BAND_BY:g} s", "figure": "Fig. 7",
         "test": lambda r: None if "hfna.status" not in r else
         (_num(r, "hfna.tracking_time") is not None and _num(r, "hfna.tracking_time") <= BAND_BY),
         "value": lambda r: _num(r, "hfna.tracking_time"), "unit": "s", "what": "entry into ±0.1"},
    ]
    variants = _variants(sc)
    for key, metric, thr, text in (("error", "rms_error_after", ERROR_RATIO, "compensation gives a smaller tracking "
                                    "error"), ("smooth", "chattering", SMOOTH_RATIO, "compensation gives a smoother "
                                               "torque")):
        for b in ("designed", "matched", "paper_beta", "alpha1_0", "alpha2_0"):
            if b not in variants:
                continue
            rule = {"key": key, "claim": text, "figure": "Fig. 11, text" if key == "error" else "Fig. 11",
                    "baseline": BASELINES[b].format(beta=beta, why=why), "baseline_variant": b,
                    "test": (lambda r, b=b, metric=metric, thr=thr: None if _ratio(r, "hfna", b, metric) is None
                             else _ratio(r, "hfna", b, metric) <= thr),
                    "value": lambda r, b=b, metric=metric: _ratio(r, "hfna", b, metric), "unit": "",
                    "what": f"{'RMS e' if key == 'error' else 'TV(τ)'} ratio hfna / baseline"}
            if key == "smooth" and tanh:
                rule["conditional_on"] = cond
                if b == "designed" and "sign_hfna" in variants:
                    rule["exact_sign"] = {
                        "test": lambda r, metric=metric, thr=thr: None
                        if _ratio(r, "sign_hfna", "sign_designed", metric) is None
                        else _ratio(r, "sign_hfna", "sign_designed", metric) <= thr,
                        "value": lambda r, metric=metric: _ratio(r, "sign_hfna", "sign_designed", metric),
                        "what": "the same ratio with the exact sign in both controllers"}
            rules.append(rule)
    rules.append({"key": "eps", "claim": "the approximation error ε_i converges to 0", "figure": "Fig. 10",
                  "test": lambda r: None if _num(r, "hfna.rms_eps_last") is None else
                  (_num(r, "hfna.rms_eps_last") <= 0.05 * _num(r, "hfna.rms_F_last")
                   and _num(r, "hfna.rms_eps_last") <= 0.5 * _num(r, "hfna.rms_eps_5_10")),
                  "value": lambda r: None if _num(r, "hfna.rms_eps_last") is None else
                  _num(r, "hfna.rms_eps_last") / _num(r, "hfna.rms_F_last"), "unit": "",
                  "what": "RMS ε / RMS F over the last 5 s"})
    khat = {"key": "khat", "claim": "K̂_i stays bounded", "figure": "Fig. 9",
            "test": lambda r: None if _num(r, "hfna.khat_peak_late") is None else
            _num(r, "hfna.khat_peak_late") <= 1.01 * _num(r, "hfna.khat_peak_early"),
            "value": lambda r: None if _num(r, "hfna.khat_peak_late") is None else
            _num(r, "hfna.khat_peak_late") / _num(r, "hfna.khat_peak_early"), "unit": "",
            "what": "max ||K̂||_F in the last 5 s / before"}
    if c.khat_max is not None:
        khat["by_design"] = (f"the projection of K̂_i onto ||K̂_i||_F <= {c.khat_max:g} (controller.khat_max) "
                             "enforces it")
    rules.append(khat)
    varpi = {"key": "varpi", "claim": "ϖ̂_i stays bounded", "figure": "Fig. 9",
             "test": lambda r: None if _num(r, "hfna.varpi_growth") is None else _num(r, "hfna.varpi_growth") < 0.01,
             "value": lambda r: _num(r, "hfna.varpi_growth"), "unit": "", "what": "growth of ϖ̂ over the last 5 s"}
    if c.leakage > 0 or c.varpi_max is not None:
        varpi["by_design"] = (f"the leakage λ = {c.leakage:g} of ϖ̂̇ = α2||ŝ||₁ − λϖ̂ (controller.leakage) bounds ϖ̂ "
                              "by α2 sup||ŝ||₁ / λ and lets it relax") if c.leakage > 0 else \
            f"the projection ϖ̂ <= {c.varpi_max:g} (controller.varpi_max) enforces it"
    elif tanh:
        varpi["conditional_on"] = cond
        if "sign_hfna" in variants:
            varpi["exact_sign"] = {"test": lambda r: None if _num(r, "sign_hfna.varpi_growth") is None else
                                   _num(r, "sign_hfna.varpi_growth") < 0.01,
                                   "value": lambda r: _num(r, "sign_hfna.varpi_growth"),
                                   "what": "the growth with the exact sign"}
    rules.append(varpi)
    return rules


def _stats(rows: list[dict[str, Any]], test: Callable[[dict[str, Any]], bool | None],
           value: Callable[[dict[str, Any]], float | None]) -> dict[str, Any]:
    """k of n (n: the samples where the criterion could be evaluated; a sample whose runs failed counts as not
    meeting it), the Wilson interval and the verdict; the median and 5-95 % range of the per-sample value."""
    n = len(rows)
    k = 0
    failed = 0
    vals = []
    for r in rows:
        ok = test(r) if r.get("status") == "ok" else None
        if ok is None:
            failed += 1
        k += bool(ok)
        v = value(r) if r.get("status") == "ok" else None
        if v is not None:
            vals.append(v)
    lo, hi = wilson(k, n) if n else (0.0, 1.0)
    cp = clopper_pearson(k, n) if n else (0.0, 1.0)
    out = {"successes": k, "samples": n, "not_evaluated": failed, "ci_low": lo, "ci_high": hi,
           "ci_clopper_pearson": list(cp), "verdict": verdict(lo, hi)}
    if vals:
        q = np.quantile(vals, [0.05, 0.5, 0.95])
        out.update(median=float(q[1]), p05=float(q[0]), p95=float(q[2]))
    else:
        out.update(median=None, p05=None, p95=None)
    return out


def _records(regime: str, sc: Any, rows: list[dict[str, Any]], T_e: float) -> list[dict[str, Any]]:
    recs = []
    for rule in _rules(sc, T_e):
        st = _stats(rows, rule["test"], rule["value"])
        rec: dict[str, Any] = {"claim": rule["claim"], "key": rule["key"], "figure": rule["figure"],
                               "regime": regime, "criterion": CRITERIA[rule["key"]],
                               "baseline": rule.get("baseline"), "baseline_variant": rule.get("baseline_variant"),
                               "quantity": rule["what"], "unit": rule["unit"],
                               **st, "measured_verdict": st["verdict"], "by_design": rule.get("by_design"),
                               "conditional_on": rule.get("conditional_on"), "exact_sign": None}
        if rule.get("by_design"):
            rec["verdict"] = "holds by design"
        if "exact_sign" in rule:
            es = rule["exact_sign"]
            rec["exact_sign"] = {"quantity": es["what"], **_stats(rows, es["test"], es["value"])}
        recs.append(rec)
    return recs


def _read(out: Path) -> list[dict[str, Any]]:
    import json

    rows = []
    man = json.loads((out / "sweep.json").read_text())
    for idx in range(man["samples"] * max(1, math.prod(len(v) for _, v in man["grid"]))):
        ok, bad = out / "samples" / f"{idx:06d}.json", out / "samples" / f"{idx:06d}.failed.json"
        if ok.exists():
            rows.append({"sample": idx, "status": "ok", **json.loads(ok.read_text())})
        elif bad.exists():
            rows.append({"sample": idx, "status": "failed", "error": json.loads(bad.read_text())["error"]})
    return rows


def _regime_scenario(regime: str | Any, overrides: dict[str, Any] | None = None) -> Any:
    from .config import load_scenario

    sc = load_scenario(regime) if isinstance(regime, str) else regime
    if sc.uncertainty is None:
        from .errors import ConfigError

        raise ConfigError(f"scenario {sc.name!r} has no [uncertainty] table: cftlab claims needs the distribution "
                          "its samples are drawn from (see scenarios/paper.toml)")
    return sc.with_overrides(overrides) if overrides else sc


def claims_table(samples: int = 200, seed: int = 0, out: str | Path = "runs/claims", workers: int = 1,
                 scheduler: str | None = None, regimes: Sequence[str | Any] = REGIMES, progress: bool = False,
                 batch: int = 2) -> dict[str, Any]:
    """Run (or resume) the samples of every regime; returns ``{"records": [...], "samples", "seed", ...}``.

    Parameters
    ----------
    samples : int
        N, the samples per regime (each draws the uncertainty of the scenario's ``[uncertainty]`` table).
    seed : int
        Root seed of :func:`cftlab.sweep.sample_seeds` (the same N seeds in every regime).
    out : path
        Sweep directories ``out/<regime>`` (resumable: finished samples are not run again).
    workers, scheduler :
        Local worker processes, or a Dask scheduler address.
    regimes : sequence of str or Scenario
        Packaged names or scenarios (default: ``paper`` and ``paper-learning``).
    """
    import time

    from .bounds import observer_time
    from .sweep import run_sweep

    t0 = time.perf_counter()
    out = Path(out)
    records: list[dict[str, Any]] = []
    meta: dict[str, Any] = {}
    scs = [_regime_scenario(r) for r in regimes]
    sweeps = {}
    for sc in scs:
        st = run_sweep(sc, samples, seed, out / sc.name, workers=workers, scheduler=scheduler, batch=batch,
                       progress=progress, task=sample_task)
        sweeps[sc.name] = {k: st[k] for k in ("total", "ok", "failed", "computed", "skipped", "wall_s")}
    for sc in scs:
        rows = _read(out / sc.name)
        T_e = observer_time(sc)
        records += _records(sc.name, sc, rows, T_e)
        u = sc.uncertainty.model_dump()
        meta[sc.name] = {"uncertainty": {**u, "initial.q": list(sc.initial.q), "initial.qd": list(sc.initial.qd)},
                         "integrator": sc.simulation.integrator,
                         "rtol": sc.simulation.rtol if sc.simulation.adaptive else None,
                         "dt": None if sc.simulation.adaptive else sc.simulation.dt,
                         "failed_samples": sum(r["status"] != "ok" for r in rows), "T_e": T_e}
    from . import __version__

    return {"format": "cftlab-claims/1", "cftlab": __version__, "samples": samples, "seed": seed,
            "interval": f"{INTERVAL} ({CONFIDENCE:.0%})", "confidence": CONFIDENCE, "threshold": THRESHOLD,
            "rule": f"reproduced when the interval's lower end is >= {THRESHOLD:g}, not reproduced when its upper end "
                    f"is < {THRESHOLD:g}, else inconclusive; holds by design when a designed mechanism enforces "
                    "the criterion", "regimes": meta, "records": records, "sweeps": sweeps,
            "wall_s": time.perf_counter() - t0}


# ---------------------------------------------------------------------------------------------- output
def _fmt(v: float | None, unit: str = "") -> str:
    if v is None:
        return "–"
    return (f"{v:.3g} {unit}" if unit else f"{v:.3g}").strip()


def _measured(r: dict[str, Any]) -> str:
    if r["median"] is None:
        return "not evaluated"
    return f"{r['quantity']}: median {_fmt(r['median'], r['unit'])} (5–95 %: {_fmt(r['p05'])}–{_fmt(r['p95'])})"


def _cell_rate(r: dict[str, Any]) -> str:
    return f"{r['successes']}/{r['samples']} [{r['ci_low']:.2f}, {r['ci_high']:.2f}]"


def _depends_on_tanh(r: dict[str, Any]) -> bool:
    """True when the exact-sign success rate's interval does not overlap the tanh one's: the result depends on the
    substitution."""
    es = r["exact_sign"]
    return es["ci_low"] > r["ci_high"] or es["ci_high"] < r["ci_low"]


def _tanh_note(r: dict[str, Any]) -> str:
    """What a verdict that rests on the tanh layer says: the exact-sign result beside it, or that it was not run."""
    es = r.get("exact_sign")
    if not r.get("conditional_on"):
        return ""
    if not es:
        return " (with the tanh layer; the exact sign is compared against the same-β baseline)"
    rate = f"{es['successes']}/{es['samples']} [{es['ci_low']:.2f}, {es['ci_high']:.2f}], median {_fmt(es['median'])}"
    if _depends_on_tanh(r):
        return f" — conditional on the tanh layer; with the exact sign in both: {rate}, **{es['verdict']}**"
    return f"; with the exact sign in both: {rate}, **{es['verdict']}** (it does not depend on the tanh layer)"


def _verdict_cell(r: dict[str, Any]) -> str:
    v = f"**{r['verdict']}**"
    if r["verdict"] == "holds by design":
        v += f" ({r['by_design']}; the criterion measured: {r['measured_verdict']})"
    return v + _tanh_note(r)


def _short_verdict(r: dict[str, Any]) -> str:
    v = f"**{r['verdict']}**"
    if r["verdict"] == "holds by design":
        v += " (" + ("K̂ projection" if r["key"] == "khat" else "ϖ̂ leakage" if "leakage" in r["by_design"]
                     else "ϖ̂ projection") + ")"
    es = r.get("exact_sign")
    if r.get("conditional_on") and es:
        v += (" — conditional on the tanh layer" if _depends_on_tanh(r) else "") + \
            f"; exact sign: {es['successes']}/{es['samples']}, **{es['verdict']}**"
    elif r.get("conditional_on"):
        v += " (tanh layer)"
    return v


SHORT = {"designed": "same β", "matched": "matched β", "paper_beta": "β = 50", "alpha1_0": "α1 = 0",
         "alpha2_0": "α2 = 0"}


def markdown(res: dict[str, Any], compact: bool = False) -> str:
    """The claims table as Markdown: one row per claim, regime and baseline (docs/claims.md); ``compact``: one row
    per claim and regime, the comparison against the same-β baseline with the fair baselines' k/N and verdicts
    beside it (README.md)."""
    lines = [f"{res['samples']} samples per regime (root seed {res['seed']}); success rate k/N with its "
             f"{res['interval']} interval; reproduced when the interval's lower end is ≥ {res['threshold']:g}, "
             f"not reproduced when its upper end is below it, else inconclusive.", ""]
    if compact:
        lines[0] += (" A comparison's k/N and verdict are against ft-no-compensation at the same β; the last column "
                     "gives them against the fair baselines (matched β = β + max ϖ̂, the paper's β = 50, the "
                     "ablations α1 = 0 and α2 = 0).")
        lines += ["| claim | regime | k/N [95 % CI] | verdict | against the fair baselines |", "|---|---|---|---|---|"]
        groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
        for r in res["records"]:
            groups.setdefault((r["claim"], r["regime"]), []).append(r)
        for (claim, regime), rs in groups.items():
            main = rs[0]
            fair = "; ".join(f"{SHORT.get(r.get('baseline_variant') or '', r['baseline'])}: "
                             f"{r['successes']}/{r['samples']} {r['verdict']}" for r in rs[1:]) or "–"
            cells = [claim, f"`{regime}`", _cell_rate(main), _short_verdict(main), fair]
            lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
        return "\n".join(lines)
    lines += ["| claim | source | regime | baseline | measured | k/N [95 % CI] | verdict |",
              "|---|---|---|---|---|---|---|"]
    for r in res["records"]:
        cells = [r["claim"], r["figure"], f"`{r['regime']}`", r["baseline"] or "–", _measured(r), _cell_rate(r),
                 _verdict_cell(r)]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------- sizes
# (claim key, baseline variant, exact sign): plotted, where the rate is neither 0 nor 1 at size 1; then tabulated
SIZE_CLAIMS = (("khat", None, False), ("varpi", None, False), ("smooth", "designed", True))
SIZE_TABLE = (("observer", None, False), ("band", None, False), ("error", "matched", False))


def claims_by_size(sizes: Sequence[float], samples: int = 40, seed: int = 0, out: str | Path = "runs/claims-sizes",
                   workers: int = 1, scheduler: str | None = None, regimes: Sequence[str | Any] = REGIMES,
                   progress: bool = False, batch: int = 2) -> dict[str, Any]:
    """Success rates of the claims of :data:`SIZE_CLAIMS` and :data:`SIZE_TABLE` against the uncertainty's size
    (``uncertainty.scale``, a sweep grid), ``samples`` per size and regime, with :func:`size_task`; returns
    ``{"sizes", "rows": [...]}`` (a row's ``plot`` says whether the figure shows it)."""
    from .bounds import observer_time
    from .sweep import run_sweep

    sizes = [float(s) for s in sizes]
    out = Path(out)
    result: dict[str, Any] = {"sizes": sizes, "samples": samples, "seed": seed, "interval": INTERVAL, "rows": []}
    scs = [_regime_scenario(r) for r in regimes]
    for sc in scs:
        for s in sizes:
            sc.with_overrides({"uncertainty.scale": s})      # every size validated before anything runs
    for sc in scs:
        run_sweep(sc, samples, seed, out / sc.name, grid=[("uncertainty.scale", sizes)], workers=workers,
                  scheduler=scheduler, batch=batch, progress=progress, task=size_task)
    for sc in scs:
        rows = _read(out / sc.name)
        T_e = observer_time(sc)
        for p, s in enumerate(sizes):
            part = rows[p * samples:(p + 1) * samples]
            rules = _rules(sc.with_overrides({"uncertainty.scale": s}), T_e)
            for plot, table in ((True, SIZE_CLAIMS), (False, SIZE_TABLE)):
                for key, base, exact in table:
                    rule = next(r for r in rules if r["key"] == key and r.get("baseline_variant") == base)
                    if exact and "exact_sign" not in rule:
                        continue
                    test, value = ((rule["exact_sign"]["test"], rule["exact_sign"]["value"]) if exact else
                                   (rule["test"], rule["value"]))
                    st = _stats(part, test, value)
                    claim = rule["claim"] + (", exact sign in both" if exact else "")
                    result["rows"].append({"regime": sc.name, "size": s, "claim": claim, "key": key,
                                           "baseline": rule.get("baseline"), "exact_sign": exact,
                                           "by_design": rule.get("by_design"), "plot": plot, **st})
    return result


def plot_sizes(res: dict[str, Any]):
    """Success rate with its interval against the uncertainty's size, one panel per claim, one line per regime."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    claims_shown = []
    for r in res["rows"]:
        if r.get("plot", True) and r["claim"] not in claims_shown:
            claims_shown.append(r["claim"])
    regimes = sorted({r["regime"] for r in res["rows"]})
    style = {g: (m, c) for g, m, c in zip(regimes, "os^v", ("tab:blue", "tab:orange", "tab:green", "tab:red"),
                                           strict=False)}
    fig, axes = plt.subplots(1, len(claims_shown), figsize=(4.8 * len(claims_shown), 4.2), constrained_layout=True,
                             squeeze=False, sharey=True)
    for ax, claim in zip(axes[0], claims_shown, strict=True):
        base = None
        for regime in regimes:
            rs = [r for r in res["rows"] if r["claim"] == claim and r["regime"] == regime and r.get("plot", True)]
            if not rs:
                continue
            base = base or rs[0]["baseline"]
            x = np.array([r["size"] for r in rs])
            p = np.array([r["successes"] / r["samples"] for r in rs])
            lo, hi = np.array([r["ci_low"] for r in rs]), np.array([r["ci_high"] for r in rs])
            m, c = style[regime]
            label = regime + (" (holds by design)" if rs[0].get("by_design") else "")
            ax.errorbar(x, p, yerr=[p - lo, hi - p], marker=m, color=c, capsize=3, label=label)
        ax.axhline(THRESHOLD, color="k", ls=":", lw=1)
        ax.axvline(1.0, color="0.6", ls="--", lw=0.8)
        ax.set_ylim(-0.03, 1.08)
        ax.set_xlabel("uncertainty size (uncertainty.scale;\n1 = the scenario's ranges)")
        title = claim if base is None else f"{claim}\n(against ft-no-compensation at the same β)"
        ax.set_title(title, fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="center right")
    axes[0][0].set_ylabel(f"success rate k/N, {res['interval']} 95 % interval")
    axes[0][0].text(axes[0][0].get_xlim()[0], THRESHOLD + 0.01, f" threshold {THRESHOLD:g}", va="bottom", fontsize=8)
    fig.suptitle(f"Success rate against the size of the uncertainty: {res['samples']} samples per point and regime "
                 f"(root seed {res['seed']})", fontsize=11)
    return fig
