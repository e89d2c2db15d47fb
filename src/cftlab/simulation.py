"""Run a scenario: sample initial states, integrate the closed loop, record, wrap as :class:`Result`.

``simulate(sc, seed)`` runs one sample; ``simulate_batch(sc, seeds)`` advances several samples in the
same vectorised right-hand side (a leading batch axis) and returns one Result per seed; each equals
the unbatched run of its seed to round-off.
"""

from __future__ import annotations

import json
import sys
import time as _time
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from .config import Scenario, load_scenario
from .engine.assemble import SIGNALS
from .engine.codegen import compile_seconds
from .engine.tableau import RKC_DAMPING
from .engine.tableau import n_steps as _n_steps
from .errors import ConfigError, RuleError, ScenarioError
from .graph import GRAPH_CONVENTION
from .model.signals import GENERIC, recorded_signals, state_descriptions, unit_of
from .results import FORMAT, Result

__all__ = ["n_steps", "record_times", "simulate", "simulate_batch", "simulate_batch_tolerant"]

LEADER_KEYS = ("x0", "v0", "a0")
EARLY_CHECKS_UNTIL, EARLY_CHECK_EVERY = 0.5, 0.05   # s: the stability check runs every 0.05 s in the first 0.5 s
STABILITY_CHECK_MAX = 50_000   # state size above which the fixed-step stability check is skipped (per check:
                               # 2d + n_c + 1 batched evaluations for the robots' local blocks, the observer
                               # block's Arnoldi iteration and the local blocks' eigenproblems; at N = 1,000 about
                               # 40 % of a 1,000-step run)


def _warm_io() -> None:
    """Import xarray and netCDF4 and build a tiny Dataset: run in a thread while the (GIL-free) kernel
    integrates, so that a command's first result costs no extra import time."""
    try:
        import netCDF4  # noqa: F401
        import xarray as xr

        xr.Dataset({"a": (("t",), np.zeros(2, np.float32))}, coords={"t": np.arange(2.0)})
        import importlib.util

        if importlib.util.find_spec("distributed") is not None:  # xarray's to_netcdf looks for a dask client
            import distributed  # noqa: F401
    except Exception:  # pragma: no cover - only a warm-up; the real import reports problems
        pass


