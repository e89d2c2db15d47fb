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
from typing import Any

import numpy as np
import xarray as xr

from .graph import GRAPH_CONVENTION
from .integrate import integrate, n_steps
from .results import FORMAT, Result
from .scenario import Scenario, load_scenario

__all__ = ["simulate", "simulate_batch", "simulate_batch_tolerant"]

STATE_KEYS = ("q", "qd", "xhat", "vhat", "ahat", "Khat", "varpi")
SIGNAL_KEYS = ("s", "e_hat", "ed_hat", "tau", "tau1", "tau2", "psi", "F", "eps")
LEADER_KEYS = ("x0", "v0", "a0")


class _Recorder:
    """Preallocated buffers filled at every recorded time (batched over samples)."""

    def __init__(self, model, n_rec: int, batch: int) -> None:
        self.model, self.n_rec, self.B = model, n_rec, batch
        lay = model.layout
        shapes = {k: shp for k, (_, shp) in lay.slices.items()}
        N, d = lay.n_robots, lay.dof
        shapes.update({k: (N, d) for k in ("xhat", "vhat", "ahat")})
        self.t = np.empty(n_rec)
        self.buf: dict[str, np.ndarray] = {k: np.empty((batch, n_rec, *shapes[k])) for k in STATE_KEYS}
        for k in SIGNAL_KEYS:
            self.buf[k] = np.empty((batch, n_rec, N, d))
        K = len(model.leaders)
        for k in LEADER_KEYS:
            self.buf[k] = np.empty((n_rec, K, d))

    def __call__(self, k: int, t: float, x: np.ndarray) -> None:
        self.t[k] = t
        parts = self.model.unpack(x)
        for key in STATE_KEYS:
            self.buf[key][:, k] = parts[key]
        sig = self.model.signals(t, x)
        for key in SIGNAL_KEYS:
            self.buf[key][:, k] = sig[key]
        for key in LEADER_KEYS:
            self.buf[key][k] = sig[key]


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


def _resolve(scenario: Scenario | str, overrides: dict[str, Any]) -> Scenario:
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    ov = {k: v for k, v in overrides.items() if v is not None}
    return sc.with_overrides(ov) if ov else sc


def simulate_batch(scenario: Scenario | str, seeds: Sequence[int], *, dt: float | None = None,
                   t_end: float | None = None, integrator: str | None = None,
                   record_every: float | None = None, progress: bool | None = None,
                   initial: Callable[[int], tuple[np.ndarray, ...]] | None = None) -> list[Result]:
    """Simulate several seeds of one scenario in one vectorised integration.

    Parameters
    ----------
    scenario : Scenario or str
        A scenario or a packaged name / path.
    seeds : sequence of int
        One sample per seed; initial states come from ``numpy.random.default_rng(seed)``.
    dt, t_end, integrator, record_every : optional
        Override the scenario's ``simulation`` table (the override is part of the stored scenario).
    progress : bool, optional
        Show a progress bar on runs longer than a second (default: when stderr is a terminal).
    initial : callable, optional
        ``initial(seed) -> (q0, qd0)`` or ``(q0, qd0, xi0)`` replacing the scenario's uniform draw
        (``xi0`` of shape (N, 3, d): initial observer estimates, default 0).

    Raises
    ------
    SimulationDiverged
        At the first non-finite state, naming the time, the sample, the robot and the quantity.
    """
    sc = _resolve(scenario, {"simulation.dt": dt, "simulation.t_end": t_end,
                             "simulation.integrator": integrator, "simulation.record_every": record_every})
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("simulate_batch: at least one seed is required")
    model = sc.build()
    s = sc.simulation
    draws = [(initial or sc.sample_initial)(seed) for seed in seeds]
    x0 = np.stack([model.initial_state(*dr) for dr in draws])
    n_rec = n_steps(s.t_end, s.dt) // n_steps(s.record_every, s.dt, "record_every") + 1
    rec = _Recorder(model, n_rec, len(seeds))
    show = sys.stderr.isatty() if progress is None else progress
    bar = _Progress(s.t_end, f"{sc.name} x{len(seeds)}" if len(seeds) > 1 else sc.name, show)
    t0 = _time.perf_counter()
    try:
        integrate(model.rhs, x0, s.t_end, s.dt, method=s.integrator, record_every=s.record_every,
                  on_record=rec, progress=bar, on_nonfinite=lambda t, x: model.diverged(t, x, seeds))
    finally:
        bar.close()
    wall = _time.perf_counter() - t0
    toml_text = sc.to_toml()
    return [_dataset(model, sc, rec, b, seed, wall, toml_text, draws[b]) for b, seed in enumerate(seeds)]


def simulate(scenario: Scenario | str, seed: int | None = None, **kwargs: Any) -> Result:
    """Simulate one sample of a scenario (see :func:`simulate_batch` for the keyword arguments).

    ``seed`` defaults to the scenario's ``simulation.seed``.
    """
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    return simulate_batch(sc, [sc.simulation.seed if seed is None else seed], **kwargs)[0]


def _dataset(model, sc: Scenario, rec: _Recorder, b: int, seed: int, wall: float, toml_text: str,
             draw: tuple[np.ndarray, ...]) -> Result:
    from . import __version__

    topo = model.topology
    N, d, m = model.layout.n_robots, model.layout.dof, model.layout.n_neurons
    robots = np.arange(N) + topo.index_base
    leaders = np.arange(len(model.leaders)) + topo.index_base
    c = model.cluster_of
    B = rec.buf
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
        "seed": int(seed), "integrator": s.integrator, "dt": float(s.dt), "record_every": float(s.record_every),
        "t_end": float(s.t_end), "last_time": float(rec.t[-1]), "status": "complete",
        "cftlab_version": __version__, "graph_convention": GRAPH_CONVENTION,
        "index_base": int(topo.index_base), "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "wall_time_s": float(wall), "batch_size": int(rec.B),
        "initial_state": "numpy.random.default_rng(seed): q ~ U(initial.q), then qd ~ U(initial.qd)",
    }
    ds = xr.Dataset(data, coords={"time": rec.t.copy(), "robot": robots, "axis": np.arange(1, d + 1),
                                  "neuron": np.arange(1, m + 1), "leader": leaders}, attrs=attrs)
    units = {"q": "rad", "qd": "rad/s", "tau": "N m", "tau1": "N m", "tau2": "N m", "psi": "N m",
             "F": "N m", "eps": "N m", "e": "rad", "ed": "rad/s", "time": "s"}
    for k, u in units.items():
        ds[k].attrs["units"] = u
    return Result(ds)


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
