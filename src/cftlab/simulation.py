"""Run a scenario: sample initial states, integrate the closed loop, record, wrap as :class:`Result`.

``simulate(sc, seed)`` runs one sample; ``simulate_batch(sc, seeds)`` advances several samples in the
same vectorised right-hand side (a leading batch axis) and returns one Result per seed; each equals
the unbatched run of its seed to round-off.
"""

from __future__ import annotations

import sys
import time as _time
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from .graph import GRAPH_CONVENTION
from .integrate import n_steps
from .results import FORMAT, Result
from .scenario import Scenario, load_scenario

__all__ = ["choose_backend", "simulate", "simulate_batch", "simulate_batch_tolerant"]

STATE_KEYS = ("q", "qd", "xhat", "vhat", "ahat", "Khat", "varpi")
SIGNAL_KEYS = ("s", "e_hat", "ed_hat", "tau", "tau1", "tau2", "psi", "F", "eps")
LEADER_KEYS = ("x0", "v0", "a0")


class _Recorder:
    """Recorded states and signals of one chunk of output times (batched over samples)."""

    def __init__(self, model, signals) -> None:
        self.model, self.signals = model, signals
        self.clear()

    def clear(self) -> None:
        self.t: list[float] = []
        self.rows: list[dict[str, np.ndarray]] = []

    def __len__(self) -> int:
        return len(self.t)

    def add(self, t: float, X: np.ndarray) -> None:
        parts = self.model.unpack(X)
        sig = self.signals(t, X)
        row = {k: np.array(parts[k]) for k in STATE_KEYS}
        row.update({k: np.asarray(sig[k]) for k in SIGNAL_KEYS})
        row.update({k: np.asarray(sig[k]) for k in LEADER_KEYS})
        self.t.append(t)
        self.rows.append(row)

    def buffers(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Arrays of shape (B, n_t, ...) (leaders: (n_t, K, d))."""
        buf = {}
        for k in (*STATE_KEYS, *SIGNAL_KEYS):
            buf[k] = np.stack([r[k] for r in self.rows], axis=1)
        for k in LEADER_KEYS:
            buf[k] = np.stack([r[k] for r in self.rows], axis=0)
        return np.asarray(self.t), buf


class _NumpyEngine:
    name = "numpy"

    def __init__(self, model, method: str, dt: float) -> None:
        self.model, self.method, self.dt = model, method, dt
        self.signals = model.signals

    def advance(self, X: np.ndarray, k0: int, nsteps: int, stride: int) -> tuple[list[np.ndarray], int]:
        from .integrate import _step

        rec = []
        for k in range(k0, k0 + nsteps):
            with np.errstate(all="ignore"):
                X[...] = _step(self.model.rhs, self.method, k * self.dt, X, self.dt)
            if not np.isfinite(X).all():
                return rec, k + 1
            if (k + 1) % stride == 0:
                rec.append(X.copy())
        return rec, -1


class _FastEngine:
    name = "numba"

    def __init__(self, model, method: str, dt: float, n: int) -> None:
        from .fast import FastLoop

        self.fl = FastLoop(model)
        self.method, self.dt = method, dt
        self.gam, self.dist = self.fl.tables(0.0, n, dt)
        self.signals = self.fl.signals

    def advance(self, X: np.ndarray, k0: int, nsteps: int, stride: int) -> tuple[np.ndarray, int]:
        return self.fl.run(X, k0, nsteps, stride, self.method, self.dt, self.gam, self.dist)


def choose_backend(backend: str, model) -> str:
    """Resolve ``"auto"`` to ``"numba"`` when numba is installed and the model is compiled, else ``"numpy"``."""
    from .errors import ConfigError
    from .fast import available, supported

    if backend == "numpy":
        return "numpy"
    if backend == "numba":
        if not available():
            raise ConfigError("simulation.backend = 'numba': numba is not installed (pip install 'cftlab[fast]')")
        why = supported(model)
        if why:
            raise ConfigError(f"simulation.backend = 'numba': {why}")
        return "numba"
    if backend == "auto":
        return "numba" if available() and supported(model) is None else "numpy"
    raise ConfigError(f"simulation.backend = {backend!r}: expected 'auto', 'numpy' or 'numba'")


class _Progress:
    """A rich progress bar that appears only once a run has lasted more than ``delay`` seconds."""

    def __init__(self, t_end: float, label: str, enabled: bool, delay: float = 1.0) -> None:
        self.t_end, self.label, self.enabled, self.delay = t_end, label, enabled, delay
        self.start = _time.perf_counter()
        self.bar = None
        self.task = None

    def __call__(self, t: float) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            if _time.perf_counter() - self.start < self.delay:
                return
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
                   stream_to: str | Path | None = None, chunk_records: int | None = None) -> list[Result]:
    """Simulate several seeds of one scenario in one vectorised integration.

    Parameters
    ----------
    scenario : Scenario or str
        A scenario or a packaged name / path.
    seeds : sequence of int
        One sample per seed; initial states come from ``numpy.random.default_rng(seed)``.
    dt, t_end, integrator, record_every, backend : optional
        Override the scenario's ``simulation`` table (the override is part of the stored scenario).
        ``backend``: ``"numpy"`` (reference), ``"numba"`` (compiled, :mod:`cftlab.fast`) or ``"auto"``.
    progress : bool or callable, optional
        Show a progress bar on runs longer than a second (default: when stderr is a terminal); a
        callable is called as ``progress(t)`` after every chunk instead.
    initial : callable, optional
        ``initial(seed) -> (q0, qd0)`` or ``(q0, qd0, xi0)`` replacing the scenario's uniform draw
        (``xi0`` of shape (N, 3, d): initial observer estimates, default 0).
    stream_to : path, optional
        Write the result to this NetCDF file chunk by chunk while integrating (single seed only):
        memory stays bounded, and an interrupted run leaves a valid file whose ``status`` attribute
        says ``interrupted`` or ``diverged`` and whose ``last_time`` is the last recorded time. The
        returned Result reads the file lazily.
    chunk_records : int, optional
        Recorded points per chunk (default 100, or fewer for large networks).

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
    s = sc.simulation
    n = n_steps(s.t_end, s.dt)
    stride = n_steps(s.record_every, s.dt, "record_every")
    engine_name = choose_backend(s.backend, model)
    engine = _FastEngine(model, s.integrator, s.dt, n) if engine_name == "numba" else \
        _NumpyEngine(model, s.integrator, s.dt)
    draws = [(initial or sc.sample_initial)(seed) for seed in seeds]
    X = np.ascontiguousarray(np.stack([model.initial_state(*dr) for dr in draws]))
    if not np.isfinite(X).all():
        raise model.diverged(0.0, X, seeds)
    if chunk_records is None:
        chunk_records = int(max(1, min(100, 2e8 / (8 * X.size * 4))))
    rec = _Recorder(model, engine.signals)
    rec.add(0.0, X)
    toml_text = sc.to_toml()
    if callable(progress):
        bar: Any = progress
    else:
        bar = _Progress(s.t_end, f"{sc.name} x{len(seeds)}" if len(seeds) > 1 else sc.name,
                        sys.stderr.isatty() if progress is None else progress)
    writer = _StreamWriter(Path(stream_to), model, sc, seeds[0], toml_text, draws[0], engine_name) \
        if stream_to is not None else None
    t0 = _time.perf_counter()
    k = 0
    parts: list[tuple[np.ndarray, dict[str, np.ndarray]]] = []
    status = "interrupted"
    try:
        while k < n:
            nst = min(stride * chunk_records, n - k)
            recs, fail = engine.advance(X, k, nst, stride)
            first = k // stride + 1
            for j, Xr in enumerate(recs):
                rec.add((first + j) * stride * s.dt, Xr)
            if fail >= 0:
                status = "diverged"
                if writer is not None and len(rec):
                    writer.append(*rec.buffers())
                raise model.diverged(fail * s.dt, X, seeds)
            k += nst
            if writer is not None:
                writer.append(*rec.buffers())
                rec.clear()
            elif len(rec) >= chunk_records:
                parts.append(rec.buffers())
                rec.clear()
            bar(k * s.dt)
        status = "complete"
    finally:
        if not callable(progress):
            bar.close()
        if writer is not None:
            writer.close(status, _time.perf_counter() - t0)
    wall = _time.perf_counter() - t0
    if writer is not None:  # read lazily: the point of streaming is bounded memory
        return [Result.load(writer.path, lazy=True)]
    if len(rec):
        parts.append(rec.buffers())
    ts = np.concatenate([p[0] for p in parts])
    buf = {key: np.concatenate([p[1][key] for p in parts], axis=0 if key in LEADER_KEYS else 1)
           for key in parts[0][1]}
    return [Result(_dataset(model, sc, ts, buf, b, seed, wall, toml_text, draws[b], engine_name))
            for b, seed in enumerate(seeds)]


class _StreamWriter:
    """Appends chunks of one sample to a NetCDF4 file with an unlimited time dimension."""

    def __init__(self, path: Path, model, sc: Scenario, seed: int, toml_text: str, draw, backend: str) -> None:
        self.path, self.model, self.sc, self.seed = path, model, sc, seed
        self.toml_text, self.draw, self.backend = toml_text, draw, backend
        self.n = 0
        self.last_time: float | None = None
        path.parent.mkdir(parents=True, exist_ok=True)
        path.unlink(missing_ok=True)

    def append(self, ts: np.ndarray, buf: dict[str, np.ndarray]) -> None:
        ds = _dataset(self.model, self.sc, ts, buf, 0, self.seed, 0.0, self.toml_text, self.draw, self.backend)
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


def _dataset(model, sc: Scenario, ts: np.ndarray, B: dict[str, np.ndarray], b: int, seed: int, wall: float,
             toml_text: str, draw: tuple[np.ndarray, ...], backend: str) -> xr.Dataset:
    from . import __version__

    topo = model.topology
    N, d, m = model.layout.n_robots, model.layout.dof, model.layout.n_neurons
    robots = np.arange(N) + topo.index_base
    leaders = np.arange(len(model.leaders)) + topo.index_base
    c = model.cluster_of
    rd = ("time", "robot", "axis")
    data: dict[str, Any] = {}
    for k in ("q", "qd", "xhat", "vhat", "ahat", *SIGNAL_KEYS):
        data[k] = (rd, B[k][b])
    data["Khat"] = (("time", "robot", "neuron", "axis"), B["Khat"][b])
    data["varpi"] = (("time", "robot"), B["varpi"][b])
    for k in LEADER_KEYS:
        data[k] = (("time", "leader", "axis"), B[k])
    x0r, v0r, a0r = B["x0"][:, c], B["v0"][:, c], B["a0"][:, c]
    r = model.offsets
    data["e"] = (rd, B["q"][b] - r - x0r)
    data["ed"] = (rd, B["qd"][b] - v0r)
    data["xtilde"] = (rd, B["xhat"][b] - x0r)
    data["vtilde"] = (rd, B["vhat"][b] - v0r)
    data["atilde"] = (rd, B["ahat"][b] - a0r)
    data["offsets"] = (("robot", "axis"), r)
    data["cluster"] = (("robot",), c + topo.index_base)
    data["q_initial"] = (("robot", "axis"), draw[0])
    data["qd_initial"] = (("robot", "axis"), draw[1])
    s = sc.simulation
    attrs = {
        "format": FORMAT, "title": f"cftlab run of scenario {sc.name!r}",
        "scenario_name": sc.name, "scenario_source": sc.source, "scenario_toml": toml_text,
        "seed": int(seed), "integrator": s.integrator, "dt": float(s.dt),
        "record_every": float(s.record_every), "t_end": float(s.t_end), "last_time": float(ts[-1]),
        "status": "complete", "backend": backend,
        "cftlab_version": __version__, "graph_convention": GRAPH_CONVENTION,
        "index_base": int(topo.index_base), "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "wall_time_s": float(wall), "batch_size": int(B["q"].shape[0]),
        "initial_state": "numpy.random.default_rng(seed): q ~ U(initial.q), then qd ~ U(initial.qd)",
    }
    ds = xr.Dataset(data, coords={"time": np.asarray(ts, float), "robot": robots, "axis": np.arange(1, d + 1),
                                  "neuron": np.arange(1, m + 1), "leader": leaders}, attrs=attrs)
    units = {"q": "rad", "qd": "rad/s", "tau": "N m", "tau1": "N m", "tau2": "N m", "psi": "N m",
             "F": "N m", "eps": "N m", "e": "rad", "ed": "rad/s", "time": "s"}
    for k, u in units.items():
        ds[k].attrs["units"] = u
    return ds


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