def available_memory() -> int | None:
    """Bytes of memory available now (``MemAvailable`` of /proc/meminfo), or None where unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _check_memory(need: int, n_records: int, n_robots: int, batch: int) -> None:
    """Refuse up front a run whose records would not fit in memory, with the estimate and the ways out."""
    avail = available_memory()
    if avail is None or need <= 0.8 * avail:
        return
    raise ConfigError(f"simulation: the records of this run need about {need / 2**30:.1f} GiB ({n_records:,} "
                      f"recorded times x {n_robots:,} robots x {batch} sample(s)), more than the "
                      f"{avail / 2**30:.1f} GiB available; record less often (simulation.record_every) or "
                      "stream the result to disk (--stream)")


def n_steps(span: float, dt: float, what: str = "t_end") -> int:
    """Steps of size ``dt`` in ``span`` (a :class:`ConfigError` unless ``span`` is a whole multiple)."""
    try:
        return _n_steps(span, dt, what)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


class _Records:
    """Preallocated float32 records of a batch: states, signals and leaders at every output time."""

    def __init__(self, model, n_total: int, batch: int) -> None:
        lay = model.layout
        self.t = np.empty(n_total)
        self.rec = np.empty((n_total, batch, lay.n_robots, lay.n_rec), dtype=np.float32)
        self.sig = np.empty((n_total, batch, lay.n_robots, len(SIGNALS), lay.dof), dtype=np.float32)
        self.lead = np.empty((n_total, len(model.leaders), 3, lay.dof), dtype=np.float32)
        self.n = 0

    def out(self, n_rec: int) -> tuple[np.ndarray, np.ndarray]:
        """The next ``n_rec`` rows of the state and signal records, for a kernel call to record into."""
        sl = slice(self.n, self.n + n_rec)
        return self.rec[sl], self.sig[sl]

    def add(self, ts: np.ndarray, REC: np.ndarray, RSIG: np.ndarray, RLEAD: np.ndarray, count: int) -> None:
        sl = slice(self.n, self.n + count)
        self.t[sl] = ts[:count]
        if not np.may_share_memory(REC, self.rec):   # recorded elsewhere than in out(): copy
            self.rec[sl] = REC[:count]
            self.sig[sl] = RSIG[:count]
        self.lead[sl] = RLEAD[:count]
        self.n += count

    def view(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        sl = slice(0, self.n)
        return self.t[sl], self.rec[sl], self.sig[sl], self.lead[sl]


def _in_notebook() -> bool:
    """True inside a Jupyter kernel (its stderr is not a terminal, but a person is watching)."""
    return "ipykernel" in sys.modules


class _Progress:
    """Progress of one run, shown once it has lasted more than ``delay`` seconds.

    On a terminal it is a rich bar. Elsewhere (a notebook, a log file, a pipe) it prints a plain line to stderr
    every ``every`` seconds of wall time, and one when the run ends, for example
    ``paper: t = 6.00 / 15.00 s (40 %), 2.1 s elapsed, about 3.2 s left``."""

    def __init__(self, t_end: float, label: str, enabled: bool, delay: float = 1.0, every: float = 5.0,
                 terminal: bool | None = None) -> None:
        self.t_end, self.label, self.enabled, self.delay, self.every = t_end, label, enabled, delay, every
        self.terminal = sys.stderr.isatty() if terminal is None else terminal
        self.start = _time.perf_counter()
        self.bar = None
        self.task = None
        self.last_line: float | None = None
        self.t = 0.0

    def line(self, t: float) -> str:
        """The plain progress line at simulated time ``t``."""
        el = _time.perf_counter() - self.start
        frac = t / self.t_end if self.t_end > 0 else 1.0
        left = f", about {el * (1 - frac) / frac:.1f} s left" if 0 < frac < 1 else ""
        return f"{self.label}: t = {t:.2f} / {self.t_end:.2f} s ({100 * frac:.0f} %), {el:.1f} s elapsed{left}"

    def __call__(self, t: float) -> None:
        if not self.enabled:
            return
        self.t = t
        now = _time.perf_counter()
        if now - self.start < self.delay:
            return
        if not self.terminal:
            if self.last_line is None or now - self.last_line >= self.every:
                print(self.line(t), file=sys.stderr, flush=True)
                self.last_line = now
            return
        if self.bar is None:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self.bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                                TextColumn("t = {task.completed:.2f} / {task.total:.2f} s"),
                                TimeElapsedColumn(), TimeRemainingColumn(),
                                console=Console(stderr=True), transient=False)
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=self.t_end)
        self.bar.update(self.task, completed=t)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()
        elif self.last_line is not None and self.t > 0:
            print(self.line(self.t), file=sys.stderr, flush=True)


class _Pacer:
    """Steps per kernel call while progress is shown, so that it advances on a large network: a call lasts about
    ``target`` seconds (measured on the calls before; the first is sized at ``first_robot_steps``). Records, the
    stability check and streaming are unchanged: the kernel is bit-identical however a span is cut."""

    def __init__(self, robot_steps_per_step: int, target: float = 0.5, first_robot_steps: float = 2e5) -> None:
        self.target = target
        self.steps = max(1, int(first_robot_steps / max(1, robot_steps_per_step)))

    def done(self, steps: int, wall: float) -> None:
        if wall > 0:
            self.steps = max(1, int(steps * self.target / wall))


class StepBar:
    """A rich bar over discrete work items (controllers, magnitudes, ...); a no-op when disabled."""

    def __init__(self, description: str, total: int, enabled: bool) -> None:
        self.bar = None
        if enabled:
            from rich.console import Console
            from rich.progress import Progress

            self.bar = Progress(console=Console(stderr=True))
            self.bar.start()
            self.task = self.bar.add_task(description, total=total)

    def advance(self) -> None:
        if self.bar is not None:
            self.bar.advance(self.task)

    def __enter__(self) -> StepBar:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.stop()


def _resolve(scenario: Scenario | str, overrides: dict[str, Any]) -> Scenario:
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    ov = {k: v for k, v in overrides.items() if v is not None}
    return sc.with_overrides(ov) if ov else sc


def simulate_batch(scenario: Scenario | str, seeds: Sequence[int], *, dt: float | None = None,
                   t_end: float | None = None, integrator: str | None = None,
                   record_every: float | None = None, progress: bool | Callable[[float], None] | None = None,
                   initial: Callable[[int], tuple[np.ndarray, ...]] | None = None, backend: str | None = None,
                   stream_to: str | Path | None = None, chunk_records: int | None = None,
                   mode: str | None = None) -> list[Result]:
    """Simulate several seeds of one scenario in one compiled integration (threads own whole samples).

    Parameters
    ----------
    scenario : Scenario or str
        A scenario or a packaged name / path.
    seeds : sequence of int
        One sample per seed; initial states come from ``numpy.random.default_rng(seed)``.
    dt, t_end, integrator, record_every, backend : optional
        Override the scenario's ``simulation`` table (the override is part of the stored scenario).
    progress : bool or callable, optional
        Show progress on runs longer than a second: a bar on a terminal, a plain line every 5 s elsewhere (a
        notebook, a log). Default: when stderr is a terminal or in a Jupyter kernel. A callable is called as
        ``progress(t)`` after every kernel call instead. While progress is shown, a long span of steps is cut into
        kernel calls of about 0.5 s, so that it advances on a large network (the result is the same).
    initial : callable, optional
        ``initial(seed) -> (q0, qd0)`` or ``(q0, qd0, xi0)`` replacing the scenario's uniform draw
        (``xi0`` of shape (N, 3, d): initial observer estimates, default 0).
    stream_to : path, optional
        Write the result to this NetCDF file chunk by chunk while integrating (single seed only):
        memory stays bounded, and an interrupted run leaves a valid file whose ``status`` attribute
        says ``interrupted`` or ``diverged`` and whose ``last_time`` is the last recorded time. The
        returned Result reads the file lazily.
    chunk_records : int, optional
        Recorded points per kernel call (default 100, or fewer for large networks).
    mode : {"serial", "samples", "robots"}, optional
        Threading of the kernel (default: chosen from the batch and network size).

    Raises
    ------
    SimulationDiverged
        At the first non-finite state, naming the time, the seed, the robot and the quantity.
    """
    sc = _resolve(scenario, {"simulation.dt": dt, "simulation.t_end": t_end, "simulation.integrator": integrator,
                             "simulation.record_every": record_every, "simulation.backend": backend})
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("simulate_batch: at least one seed is required")
    if stream_to is not None and len(seeds) != 1:
        raise ValueError("simulate_batch: stream_to needs exactly one seed")
    model = sc.build()
    if model.events is not None:   # sensor noise and packet loss are drawn from the sample's seed
        model.events.set_seeds(seeds)
    s = sc.simulation
    if s.adaptive:
        n = stride = 0
        RT = record_times(s.t_end, s.record_every)
        n_total = len(RT)
    else:
        n = n_steps(s.t_end, s.dt)
        stride = n_steps(s.record_every, s.dt, "record_every")
        n_total = model.n_records(0, n, stride, True)
    if model.leaders.has_table:
        try:
            model.leaders.tabulate(s.t_end, s.dt, model.tableau.c)
        except RuleError as exc:
            raise ScenarioError(f"leaders.{exc.key}", exc.message) from None
    draws = [(initial or sc.sample_initial)(seed) for seed in seeds]
    X = np.ascontiguousarray(np.stack([model.initial_state(*dr) for dr in draws]))
    if not np.isfinite(X).all():
        raise model.diverged(0.0, X, seeds)
    lay = model.layout
    per_record = lay.n_robots * (lay.n_rec + len(SIGNALS) * lay.dof) * 4 * len(seeds)
    if chunk_records is None:
        chunk_records = int(max(1, min(100, 2e8 / per_record)))
    if stream_to is None:
        _check_memory(n_total * per_record + 8 * X.size * 6, n_total, lay.n_robots, len(seeds))
    recs = _Records(model, chunk_records + 1 if stream_to is not None else n_total, len(seeds))
    toml_text = sc.to_toml()
    if callable(progress):
        bar: Any = progress
    else:
        bar = _Progress(s.t_end, f"{sc.name} x{len(seeds)}" if len(seeds) > 1 else sc.name,
                        (sys.stderr.isatty() or _in_notebook()) if progress is None else bool(progress))
    pacer = _Pacer(lay.n_robots * len(seeds)) if callable(progress) or bar.enabled else None
    writer = _StreamWriter(Path(stream_to), model, sc, seeds[0], toml_text, draws[0]) \
        if stream_to is not None else None
    mode = mode or model.choose_mode(len(seeds))
    import threading

    warm = threading.Thread(target=_warm_io, daemon=True)
    warm.start()
    c_start = compile_seconds()   # kernel compile time is reported apart from the simulation's
    check_stab = _StabilityCheck(model, s) if (not s.adaptive and s.stability_check and model.external is None
                                               and model.layout.size <= STABILITY_CHECK_MAX) else None
    t0 = _time.perf_counter()
    c0 = compile_seconds()
    k = 0
    status = "interrupted"
    stats = None
    try:
        if s.adaptive:
            stats = _integrate_adaptive(model, s, X, seeds, RT, chunk_records, recs, writer, bar, mode)
        while k < n:
            span = chunk_records
            if check_stab is not None and k * s.dt < EARLY_CHECKS_UNTIL:
                span = max(1, min(chunk_records, round(EARLY_CHECK_EVERY / s.record_every)))
            k1 = min(k + stride * span, n)   # short chunks early: the stability check samples the transient
            final = k1 == n
            ka = k
            while ka < k1:   # the chunk in kernel calls of about 0.5 s while progress is shown
                kb = min(k1, ka + pacer.steps) if pacer is not None else k1
                fin = final and kb == k1
                tic, ctic = _time.perf_counter(), compile_seconds()
                REC, RSIG, RLEAD, FAIL = model.run(X, ka, kb, s.dt, stride, fin, mode,
                                                   out=recs.out(model.n_records(ka, kb, stride, fin)))
                first = -(-ka // stride)
                ts = (first + np.arange(REC.shape[0])) * stride * s.dt
                bad = np.flatnonzero(FAIL >= 0)
                if bad.size:
                    f = int(FAIL[bad].min())
                    count = model.n_records(ka, f, stride, False)
                    recs.add(ts, REC, RSIG, RLEAD, count)
                    status = "diverged"
                    if writer is not None and recs.n:
                        writer.append(*recs.view())
                    b = int(bad[np.argmin(FAIL[bad])])
                    raise model.diverged(f * s.dt, X[b:b + 1], [seeds[b]])
                recs.add(ts, REC, RSIG, RLEAD, REC.shape[0])
                if pacer is not None:
                    pacer.done(kb - ka, _time.perf_counter() - tic - (compile_seconds() - ctic))   # not the compile
                    if kb < k1:
                        bar(kb * s.dt)
                ka = kb
            k = k1
            if check_stab is not None:
                check_stab(k * s.dt, X[0])
            if writer is not None:
                writer.append(*recs.view())
                recs.n = 0
            bar(k * s.dt)
        status = "complete"
    finally:
        if not callable(progress):
            bar.close()
        if writer is not None:
            writer.close(status, _time.perf_counter() - t0 - (compile_seconds() - c0))
    wall = _time.perf_counter() - t0 - (compile_seconds() - c0)
    compile_s = compile_seconds() - c_start
    warm.join()
    if writer is not None:  # read lazily: the point of streaming is bounded memory
        return [Result.load(writer.path, lazy=True, verify=False)]   # just written and sealed by this process
    ts, rec, sig, lead = recs.view()
    out = []
    for b, seed in enumerate(seeds):
        ds = _dataset(model, sc, ts, rec[:, b], sig[:, b], lead, seed, wall, toml_text, draws[b], len(seeds))
        ds.attrs["compile_time_s"] = float(compile_s)
        if stats is not None:
            ds.attrs.update(stats[b])
        if check_stab is not None and check_stab.worst is not None:
            ds.attrs.update(stability_amplification_max=float(check_stab.worst[0]),
                            stability_h_lambda_max=float(check_stab.worst[2]),
                            stability_checked_at=float(check_stab.worst[1]))
        out.append(Result(ds))
    return out


class _StabilityCheck:
    """Warns once when a fixed step is beyond the method's stability region at a checked state.

    The dominant eigenvalues λ of the closed loop's Jacobian come from
    :meth:`cftlab.engine.assemble.System.dominant_eigenvalues` (the observer block and every robot's local
    block of the difference Jacobian, differences of one step's size). The step is beyond the limit when
    ``|R(h λ)| > 1`` for the method's stability function R.
    The check runs after every chunk of records (tens of evaluations of one sample; chunks are 0.05 s long in
    the first 0.5 s, where the stiff transient is), not at t = 0: there
    x̂ = 0 exactly, and the observer's non-Lipschitz sig(Φ)^(1/2) makes a Jacobian meaningless."""

    def __init__(self, model: Any, s: Any) -> None:
        from .engine.tableau import stability_limit

        self.model, self.s = model, s
        self.limit = stability_limit(s.integrator, s.damping)
        self.worst: tuple[float, float, float] | None = None   # (max |R(h lambda)|, t, h|lambda|)
        self.warned = False

    def __call__(self, t: float, x: np.ndarray) -> None:
        import warnings

        from .engine.tableau import stability_function
        from .errors import StiffnessWarning

        if self.warned or not np.isfinite(x).all():
            return
        h = self.s.dt
        lam = self.model.dominant_eigenvalues(t, x, h=h, k=6)
        lam = lam[lam.real < 0]   # a growing mode grows in the exact solution too: not a step-size question
        if not lam.size:
            return
        amp = np.abs(stability_function(self.s.integrator, h * lam, self.s.damping))
        j = int(np.argmax(amp))
        worst = (float(amp[j]), t, float(abs(h * lam[j])))
        if self.worst is None or worst[0] > self.worst[0]:
            self.worst = worst
        if amp[j] > 1.0 + 1e-3:
            self.warned = True
            z = h * lam[j]
            warnings.warn(f"simulation.dt = {h:g} s is beyond the stability region of {self.s.integrator} at "
                          f"t = {t:.3g} s: the closed loop has the mode lambda ~ {lam[j].real:.3g}"
                          f"{lam[j].imag:+.3g}i 1/s, and |R(h lambda)| = {amp[j]:.3f} > 1 (h lambda = "
                          f"{z.real:.2f}{z.imag:+.2f}i); round-off can grow there. Use dt <= "
                          f"{0.9 * self.limit / abs(lam[j]):.2g} s, {self._chebyshev(z)}or an adaptive "
                          'integrator (simulation.integrator = "bs3" or "dopri5")', StiffnessWarning, stacklevel=4)

    @staticmethod
    def _chebyshev(z: complex) -> str:
        """For a nearly real mode, the fewest-stage rkcS whose real interval covers |h lambda| by 10 %."""
        from .engine.tableau import RKC_STAGES, stability_limit

        if abs(z.imag) > 0.1 * abs(z.real):
            return ""
        for S in RKC_STAGES:
            if stability_limit(f"rkc{S}") >= 1.1 * abs(z):
                return f'integrator = "rkc{S}" at this step (a nearly real mode; docs/model.md §Integration), '
        return ""


def record_times(t_end: float, record_every: float) -> np.ndarray:
    """The recorded times of an adaptive run: ``k * record_every`` up to ``t_end`` (and ``t_end`` itself)."""
    k = int(np.floor(t_end / record_every * (1 + 1e-12)))
    ts = np.arange(k + 1) * record_every
    if t_end - ts[-1] > 1e-9 * max(1.0, t_end):
        ts = np.append(ts, t_end)
    else:
        ts[-1] = t_end if abs(ts[-1] - t_end) <= 1e-9 * max(1.0, t_end) else ts[-1]
    return ts


def _integrate_adaptive(model, s, X: np.ndarray, seeds: list[int], RT: np.ndarray, chunk: int, recs: _Records,
                        writer: Any, bar: Any, mode: str) -> list[dict[str, Any]]:
    """Advance a batch with the embedded pair of ``s.integrator`` under error control, chunk by chunk of
    recorded points; returns each sample's integration statistics (result attributes)."""
    import warnings

    from .engine.assemble import ADAPTIVE_STATE
    from .errors import StepSizeTooSmall, StiffnessWarning

    try:
        ATOL = model.layout.per_block(s.atol, default=1e-8)
    except ConfigError as exc:
        raise ScenarioError("simulation.atol", str(exc)) from None
    hmax = float(s.max_step) if s.max_step is not None else float(s.t_end)
    ST = model.adaptive_state(X.shape[0], np.minimum(model.initial_step(0.0, X, s.rtol, ATOL), hmax))
    col = {k: j for j, k in enumerate(ADAPTIVE_STATE)}
    r = 0
    while r < len(RT):
        r1 = min(r + chunk, len(RT))
        REC, RSIG, RLEAD, FAIL = model.run_adaptive(X, ST, RT, r, r1, float(s.t_end), float(s.rtol), ATOL, hmax,
                                                    float(s.min_step), mode)
        bad = np.flatnonzero(FAIL >= 0)
        if bad.size:
            b = int(bad[np.argmin(FAIL[bad])])
            count = int(ST[b, col["next_record"]]) - r
            recs.add(RT[r:], REC, RSIG, RLEAD, count)
            if writer is not None and recs.n:
                writer.append(*recs.view())
            if np.isfinite(X[b]).all():
                raise StepSizeTooSmall(float(FAIL[b]), float(s.min_step), seeds[b])
            raise model.diverged(float(FAIL[b]), X[b:b + 1], [seeds[b]])
        recs.add(RT[r:], REC, RSIG, RLEAD, r1 - r)
        r = r1
        if writer is not None:
            writer.append(*recs.view())
            recs.n = 0
        bar(float(RT[r - 1]))
    out = []
    for b, seed in enumerate(seeds):
        st = ST[b]
        row = {"steps_accepted": int(st[col["accepted"]]), "steps_rejected": int(st[col["rejected"]]),
               "step_min": float(st[col["h_min"]]), "step_max": float(st[col["h_max"]]),
               "rhs_evaluations": int(st[col["evaluations"]]), "rtol": float(s.rtol),
               "atol": json.dumps(s.atol) if isinstance(s.atol, dict) else float(s.atol),
               "stiff_stretches": int(st[col["stiff_stretches"]])}
        if row["stiff_stretches"]:
            t_st = float(st[col["stiff_time"]])
            row["stiff_since"] = t_st
            warnings.warn(f"simulation (seed {seed}): from t = {t_st:.3g} s the steps of {s.integrator} stayed "
                          f"limited by its stability region for 15+ steps in a row ({row['stiff_stretches']} "
                          "stretch(es)): the problem is stiff there, so an explicit method pays in steps",
                          StiffnessWarning, stacklevel=3)
        out.append(row)
    return out



class _StreamWriter:
    """Appends chunks of one sample to a NetCDF4 file with an unlimited time dimension."""

    def __init__(self, path: Path, model, sc: Scenario, seed: int, toml_text: str, draw) -> None:
        self.path, self.model, self.sc, self.seed = path, model, sc, seed
        self.toml_text, self.draw = toml_text, draw
        self.n = 0
        self.last_time: float | None = None
        path.parent.mkdir(parents=True, exist_ok=True)
        path.unlink(missing_ok=True)

    def append(self, ts: np.ndarray, rec: np.ndarray, sig: np.ndarray, lead: np.ndarray) -> None:
        if not len(ts):
            return
        ds = _dataset(self.model, self.sc, ts, rec[:, 0], sig[:, 0], lead, self.seed, 0.0, self.toml_text,
                      self.draw, 1)
        if self.n == 0:
            ds.attrs.update(status="running", last_time=float(ts[-1]))
            ds.to_netcdf(self.path, engine="netcdf4", unlimited_dims=["time"])
        else:
            import netCDF4

            with netCDF4.Dataset(self.path, "a") as nc:
                sl = slice(self.n, self.n + len(ts))
                for name, var in ds.variables.items():
                    if "time" in var.dims:
                        nc.variables[name][sl] = var.values
                nc.setncattr("last_time", float(ts[-1]))
                nc.sync()
        self.n += len(ts)
        self.last_time = float(ts[-1])

    def close(self, status: str, wall: float) -> None:
        if self.n == 0:
            return
        import netCDF4

        with netCDF4.Dataset(self.path, "a") as nc:
            nc.setncattr("status", status)
            nc.setncattr("last_time", float(self.last_time))
            nc.setncattr("wall_time_s", float(wall))


def simulate(scenario: Scenario | str, seed: int | None = None, **kwargs: Any) -> Result:
    """Simulate one sample of a scenario (see :func:`simulate_batch` for the keyword arguments).

    ``seed`` defaults to the scenario's ``simulation.seed``.
    """
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    return simulate_batch(sc, [sc.simulation.seed if seed is None else seed], **kwargs)[0]


def _dataset(model, sc: Scenario, ts: np.ndarray, rec: np.ndarray, sig: np.ndarray, lead: np.ndarray, seed: int,
             wall: float, toml_text: str, draw: tuple[np.ndarray, ...], batch: int) -> Any:
    """The result Dataset of one sample from its float32 records (views, no copies)."""
    import xarray as xr

    from . import __version__

    topo = model.topology
    lay = model.layout
    d = lay.dof
    robots = np.arange(lay.n_robots) + topo.index_base
    leaders = np.arange(len(model.leaders)) + topo.index_base
    rd = ("time", "robot", "axis")
    data: dict[str, Any] = {}
    described = state_descriptions(model.controller)   # the controller's own state variables (docs: signals)
    extra = {k: n for b in lay.ctrl_blocks if b.name in described and described[b.name].dims is not None
             for k, n in zip(described[b.name].dims, b.shape, strict=True) if k != "axis"}   # e.g. HFNA's neuron
    for name, pos, shp in lay.rec_fields:
        size = int(np.prod(shp, dtype=int))
        block = rec[:, :, pos:pos + size]
        dims = described[name].dims if name in described else None
        if name == "xi":
            for j, k in enumerate(("xhat", "vhat", "ahat")):
                data[k] = (rd, block[:, :, j * d:(j + 1) * d])
        elif shp == ():
            data[name] = (("time", "robot"), block[:, :, 0])
        elif dims is not None and len(dims) == len(shp):
            data[name] = (("time", "robot", *dims), block.reshape(len(ts), lay.n_robots, *shp))
        elif len(shp) == 1 and shp[0] == d:
            data[name] = (rd, block)
        else:
            dims = tuple(f"{name}_dim{j}" for j in range(len(shp)))
            data[name] = (("time", "robot", *dims), block.reshape(len(ts), lay.n_robots, *shp))
    own = recorded_signals(model.controller)
    for j, k in enumerate(SIGNALS):   # the engine's generic signals and those the controller declares
        if k in GENERIC or k in own:
            data[k] = (rd, sig[:, :, j])
    for j, k in enumerate(LEADER_KEYS):
        data[k] = (("time", "leader", "axis"), lead[:, :, j])
    data["offsets"] = (("robot", "axis"), model.offsets)
    data["cluster"] = (("robot",), model.cluster_of + topo.index_base)
    data["q_initial"] = (("robot", "axis"), draw[0])
    data["qd_initial"] = (("robot", "axis"), draw[1])
    s = sc.simulation
    attrs = {
        "format": FORMAT, "title": f"cftlab run of scenario {sc.name!r}",
        "scenario_name": sc.name, "scenario_source": sc.source, "scenario_toml": toml_text,
        "seed": int(seed), "integrator": s.integrator, "dt": float(s.dt),
        **({"rkc_damping": float(RKC_DAMPING if s.damping is None else s.damping)} if s.integrator.startswith("rkc")
           else {}),
        "record_every": float(s.record_every), "t_end": float(s.t_end), "last_time": float(ts[-1]),
        "status": "complete", "backend": "numba", "robot_model": sc.robots.model, "dof": int(d),
        "controller": sc.controller.kind, "record_precision": "float32",
        "cftlab_version": __version__, "graph_convention": GRAPH_CONVENTION,
        "index_base": int(topo.index_base), "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "wall_time_s": float(wall), "batch_size": int(batch),
        "initial_state": _initial_text(sc),
        "plant": "cftlab" if model.external is None else model.external.describe(),
        "sampling": model.sampling.describe(),
    }
    ev = model.events
    if ev is not None:   # the intervals of the events and what is active on each (docs/model.md §12)
        spans = ev.intervals
        attrs["event_t0"] = np.asarray([a for a, _ in spans], float)
        attrs["event_t1"] = np.asarray([b for _, b in spans], float)
        attrs["event_labels"] = json.dumps([ev.label(k) for k in range(len(ev.events))])
        attrs["event_starts"] = np.asarray([e.span(ev.t_end)[0] for e in ev.events], float)
        attrs["event_active"] = json.dumps([row["events"] for row in ev.describe()])
        attrs["event_assumptions"] = json.dumps(ev.assumptions)
    coords: dict[str, Any] = {"time": np.asarray(ts, float), "robot": robots, "axis": np.arange(1, d + 1),
                              "leader": leaders}
    for k, n in extra.items():   # the coordinates of the dimensions the controller's blocks declare
        coords[k] = np.arange(1, n + 1)
    ds = xr.Dataset(data, coords=coords, attrs=attrs)
    ju = joint_units(model.plant)
    ds.attrs["joint_units"] = json.dumps(ju)
    pos = ju[0] if len(set(ju)) == 1 else "rad or m per joint (attribute joint_units)"
    vel = f"{ju[0]}/s" if len(set(ju)) == 1 else "rad/s or m/s per joint (attribute joint_units)"
    force = ("N" if ju[0] == "m" else "N m") if len(set(ju)) == 1 else "N m or N per joint (attribute joint_units)"
    units = {"q": pos, "qd": vel, "xhat": pos, "vhat": vel, "time": "s"}
    for k, u in units.items():
        if k in ds:
            ds[k].attrs["units"] = u
    for k, desc in {**GENERIC, **own, **described}.items():   # each recorded variable as its part describes it
        if k in ds:
            u = unit_of(desc, pos, vel, force)
            if u:
                ds[k].attrs["units"] = u
            ds[k].attrs["long_name"] = desc.long_name
    return ds


def joint_units(robot: Any) -> list[str]:
    """The position unit of each joint of a robot model: ``"m"`` for a prismatic joint, ``"rad"`` otherwise.

    A robot class says which joints are prismatic with an attribute ``joint_types`` (a sequence of
    ``"revolute"`` / ``"prismatic"``, one per joint); URDF arms read it from their tree. Without either, every
    joint is revolute."""
    d = int(robot.dof)
    kinds = getattr(robot, "joint_types", None)
    if kinds is None and hasattr(getattr(robot, "tree", None), "jtype"):
        kinds = ["prismatic" if int(j) == 1 else "revolute" for j in robot.tree.jtype]
    if kinds is None or len(kinds) != d:
        return ["rad"] * d
    return ["m" if str(k) == "prismatic" else "rad" for k in kinds]


def _initial_text(sc: Scenario) -> str:
    ini = sc.initial
    parts = [f"{k} {'given row by row (initial.' + k + ')' if ini.explicit(k) else '~ U(initial.' + k + ')'}"
             for k in ("q", "qd")]
    text = "numpy.random.default_rng(seed): " + ", then ".join(parts)
    extra = [k for k in ("xhat", "vhat", "ahat") if getattr(ini, k) is not None] + \
        [f"controller.{k}" for k in ini.controller]
    return text + ("; given: " + ", ".join(f"initial.{k}" for k in extra) if extra else "")


def simulate_batch_tolerant(scenario: Scenario, seeds: Sequence[int], **kwargs: Any) -> dict[int, Result | str]:
    """Like :func:`simulate_batch`, but a sample that diverges is dropped (its error message is returned
    in its place) and the others are integrated again without it. Returns ``{seed: Result or message}``."""
    from .errors import SimulationDiverged

    todo = [int(s) for s in seeds]
    out: dict[int, Result | str] = {}
    while todo:
        try:
            res = simulate_batch(scenario, todo, **kwargs)
        except SimulationDiverged as exc:
            bad = exc.seed if exc.seed in todo else todo[0]
            out[bad] = str(exc)
            todo.remove(bad)
            continue
        out.update(zip(todo, res, strict=True))
        break
    return out
