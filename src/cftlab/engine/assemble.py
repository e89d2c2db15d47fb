r"""The closed loop assembled from its parts (docs/design.md "The engine").

:class:`System` holds a configuration: the graph, the leaders, the true and nominal robot models, the observer,
controller, actuator and disturbance parts, the integrator and the events. Its state layout is
:class:`StateLayout`; its compiled loop is :mod:`cftlab.engine.loop`, composed with the configuration's sizes,
flags and laws (:meth:`System.namespace`, :func:`cftlab.engine.compose.compose`) and cached on disk. The
equations the engine itself adds (neighbourhood errors, local errors, bias forces, plant, lumped uncertainty)
are written once, in :mod:`cftlab.engine.loop`.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError, SimulationDiverged
from .linalg import solve_default
from .loop import ADAPTIVE_STATE
from .tableau import (
    ADAPTIVE,
    LINEARLY_IMPLICIT,
    TABLEAUX,
    fixed_tableau,
    integrator_names,
    step_accepted,
    step_rejected,
)

__all__ = ["ADAPTIVE_STATE", "ROBOTS_MODE_MIN", "SIGNALS", "StateLayout", "System"]

ROBOTS_MODE_MIN = 100    # single samples of at least this many robots split their robots over threads (chunks of
                         # steps): from about this size the threads beat serial on 2 cores; the paper's 10 robots
                         # are one block, which threads only slow down (CHANGELOG.md)
ROBOTS_CHUNK_WORK = 20_000   # robots mode: steps per chunk ~ this / N (about 2 ms of work per chunk) ...
ROBOTS_CHUNK_STEPS = (10, 50)   # ... within these bounds ...
ROBOTS_CHUNK_BYTES = 64 << 20   # ... and within this much memory for a chunk's observer stage states

Arr = NDArray[np.float64]
SIGNALS = ("s", "e_hat", "ed_hat", "tau", "tau1", "tau2", "psi", "F", "eps", "e", "ed", "xtilde", "vtilde", "atilde")

LANES = 16   # robots per block of a controller's lane law (its loop over LANES * d entries vectorises; 16: 2-3 % faster
             # than 8)
LOCAL_BLOCK = 32   # robots per block of the layered step loop (a multiple of LANES)


_LOOP_FILES = ("engine/loop.py", "engine/compose.py")


def _first_complaint(lines: list[str]) -> str:
    """The first line of numba's message that is not a pipeline heading ("Failed in nopython mode ...")."""
    for ln in lines:
        t = re.sub(r"^\w*Error: ", "", ln.strip())
        if t and not t.startswith("Failed in"):
            return t
    return ""


def _compile_message(exc: Exception) -> str:
    """One line from a numba error raised while a kernel compiles: the first user source line it names (not
    numba's, not the loop's) and numba's first specific complaint (numba's terminal colours removed)."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))
    lines = text.splitlines()
    what = _first_complaint(lines)
    if "<intrinsic call>" in what:   # raised inside a far call (engine/farcall.py): the callee's own complaint
        for j, ln in enumerate(lines):
            if "Rejected as the implementation raised a specific error" in ln:
                inner = _first_complaint(lines[j + 1:])
                if inner and "<intrinsic call>" not in inner:
                    what = inner
                    break
    what = what.rstrip(":")
    where = ""
    for j, ln in enumerate(lines):
        m = re.match(r'\s*File "([^"]+)", line (\d+):', ln)
        if m and "numba" not in m.group(1) and not m.group(1).endswith(_LOOP_FILES):
            src = next((lines[k].strip() for k in range(j + 2, min(j + 5, len(lines)))
                        if lines[k].strip() and not lines[k].strip().startswith("^")), "")
            where = f" at {m.group(1)}:{m.group(2)} ({src.split('  #')[0].strip()})"
            break
    return (f"the closed loop's kernel does not compile{where}: {what}. A law must be numba-compilable and must not "
            "allocate arrays: it writes into the arrays it is given (docs/howto/extending.md)")


def _compiles(method: Any) -> Any:
    """A numba error while the kernel compiles (a law numba cannot type, or one that allocates: the loops run
    without reference counting) becomes a one-line ConfigError."""
    @functools.wraps(method)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        from numba.core.errors import NumbaError

        try:
            return method(self, *args, **kwargs)
        except NumbaError as exc:
            raise ConfigError(_compile_message(exc)) from None
    return wrapper


@dataclass(frozen=True)
class Block:
    """A named per-robot state block of the controller, its offset in the robot's controller state and
    how it is recorded (``"full"`` or ``"norm"``: the Frobenius norm only)."""

    name: str
    shape: tuple[int, ...]
    offset: int
    record: str

    @property
    def size(self) -> int:
        return int(np.prod(self.shape, dtype=int))


class StateLayout:
    """Named slices of the flat state vector of N robots with d joints and n_c controller states each."""

    def __init__(self, n_robots: int, dof: int, ctrl_blocks: tuple[tuple[str, tuple[int, ...]], ...],
                 record: dict[str, str] | None = None) -> None:
        self.n_robots, self.dof = n_robots, dof
        rec = record or {}
        o = 0
        blocks = []
        for name, shape in ctrl_blocks:
            b = Block(name, tuple(shape), o, rec.get(name, "full"))
            blocks.append(b)
            o += b.size
        self.ctrl_blocks = tuple(blocks)
        self.nc = o
        N, d = n_robots, dof
        self.oq, self.oqd, self.oxi, self.oc = 0, N * d, 2 * N * d, 5 * N * d
        self.size = 5 * N * d + N * self.nc
        # recorded numbers per robot: q, qd, xi, then each controller block (full or its norm)
        self.rec_fields: list[tuple[str, int, tuple[int, ...]]] = [("q", 0, (d,)), ("qd", d, (d,)),
                                                                   ("xi", 2 * d, (3, d))]
        p = 5 * d
        for b in self.ctrl_blocks:
            if b.record == "none":   # engine state that is not a result (a sampled controller's hold)
                continue
            shp = b.shape if b.record == "full" else ()
            name = b.name if b.record == "full" else f"{b.name}_norm"
            self.rec_fields.append((name, p, shp))
            p += int(np.prod(shp, dtype=int))
        self.n_rec = p

    def unpack(self, x: Arr) -> dict[str, Arr]:
        """Views of every block, shape ``(..., N, *block_shape)``; ``xhat``, ``vhat``, ``ahat`` too."""
        lead = x.shape[:-1]
        N, d = self.n_robots, self.dof
        out = {"q": x[..., self.oq:self.oqd].reshape(*lead, N, d),
               "qd": x[..., self.oqd:self.oxi].reshape(*lead, N, d),
               "xi": x[..., self.oxi:self.oc].reshape(*lead, N, 3, d)}
        ctrl = x[..., self.oc:].reshape(*lead, N, self.nc)
        for b in self.ctrl_blocks:
            out[b.name] = ctrl[..., b.offset:b.offset + b.size].reshape(*lead, N, *b.shape)
        out["xhat"], out["vhat"], out["ahat"] = out["xi"][..., 0, :], out["xi"][..., 1, :], out["xi"][..., 2, :]
        return out

    def pack(self, parts: dict[str, Arr], lead: tuple[int, ...] = ()) -> Arr:
        """Flat state from blocks (missing controller blocks are zero)."""
        x = np.zeros((*lead, self.size))
        v = self.unpack(x)
        for k in ("q", "qd", "xi", *(b.name for b in self.ctrl_blocks)):
            if k in parts:
                v[k][...] = parts[k]
        return x

    def block_names(self) -> tuple[str, ...]:
        """Names of the state blocks: ``q``, ``qd``, ``xi`` and the controller's."""
        return ("q", "qd", "xi", *(b.name for b in self.ctrl_blocks))

    def per_block(self, values: float | dict[str, float], default: float | None = None) -> Arr:
        """A flat vector holding ``values[block]`` on each block's entries (a number: on all of them)."""
        if not isinstance(values, dict):
            return np.full(self.size, float(values))
        unknown = sorted(set(values) - set(self.block_names()))
        if unknown:
            raise ConfigError(f"{unknown[0]!r} is not a state block (blocks: {', '.join(self.block_names())})")
        missing = [k for k in self.block_names() if k not in values]
        if missing and default is None:
            raise ConfigError(f"no value for the state block {missing[0]!r}")
        out = np.empty(self.size)
        v = self.unpack(out)
        for k in self.block_names():
            v[k][...] = float(values.get(k, default))
        return out

    def locate(self, flat_index: int) -> tuple[str, int, str]:
        """``(quantity, robot, component)`` of an index into the flat state (0-based robot)."""
        d = self.dof
        j = int(flat_index)
        if j < self.oqd:
            return "q", j // d, str(j % d)
        if j < self.oxi:
            j -= self.oqd
            return "qd", j // d, str(j % d)
        if j < self.oc:
            j -= self.oxi
            i, rem = divmod(j, 3 * d)
            return ("xhat", "vhat", "ahat")[rem // d], i, str(rem % d)
        j -= self.oc
        i, rem = divmod(j, self.nc)
        for b in self.ctrl_blocks:
            if b.offset <= rem < b.offset + b.size:
                idx = np.unravel_index(rem - b.offset, b.shape) if b.shape else ()
                return b.name, i, ",".join(str(int(u)) for u in idx)
        raise IndexError(flat_index)


def _fd_step(x: Arr, f0: Arr, h: float | None) -> float:
    """Finite-difference step of the Jacobian estimates: ``h |f(x)|`` (one step's increment) when a step is
    given, else ``1e-7 max(1, |x|)``."""
    eps = 1e-7 * max(1.0, float(np.linalg.norm(x)))
    return eps if h is None else max(eps * 0.1, float(h) * float(np.linalg.norm(f0)))


class System:
    """The assembled closed loop of one configuration (true plant, nominal model, parts, graph).

    Parameters
    ----------
    topology : cftlab.graph.Topology
    leaders : cftlab.model.leaders.LeaderSet
        One leader per cluster (leader k drives cluster k).
    plant, nominal : cftlab.model.robots.Robot
        True and nominal robot models (the controller sees only the nominal one).
    offsets : ndarray, shape (N, d)
        Formation offsets ``r_i``.
    observer, controller, actuator, disturbance : parts
    integrator : str
        A key of :data:`cftlab.engine.tableau.TABLEAUX` or :data:`cftlab.engine.tableau.ADAPTIVE`.
    damping : float, optional
        RKC's damping epsilon for an ``rkcS`` integrator (default 2/13).
    record : dict, optional
        ``{block: "full" | "norm"}`` for the controller blocks (default: the controller's ``record_modes``; a
        block it does not name is recorded in full).
    """

    def __init__(self, topology: Any, leaders: Any, plant: Any, nominal: Any, offsets: Arr, observer: Any,
                 controller: Any, actuator: Any, disturbance: Any, integrator: str = "rk4",
                 record: dict[str, str] | None = None, events: Any = None, damping: float | None = None,
                 sampling: Any = None) -> None:
        N = topology.n
        self.scenario_name = self.controller_kind = ""   # set by the scenario that builds it (for the notice)
        self.events = events if events is not None and events.any else None
        d = plant.dof
        if plant.n_robots != N or nominal.n_robots != N:
            raise ConfigError(f"robots: {plant.n_robots} true and {nominal.n_robots} nominal robots for a graph of {N}")
        if nominal.dof != d:
            raise ConfigError(f"robots: the nominal model has {nominal.dof} joints, the true one {d}")
        if len(leaders) != topology.n_clusters:
            raise ConfigError(f"leaders: {len(leaders)} leaders for {topology.n_clusters} clusters")
        offsets = np.ascontiguousarray(offsets, dtype=float)
        if offsets.shape != (N, d):
            raise ConfigError(f"formation.offsets: expected shape ({N}, {d}), got {offsets.shape}")
        if integrator not in TABLEAUX and integrator not in ADAPTIVE and integrator not in LINEARLY_IMPLICIT:
            raise ConfigError(f"simulation.integrator = {integrator!r}: expected one of {integrator_names()}")
        self.implicit = integrator in LINEARLY_IMPLICIT
        if self.implicit:
            from .rosenbrock import MAX_OBSERVER

            if 3 * N * d > MAX_OBSERVER:
                raise ConfigError(f"simulation.integrator = {integrator!r}: the observer block has 3 N d = {3 * N * d} "
                                  f"entries, and the linearly implicit method factors it densely (at most "
                                  f"{MAX_OBSERVER}); use bs3, dopri5 or a fixed-step method for this network")
        self.topology, self.leaders = topology, leaders
        self.plant, self.nominal = plant, nominal
        self.offsets = offsets
        self.observer, self.controller = observer, controller
        self.actuator, self.disturbance = actuator, disturbance
        self.adaptive = integrator in ADAPTIVE or self.implicit
        try:
            fixed = None if self.adaptive and damping is None else fixed_tableau(integrator, damping)
        except ValueError as exc:
            raise ConfigError(f"simulation.damping {exc}") from None
        self.tableau: Any = (LINEARLY_IMPLICIT[integrator] if self.implicit else
                             ADAPTIVE[integrator] if fixed is None else fixed)
        rec = dict(getattr(controller, "record_modes", {})) if record is None else dict(record)
        from ..model.sampling import Sampling

        self.sampling = sampling if sampling is not None else Sampling(dof=d)
        if (self.sampling.controller or self.sampling.observer) and self.adaptive:
            what = "controller.period" if self.sampling.controller else "observer.period"
            raise ConfigError(f"{what}: a sampled layer needs a fixed-step integrator (its samples fall on steps); "
                              f"simulation.integrator = {integrator!r} adapts its step")
        own = tuple(getattr(controller, "blocks", ()))
        self.nc_own = StateLayout(N, d, own).nc
        held = self.sampling.blocks(d)
        rec.update({name: "none" for name, _ in held})
        self.layout = StateLayout(N, d, own + held, rec)
        L = topology.laplacian_sparse().tocsr()
        L.sort_indices()
        self.indptr = L.indptr.astype(np.int64)
        self.indices = L.indices.astype(np.int64)
        self.ldata = L.data.astype(float)
        if self.events is not None:   # the union pattern of every interval's Laplacian (docs/model.md §12)
            self.indptr, self.indices = self.events.indptr, self.events.indices
            self.ldata = np.ascontiguousarray(self.events.ldata[0])
        self.external: Any = None   # an external true plant (cftlab.plants): set by the scenario that builds it
        self._external_plants: dict[int, tuple[Any, Arr]] = {}   # sample -> (its plant, the torque it applies)
        self.bpin = np.ascontiguousarray(topology.pinning, dtype=float)
        self.cluster_of = np.ascontiguousarray(topology.cluster_of, dtype=np.int64)

    @property
    def n_robots(self) -> int:
        return self.layout.n_robots

    @property
    def dof(self) -> int:
        return self.layout.dof

    # ------------------------------------------------------------------ kernel
    @property
    def has_lanes(self) -> bool:
        """True when the controller has a lane law (``lanes``: its per-joint powers for a block of robots)."""
        return "lanes" in type(self.controller).laws

    @property
    def has_projection(self) -> bool:
        """True when the controller projects its state back onto a set after every step (law ``project``)."""
        return "project" in type(self.controller).laws and bool(getattr(self.controller, "projects", True))

    def namespace(self) -> dict[str, Any]:
        """The configuration as the loop's globals (:mod:`cftlab.engine.loop`): sizes, flags, the record's table
        and the part laws, by the names the loop uses."""
        from ..engine.compose import sequence

        lay = self.layout
        d = lay.dof
        ctrl = type(self.controller).laws
        pl, nl = self.plant.engine_laws(), self.nominal.engine_laws()
        nft, nfn = int(self.plant.n_features), int(self.nominal.n_features)
        events = self.events is not None and self.events.any
        work = int(getattr(self.controller, "work_size", d))
        nlv = int(getattr(self.controller, "lane_values", 0)) if self.has_lanes else 0
        wants = self.check_nominal_terms()
        rec = [(b.offset, b.size, pos, int(b.record != "full")) for b, (_, pos, _) in
               zip([b for b in lay.ctrl_blocks if b.record != "none"], lay.rec_fields[3:], strict=True)]
        smp = self.sampling
        nc0 = self.nc_own
        ns: dict[str, Any] = {
            "D": d, "NC": lay.nc, "NW1": max(work, 1), "LANES": LANES, "LD": LANES * d,
            "LB": LOCAL_BLOCK, "D3": 3 * d, "NSB": d * (d + 2), "HAS_LANES": self.has_lanes, "NLV": nlv,
            "NLV1": max(nlv, 1), "NFT": nft, "NFN": nfn, "NFB": max(nft, nfn, 1),
            "SHARE_FEATURES": bool(nft and nfn and type(self.nominal) is type(self.plant) and not events),
            "TRUE_HAS_BIAS": self.plant.has_bias_law(), "NOM_HAS_BIAS": self.nominal.has_bias_law(),
            "NOM_GRAVITY": "g" in wants,
            "EVENTS": events, "PROJECTS": self.has_projection,
            "CTRL_SAMPLED": smp.controller, "OBS_SAMPLED": smp.observer, "quantise": smp.law,
            "NC0": nc0, "NC01": max(nc0, 1), "OHOLD": nc0, "OPEND": nc0 + 4 * d, "OQP": nc0 + 8 * d,
            "REC_TAB": np.array(rec, dtype=np.int64).reshape(-1, 4),
            "leaders_at": sequence(self.leaders.laws()),
            "dist_law": type(self.disturbance).laws["disturb"],
            "obs_law": type(self.observer).laws["observer"],
            "ctrl_law": ctrl["control"],
            "act_law": type(self.actuator).laws["actuate"],
            "true_mass": pl["mass"], "true_gravity": pl["gravity"], "true_solve": pl.get("solve", solve_default),
            "nom_mass": nl["mass"], "nom_gravity": nl["gravity"],
            "step_rejected": step_rejected, "step_accepted": step_accepted,
        }
        for m, laws in (("true", pl), ("nom", nl)):
            for k in ("bias", "coriolis", "features"):
                if k in laws:
                    ns[f"{m}_{k}"] = laws[k]
        if self.has_projection:
            ns["ctrl_project"] = ctrl["project"]
        if self.has_lanes:
            ns["ctrl_lanes"] = ctrl["lanes"]
        if events:   # the events part's laws (cftlab.model.events.EventSet.laws)
            ns.update(type(self.events).laws)
        return ns

    def check_nominal_terms(self) -> set[str]:
        """The nominal model's terms the controller asks for apart (``nominal_terms``: ``C``, ``g``); a Coriolis
        matrix from a model that has no coriolis law is refused in one line."""
        wants = set(getattr(self.controller, "nominal_terms", ()))
        if "C" in wants and self.nominal.has_bias_law():
            raise ConfigError(f"controller.kind = {self.controller_kind or type(self.controller).__name__!r} needs "
                              f"the nominal model's Coriolis matrix C0, and robots.model = "
                              f"{getattr(self.nominal, 'kind', '?')!r} gives only h0 = C0 q' + g0 (no coriolis law)")
        return wants

    @cached_property
    def kernel(self) -> Any:
        """The compiled loop of this configuration (:mod:`cftlab.engine.loop` composed with :meth:`namespace`;
        compiled on first use of each entry point, and disk-cached)."""
        from . import loop
        from .compose import compose

        return compose(loop, self.namespace(), f"loop_d{self.dof}", label=self.label)

    @property
    def label(self) -> str:
        """The configuration in words (the compile notice names it): controller, robots, integrator."""
        ctrl = self.controller_kind or type(self.controller).__name__
        kind = getattr(self.plant, "kind", None) or type(self.plant).__name__
        return (f"{self.scenario_name + ': ' if self.scenario_name else ''}{ctrl} controller, {self.n_robots} "
                f"{kind} robots of {self.dof} joints, {self.tableau.name}"
                f"{', events' if self.events is not None else ''}")

    def _consts(self, h: float | None = None) -> tuple[Any, ...]:
        """The loop's trailing arguments: sizes, graph, parameters of every part, the events' tables and the
        sampling parameters for steps of ``h`` (None: an evaluation)."""
        lay = self.layout
        return (lay.n_robots, lay.oq, lay.oqd, lay.oxi, lay.oc, self.indptr, self.indices, self.ldata, self.bpin,
                self.cluster_of, self.offsets, len(self.leaders), self.leaders.params(), self.disturbance.params(),
                self.observer.params(), self.controller.params(), self.actuator.params(), self.plant.params(),
                self.nominal.params(), self._event_params(), self.sampling.params(h))

    def _event_params(self, lo: int = 0, hi: int | None = None) -> Any:
        """The events' tables of samples lo..hi-1; None without events (the loop's event code is pruned then, and
        a call between its compiled functions does not carry the tables' two hundred fields)."""
        return None if self.events is None else self.events.params(lo, hi)

    # ------------------------------------------------------------------ evaluation
    def _check_state(self, X: Arr, what: str) -> None:
        """The compiled kernel does not check bounds: refuse a state of the wrong shape here."""
        if X.ndim != 2 or X.shape[1] != self.layout.size:
            raise ValueError(f"{what}: x must have shape (n,) or (B, n) with n = {self.layout.size} (layout of "
                             f"{self.n_robots} robots, d = {self.dof}), got {np.shape(X)}")

    @_compiles
    def _eval(self, t: float, x: Arr, want: bool) -> tuple[Arr, Arr]:
        X = np.ascontiguousarray(np.atleast_2d(np.asarray(x, dtype=float)))
        self._check_state(X, "System.rhs")
        lead = self.leaders
        if lead.has_table and (lead._table_h is None or float(t) > lead._table_T + 1e-12):
            # tabulate only when the table does not cover t: a run's table (its half-step grid) must survive
            # the evaluations of the stability check made during that run
            lead.tabulate(max(float(t), 1e-3), 1e-3 if lead._table_h is None else lead._table_h)
        DX = np.empty_like(X)
        SIG = np.zeros((X.shape[0], self.n_robots, len(SIGNALS), self.dof))
        self.kernel.rhs_eval(float(t), X, DX, SIG, want, *self._consts())
        return DX, SIG

    def rhs(self, t: float, x: Arr) -> Arr:
        """``dx/dt`` of the whole closed loop; ``x`` has shape ``(n,)`` or ``(B, n)``."""
        return self._eval(t, x, False)[0].reshape(np.shape(x))

    def signals(self, t: float, x: Arr) -> dict[str, Arr]:
        """Internal signals at ``(t, x)``: every name of :data:`SIGNALS` with shape ``(B, N, d)``, plus ``qdd``
        and the leader states ``x0, v0, a0`` of shape ``(K, d)``."""
        DX, SIG = self._eval(t, x, True)
        out = {k: SIG[:, :, j] for j, k in enumerate(SIGNALS)}
        out["qdd"] = self.layout.unpack(DX)["qd"]
        g = self.leaders.gamma(t)
        out.update(x0=g[:, 0], v0=g[:, 1], a0=g[:, 2])
        return out

    def n_records(self, k0: int, k1: int, stride: int, final: bool) -> int:
        """Recorded points of a chunk: steps k in [k0, k1) with k % stride == 0, plus k1 when final."""
        first = -(-k0 // stride)
        n = max(0, (k1 - 1) // stride - first + 1) if k1 > k0 else 0
        return n + (1 if final and k1 % stride == 0 else 0)

    @staticmethod
    def threads() -> int:
        """Worker threads for batches: ``CFTLAB_THREADS`` or the usable cores."""
        import os

        env = os.environ.get("CFTLAB_THREADS")
        if env:
            return max(1, int(env))
        try:
            return max(1, len(os.sched_getaffinity(0)))
        except AttributeError:  # pragma: no cover - not Linux
            return max(1, os.cpu_count() or 1)

    def choose_mode(self, batch: int) -> str:
        """``serial``, ``samples`` (threads own whole samples) or ``robots`` (one sample of at least
        ``ROBOTS_MODE_MIN`` robots in chunks of steps, its robots shared by the threads; on one thread the chunks
        alone are 3-5 % faster than serial for N = 1,000-10,000). The kernels release the GIL and idle threads wait
        passively, so a loaded machine degrades to one core instead of spinning."""
        if batch >= 2:
            return "samples" if self.threads() >= 2 else "serial"
        if self.events is not None and self.events.network:   # the delay line lives in the serial step loop
            return "serial"
        return "robots" if self.n_robots >= ROBOTS_MODE_MIN else "serial"

    @_compiles
    def run(self, X: Arr, k0: int, k1: int, h: float, stride: int, final: bool, mode: str | None = None,
            out: tuple[NDArray[np.float32], NDArray[np.float32]] | None = None
            ) -> tuple[NDArray[np.float32], NDArray[np.float32], Arr, NDArray[np.int64]]:
        """Advance ``X`` (B, n) in place from step ``k0`` to ``k1`` of size ``h``.

        Returns ``(REC, RSIG, RLEAD, FAIL)``: recorded states (n_rec, B, N, n_rec_state) and signals
        (n_rec, B, N, n_signals, d) in float32, leader states (n_rec, K, 3, d), and per sample the step at which
        the state stopped being finite (-1: never). ``out = (REC, RSIG)``: C-contiguous float32 arrays of those
        shapes to record into (a caller's record store), returned as REC and RSIG.
        """
        self._check_state(X, "System.run")
        if self.adaptive:
            raise ValueError(f"System.run: {self.tableau.name} is adaptive; use System.run_adaptive")
        if X.dtype != np.float64 or not X.flags.c_contiguous:
            raise ValueError("System.run: X must be a C-contiguous float64 array (it is advanced in place)")
        B = X.shape[0]
        mode = mode or self.choose_mode(B)
        if mode not in ("serial", "samples", "robots"):
            raise ValueError(f"mode = {mode!r}: expected 'serial', 'samples' or 'robots'")
        if mode == "robots" and B != 1:
            raise ValueError("mode 'robots' advances a single sample")
        if mode == "robots" and self.events is not None and self.events.network:
            mode = "serial"
        if self.events is not None and k0 == 0:
            self.events.prepare(B)
        nr = self.n_records(k0, k1, stride, final)
        lay = self.layout
        shapes = ((nr, B, lay.n_robots, lay.n_rec), (nr, B, lay.n_robots, len(SIGNALS), lay.dof))
        if out is None:
            REC, RSIG = np.zeros(shapes[0], dtype=np.float32), np.zeros(shapes[1], dtype=np.float32)
        else:
            REC, RSIG = out
            for a, shp in zip(out, shapes, strict=True):
                if a.shape != shp or a.dtype != np.float32 or not a.flags.c_contiguous:
                    raise ValueError(f"System.run: out arrays must be C-contiguous float32 of shapes {shapes}")
        RLEAD = np.zeros((nr, len(self.leaders), 3, lay.dof))
        FAIL = np.full(B, -1, dtype=np.int64)
        tab = self.tableau
        hA = np.ascontiguousarray(h * tab.A)
        hB = np.ascontiguousarray(h * tab.b)
        fn = self._run_serial
        consts = self._consts(h)
        cc = np.ascontiguousarray(tab.c)
        if self.external is not None:
            self._run_external(X, k0, k1, h, stride, final, hA, hB, cc, REC, RSIG, RLEAD, FAIL, consts)
            return REC, RSIG, RLEAD, FAIL
        if mode == "robots":
            self._run_robots(X, k0, k1, h, stride, final, hA, hB, cc, REC, RSIG, RLEAD, FAIL, consts)
            return REC, RSIG, RLEAD, FAIL
        T = min(self.threads(), B) if mode == "samples" else 1
        if T <= 1:
            fn(X, int(k0), int(k1), float(h), int(stride), bool(final), hA, hB, cc, REC, RSIG, RLEAD, FAIL, consts)
            return REC, RSIG, RLEAD, FAIL
        from concurrent.futures import ThreadPoolExecutor

        bounds = [(B * j) // T for j in range(T + 1)]

        def work(j: int) -> None:   # X[lo:hi] and FAIL[lo:hi] are contiguous views: advanced in place
            lo, hi = bounds[j], bounds[j + 1]
            Rj = np.empty((nr, hi - lo, lay.n_robots, lay.n_rec), dtype=np.float32)
            Sj = np.empty((nr, hi - lo, lay.n_robots, len(SIGNALS), lay.dof), dtype=np.float32)
            Lj = RLEAD if lo == 0 else np.zeros_like(RLEAD)
            fn(X[lo:hi], int(k0), int(k1), float(h), int(stride), bool(final), hA, hB, cc, Rj, Sj, Lj, FAIL[lo:hi],
               (*consts[:-2], self._event_params(lo, hi), consts[-1]))
            REC[:, lo:hi], RSIG[:, lo:hi] = Rj, Sj

        with ThreadPoolExecutor(T) as pool:
            list(pool.map(work, range(T)))
        return REC, RSIG, RLEAD, FAIL

    @property
    def _nlb(self) -> int:
        """Length of the layered loop's block work array: q, qd (LOCAL_BLOCK, d) and the controller's state."""
        return LOCAL_BLOCK * (2 * self.layout.dof + self.layout.nc)

    def _chunk_steps(self, S: int, steps: int) -> int:
        """Steps per chunk of the layered loops: about ROBOTS_CHUNK_WORK / N within ROBOTS_CHUNK_STEPS and
        ROBOTS_CHUNK_BYTES of the observer's stage states; one with a delay line or packet loss (their state
        cannot be restored to a chunk's start)."""
        if self.events is not None and self.events.network:
            return 1
        lo_m, hi_m = ROBOTS_CHUNK_STEPS
        N = self.n_robots
        return max(1, min(hi_m, max(lo_m, ROBOTS_CHUNK_WORK // N), ROBOTS_CHUNK_BYTES // (8 * S * self.layout.oc),
                          steps))

    def _run_serial(self, X: Arr, k0: int, k1: int, h: float, stride: int, final: bool, hA: Arr, hB: Arr, cc: Arr,
                    REC: Any, RSIG: Any, RLEAD: Arr, FAIL: Any, consts: tuple[Any, ...]) -> None:
        """The serial loop on the samples of ``X`` with its work arrays (``run_serial_core`` runs without reference
        counting, so it cannot allocate), and the record at ``k1`` when ``final``."""
        k = self.kernel
        lay = self.layout
        _B, n = X.shape
        S, N, d, K = len(hB), lay.n_robots, lay.dof, len(self.leaders)
        SG = np.empty((N, len(SIGNALS), d))
        G = np.zeros((K, 3, d))
        m = self._chunk_steps(S, k1 - k0)
        no = lay.oc   # the observer's stage states are entries oxi..oc-1: rows of oc entries suffice
        k.run_serial_core(X, k0, k1, h, stride, final, hA, hB, cc, REC, RSIG, RLEAD, FAIL, *consts, np.empty((S, no)),
                          np.empty((m, S, no)), SG, np.zeros((m, S, K, 3, d)), np.zeros((m, S, d)),
                          np.zeros((S + 2, self._nlb)), np.empty(n), G, np.zeros(d))

    def spectral_radius(self, t: float, x: Arr, h: float | None = None, iterations: int = 30, seed: int = 0
                        ) -> float:
        """Estimate of the largest ``|lambda|`` of the Jacobian of :meth:`rhs` at ``(t, x)`` (one sample).

        Power iteration on finite-difference products ``J v ~ (f(x + eps v) - f(x)) / eps``: every robot's
        boundary layer, observer and plant are in ``J``, so this finds the fastest mode of the network. The
        value is a lower bound that is sharp when one real eigenvalue dominates (the boundary layer's case).
        With a step ``h`` the difference is taken over ``eps = h |f(x)|``, the size of one step's increment:
        the observer's sig(Φ)^(1/2) and the controller's |ê|^(1/45 - 1) are not Lipschitz at 0, and an
        infinitesimal difference there measures a slope that no step of size h sees.
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        f0 = self.rhs(t, x)
        v = np.random.default_rng(seed).normal(size=x.size)
        v /= np.linalg.norm(v)
        eps = _fd_step(x, f0, h)
        est = 0.0
        for _ in range(iterations):
            w = (self.rhs(t, x + eps * v) - f0) / eps
            nw = float(np.linalg.norm(w))
            if not np.isfinite(nw) or nw == 0.0:
                break
            est = nw
            v = w / nw
        return est

    def dominant_eigenvalues(self, t: float, x: Arr, h: float | None = None, k: int = 4) -> NDArray[np.complex128]:
        """The ``k`` eigenvalues of largest modulus of the Jacobian of :meth:`rhs` at ``(t, x)`` (one sample).

        The closed loop's Jacobian is block lower-triangular (docs/model.md §5-§6): the observer states ξ of all
        robots do not depend on any robot's joint or controller state, and robot i's local layer (q_i, q̇_i and
        its controller state) depends only on its own states and ξ_i. Its spectrum is therefore the observer
        block's together with every robot's local block:

        * the local blocks exactly, from 2d + n_c batched finite differences (component c of every robot at
          once: no robot's local layer sees another's), then the eigenvalues of the blocks in decreasing
          order of a bound on their spectral radius (the least of the infinity, one and Frobenius norms) until
          that bound falls below the k-th largest modulus found;
        * the observer block densely when it has at most 240 entries, else by Arnoldi iteration
          (``scipy.sparse.linalg.eigs``) restricted to the ξ entries, falling back to power iteration.

        The differences are taken over one step's increment as in :meth:`spectral_radius`. The cost is
        O(N) evaluations of the network, not the O(N)-dimensional Arnoldi process on the whole state that
        made the check cost 7x the run at N = 1,000.
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        lay = self.layout
        f0 = self.rhs(t, x)
        eps = _fd_step(x, f0, h)
        # observer block
        ox = np.arange(lay.oxi, lay.oc)
        no = ox.size
        lam = [np.zeros(0, dtype=complex)]
        if no <= 240:
            Xo = np.repeat(x[None], no, axis=0)
            Xo[np.arange(no), ox] += eps
            Jo = ((self.rhs(t, Xo)[:, ox] - f0[ox][None]) / eps).T
            if np.isfinite(Jo).all():   # a non-finite derivative is the divergence report's business
                lam.append(np.linalg.eigvals(Jo))
        else:
            lam.append(self._observer_arnoldi(t, x, f0, eps, ox, k, h))
        Jl = self.local_jacobian(t, x, f0, eps)
        Jl = Jl[np.isfinite(Jl).all(axis=(1, 2))]
        # blocks in decreasing order of a bound on their spectral radius (the least of the infinity, one and
        # Frobenius norms): stop when the next bound is below the k-th largest modulus found (exact; most blocks
        # of a large network are skipped: at N = 1,000 the 1-norm leaves 10 blocks above it, the infinity norm 148)
        aJ = np.abs(Jl)
        bound = (np.minimum.reduce([aJ.sum(axis=2).max(axis=1), aJ.sum(axis=1).max(axis=1),
                                    np.sqrt((aJ * aJ).sum(axis=(1, 2)))]) if len(Jl) else np.zeros(0))
        order = np.argsort(-bound)
        for lo in range(0, len(order), 32):
            found = np.sort(np.abs(np.concatenate(lam)))[::-1]
            if len(found) >= k and bound[order[lo]] < found[k - 1]:
                break
            lam.append(np.linalg.eigvals(Jl[order[lo:lo + 32]]).reshape(-1))
        out = np.concatenate(lam)
        return out[np.argsort(-np.abs(out))][:k]

    def local_index(self) -> NDArray[np.int64]:
        """The flat indices of every robot's local entries (q_i, q̇_i, controller state), shape (N, 2d + n_c)."""
        lay = self.layout
        N, d, nc = lay.n_robots, lay.dof, lay.nc
        return np.concatenate([lay.oq + np.arange(N * d).reshape(N, d), lay.oqd + np.arange(N * d).reshape(N, d),
                               lay.oc + np.arange(N * nc).reshape(N, nc)], axis=1)

    def local_jacobian(self, t: float, x: Arr, f0: Arr, delta: float | Arr, f: Any = None) -> Arr:
        """Every robot's local block of the difference Jacobian of :meth:`rhs` at ``(t, x)``, shape (N, m, m) with
        m = 2d + n_c, from m evaluations: column c of every block at once (no robot's local layer sees
        another's). ``delta``: the difference step, a number or one per entry of :meth:`local_index` (N, m);
        ``f(t, X)``: the right-hand side (default :meth:`rhs`)."""
        idx = self.local_index()
        m = idx.shape[1]
        dl = np.broadcast_to(np.asarray(delta, dtype=float), idx.shape).T      # (column, robot)
        X = np.repeat(np.asarray(x, dtype=float).reshape(1, -1), m, axis=0)
        X[np.arange(m)[:, None], idx.T] += dl
        F = (f or self.rhs)(t, X)
        return np.transpose((F[:, idx] - f0[idx][None]) / dl[:, :, None], (1, 2, 0))   # (robot, row, column)

    def _observer_arnoldi(self, t: float, x: Arr, f0: Arr, eps: float, ox: Arr, k: int, h: float | None
                          ) -> NDArray[np.complex128]:
        """Largest-modulus eigenvalues of the observer block (ξ entries ``ox``) by Arnoldi iteration."""
        from scipy.sparse.linalg import ArpackError, ArpackNoConvergence, LinearOperator, eigs

        no = ox.size

        y = x[None].copy()
        dy = np.empty_like(y)
        consts = self._consts()   # the parts' parameters (0.1 ms to gather: 30 % of a product at N = 1,000)

        def mv(v: Arr) -> Arr:   # the observer layer alone (it reads no robot state): 15 % of a whole evaluation
            v = np.asarray(v, dtype=float).reshape(-1)
            nv = float(np.linalg.norm(v))
            if nv == 0.0:
                return np.zeros(no)
            y[0, ox] = x[ox] + (eps / nv) * v
            self.kernel.obs_rhs(float(t), y, dy, *consts)
            return (dy[0, ox] - f0[ox]) * (nv / eps)

        op = LinearOperator((no, no), matvec=mv, dtype=float)
        try:
            return eigs(op, k=k, which="LM", tol=1e-3, maxiter=30, v0=np.random.default_rng(0).normal(size=no),
                        return_eigenvectors=False)
        except (ArpackNoConvergence, ArpackError):   # the whole loop's fastest modulus bounds the block's
            return np.array([-self.spectral_radius(t, x, h=h)], dtype=complex)

    def adaptive_state(self, B: int, h0: float | Arr) -> Arr:
        """Initial per-sample integration state of :meth:`run_adaptive` (columns :data:`ADAPTIVE_STATE`)."""
        ST = np.zeros((B, len(ADAPTIVE_STATE)))
        ST[:, 1] = h0
        ST[:, 2] = 1e-4
        ST[:, 5] = np.inf
        return ST

    def initial_step(self, t: float, X: Arr, rtol: float, ATOL: Arr) -> Arr:
        """Per-sample first trial step (Hairer, Norsett & Wanner, Solving ODEs I, §II.4), from two evaluations."""
        X = np.atleast_2d(X)
        f0 = self.rhs(t, X)
        sc = ATOL + rtol * np.abs(X)
        d0 = np.sqrt(np.mean((X / sc) ** 2, axis=1))
        d1 = np.sqrt(np.mean((f0 / sc) ** 2, axis=1))
        h0 = np.where((d0 < 1e-5) | (d1 < 1e-5), 1e-6, 0.01 * d0 / np.maximum(d1, 1e-300))
        f1 = self.rhs(t, X + h0[:, None] * f0)
        d2 = np.sqrt(np.mean(((f1 - f0) / sc) ** 2, axis=1)) / h0
        k = self.tableau.error_order + 1
        big = np.maximum(d1, d2)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            h1 = np.where(big <= 1e-15, np.maximum(1e-6, h0 * 1e-3), (0.01 / np.maximum(big, 1e-300)) ** (1.0 / k))
        h = np.minimum(100 * h0, h1)
        # a non-finite second evaluation (a violent start) gives no estimate: start small, the controller adapts
        return np.where(np.isfinite(h) & (h > 0), h, np.minimum(h0 * 1e-3, 1e-6))

    @_compiles
    def run_adaptive(self, X: Arr, ST: Arr, RT: Arr, rbase: int, rlim: int, tstop: float, rtol: float, ATOL: Arr,
                     hmax: float, hmin: float, mode: str | None = None
                     ) -> tuple[NDArray[np.float32], NDArray[np.float32], Arr, Arr]:
        """Advance ``X`` (B, n) in place under error control, recording ``RT[rbase:rlim]`` by dense output.

        ``ST`` (from :meth:`adaptive_state`) carries every sample's time, step and statistics across calls;
        a call ends when every sample has recorded up to ``rlim`` (or failed). Returns ``(REC, RSIG, RLEAD,
        FAIL)`` with ``rlim - rbase`` rows, and per sample the time at which the step fell below ``hmin``
        (-1: never; X then holds the rejected trial state when it was not finite).
        """
        self._check_state(X, "System.run_adaptive")
        if self.implicit:
            from .rosenbrock import run_rosenbrock

            ATOL = np.ascontiguousarray(np.broadcast_to(np.asarray(ATOL, float), (self.layout.size,)))
            return run_rosenbrock(self, self.tableau, X, ST, RT, rbase, rlim, tstop, rtol, ATOL, hmax, hmin)
        if not self.adaptive:
            raise ValueError(f"System.run_adaptive: {self.tableau.name} is a fixed-step method; use System.run")
        if X.dtype != np.float64 or not X.flags.c_contiguous:
            raise ValueError("System.run_adaptive: X must be a C-contiguous float64 array (it is advanced in place)")
        B = X.shape[0]
        if ST.shape != (B, len(ADAPTIVE_STATE)):
            raise ValueError(f"System.run_adaptive: ST must have shape ({B}, {len(ADAPTIVE_STATE)})")
        ATOL = np.ascontiguousarray(np.broadcast_to(np.asarray(ATOL, float), (self.layout.size,)))
        lay = self.layout
        nr = rlim - rbase
        REC = np.zeros((nr, B, lay.n_robots, lay.n_rec), dtype=np.float32)
        RSIG = np.zeros((nr, B, lay.n_robots, len(SIGNALS), lay.dof), dtype=np.float32)
        RLEAD = np.zeros((nr, len(self.leaders), 3, lay.dof))
        FAIL = np.full(B, -1.0)
        tab = self.tableau
        targs = (np.ascontiguousarray(tab.A), np.ascontiguousarray(tab.e), np.ascontiguousarray(tab.c),
                 np.ascontiguousarray(tab.P), 1.0 / (tab.error_order + 1), int(tab.stiff_stage),
                 float(tab.stability_limit))
        RT = np.ascontiguousarray(RT, dtype=float)
        core = self.kernel.run_adaptive_core
        consts = self._consts()
        n, S, N, d, K = lay.size, targs[0].shape[0] - 1, lay.n_robots, lay.dof, len(self.leaders)

        def fn(*args: Any) -> None:
            """run_adaptive_core with its work arrays (it runs without reference counting, so cannot make them)."""
            core(*args, np.empty((S + 1, n)), np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(S + 1),
                 np.empty((N, len(SIGNALS), d)), np.zeros((K, 3, d)), np.zeros(d), np.zeros_like(targs[0]))

        head = (RT, int(rbase), int(rlim), float(tstop), float(rtol), ATOL, float(hmax), float(hmin), *targs)
        mode = mode or self.choose_mode(B)
        T = min(self.threads(), B) if mode == "samples" else 1
        if T <= 1:
            fn(X, ST, *head, REC, RSIG, RLEAD, FAIL, *consts)
            return REC, RSIG, RLEAD, FAIL
        from concurrent.futures import ThreadPoolExecutor

        bounds = [(B * j) // T for j in range(T + 1)]

        def work(j: int) -> None:
            lo, hi = bounds[j], bounds[j + 1]
            Xj, Sj = np.ascontiguousarray(X[lo:hi]), np.ascontiguousarray(ST[lo:hi])
            Rj = np.zeros((nr, hi - lo, lay.n_robots, lay.n_rec), dtype=np.float32)
            Gj = np.zeros((nr, hi - lo, lay.n_robots, len(SIGNALS), lay.dof), dtype=np.float32)
            Lj = np.zeros_like(RLEAD)
            Fj = np.full(hi - lo, -1.0)
            fn(Xj, Sj, *head, Rj, Gj, Lj, Fj, *consts)
            X[lo:hi], ST[lo:hi], REC[:, lo:hi], RSIG[:, lo:hi], FAIL[lo:hi] = Xj, Sj, Rj, Gj, Fj
            if lo == 0:
                RLEAD[...] = Lj

        with ThreadPoolExecutor(T) as pool:
            list(pool.map(work, range(T)))
        return REC, RSIG, RLEAD, FAIL

    def _run_robots(self, X: Arr, k0: int, k1: int, h: float, stride: int, final: bool, hA: Arr, hB: Arr, cc: Arr,
                    REC: Any, RSIG: Any, RLEAD: Arr, FAIL: Any, consts: tuple[Any, ...]) -> None:
        """One sample, robots split over threads, in chunks of steps (docs/design.md "Chunks of steps").

        The observer layer reads no robot state and a robot's local layer reads only its own state and its own
        observer's estimates, so the calling thread computes the observer of the next chunk (its stage states
        for every step) while the pool takes its share of the robots through every step of this chunk; then the
        calling thread takes its own share. One barrier per chunk; the shares are balanced from the measured
        times. At a non-finite entry the chunk is restored (robots from the backup BK, the observer from its
        stage state at the chunk's first step) and run again step by step by the serial loop, so the failure is
        reported at its step exactly as in serial mode."""
        import time
        from concurrent.futures import ThreadPoolExecutor

        k = self.kernel
        x = X[0]
        lay = self.layout
        N, d = lay.n_robots, lay.dof
        S = len(hB)
        T = self.threads()
        K = len(self.leaders)
        no = lay.oc   # the observer's stage states are entries oxi..oc-1: rows of oc entries suffice
        m = self._chunk_steps(S, k1 - k0)
        # two sets of the observer's per-step stage arrays: this chunk's (read by the robots) and the next one's
        bufs = [(np.empty((m, S, no)), np.zeros((m, S, K, 3, d)), np.zeros((m, S, d))) for _ in range(2)]
        KS = np.empty((S, no))
        BK = np.empty_like(x)
        SG = np.zeros((N, len(SIGNALS), d))
        np.zeros((K, 3, d))
        r0 = -(-k0 // stride)
        ox = slice(lay.oxi, lay.oc)
        lb = LOCAL_BLOCK
        t_obs = 0.0                  # running estimates: the observer's time per chunk, each thread's time per robot
        c = [1.0] * T

        def shares() -> list[int]:
            """Robot bounds of the T threads, in whole blocks, so that all finish together: thread j takes
            n_j = (tau - [j = 0] t_obs) / c_j robots (thread 0, the caller, also runs the observer). A thread on a
            core that is busy with other work measures a larger c_j and gets fewer robots."""
            tau = (N + t_obs / c[0]) / sum(1.0 / cj for cj in c)
            n = [max(0.0, tau - t_obs) / c[0], *(tau / cj for cj in c[1:])]
            bounds, acc = [0], 0.0
            for j in range(T - 1):
                acc += n[j]
                bounds.append(min(N, max(bounds[-1], round(acc / lb) * lb)))
            return [*bounds, N]

        def obs(ka: int, buf: Any) -> float:
            return k.obs_steps(0, ka, min(ka + m, k1), h, x, KS, *buf, hA, hB, cc, *consts)

        def robots(lo: int, hi: int, ka: int, buf: Any) -> tuple[float, float]:
            t = time.perf_counter()
            bad = k.local_steps_core(0, lo, hi, ka, min(ka + m, k1), h, stride, r0, True, x, BK, *buf, hA, hB, cc,
                                     SG, REC, RSIG, *consts, np.zeros((S + 2, self._nlb))) if hi > lo else 0.0
            return bad, time.perf_counter() - t

        obad = obs(k0, bufs[0]) if k1 > k0 else 0.0
        with ThreadPoolExecutor(max(T - 1, 1)) as pool:
            for ci, ka in enumerate(range(k0, k1, m)):
                kb = min(ka + m, k1)
                cur, nxt = bufs[ci % 2], bufs[(ci + 1) % 2]
                bd = shares()
                futs = [pool.submit(robots, bd[j], bd[j + 1], ka, cur) for j in range(1, T)]
                t = time.perf_counter()
                nobad = obs(kb, nxt) if kb < k1 else 0.0
                t_o = time.perf_counter() - t
                bad, t_0 = robots(bd[0], bd[1], ka, cur)
                bad += obad
                done = [f.result() for f in futs]
                bad += sum(v for v, _ in done)
                # the estimates: the observer's time, and each thread's time per robot
                t_obs = 0.8 * t_obs + 0.2 * t_o if ci else t_o
                for j, tj in enumerate([t_0, *(v for _, v in done)]):
                    if bd[j + 1] - bd[j] >= lb:
                        cj = tj / (bd[j + 1] - bd[j])
                        c[j] = 0.8 * c[j] + 0.2 * cj if ci else cj
                if bad != 0.0 or not math.isfinite(bad):
                    # back to the chunk's start (the observer ran one chunk ahead), then step by step
                    x[:lay.oxi], x[lay.oc:] = BK[:lay.oxi], BK[lay.oc:]
                    x[ox] = cur[0][0, 0, ox]
                    off = -(-ka // stride) - r0
                    fl = np.full(1, -1, dtype=np.int64)
                    self._run_serial(X, ka, k1, h, stride, final, hA, hB, cc, REC[off:], RSIG[off:], RLEAD[off:], fl,
                                     consts)
                    FAIL[0] = fl[0]
                    return
                for kk in range(-(-ka // stride) * stride, kb, stride):
                    RLEAD[kk // stride - r0] = cur[1][kk - ka, 0]
                obad = nobad
            if final and k1 % stride == 0:   # the serial loop's record of a run of no steps
                off = k1 // stride - r0
                self._run_serial(X, k1, k1, h, stride, True, hA, hB, cc, REC[off:], RSIG[off:], RLEAD[off:], FAIL,
                                 consts)

    def _run_external(self, X: Arr, k0: int, k1: int, h: float, stride: int, final: bool, hA: Arr, hB: Arr,
                      cc: Arr, REC: Any, RSIG: Any, RLEAD: Arr, FAIL: Any, consts: tuple[Any, ...]) -> None:
        """Steps k0..k1 with an external true plant (``self.external``, e.g. MuJoCo: docs/howto/mujoco.md), one
        sample after the other, in segments between the controller's samples and the records.

        Per segment from step kk: at a sample, the controller's outputs and the torques the plant applies until
        the next one (:func:`cftlab.engine.loop.external_inputs`); at a record step, the record (signals from the
        held outputs; F = M0 q̈ + h0 - tau with the plant's own q̈, and eps = F - net); then the
        observer layer through the segment's steps (:func:`cftlab.engine.loop.obs_steps`) and the plant through
        the same time in one call; its q, qd go back into x. The plant of sample b lives across calls (its state
        is the truth: x's q, qd are copies)."""
        k = self.kernel
        lay = self.layout
        N, d, K, S = lay.n_robots, lay.dof, len(self.leaders), len(hB)
        kc = consts[-1].kc
        no = lay.oc
        KS, YS = np.empty((S, no)), np.empty((kc, S, no))
        GS, DS = np.zeros((kc, S, K, 3, d)), np.zeros((kc, S, d))
        DZ, SG, G, dist = np.zeros(X.shape[1]), np.zeros((N, len(SIGNALS), d)), np.zeros((K, 3, d)), np.zeros(d)
        PSI, TB, PSB = np.zeros((N, d)), np.zeros(N * d), np.zeros(N * d)
        jf, je = SIGNALS.index("F"), SIGNALS.index("eps")
        r0 = -(-k0 // stride)
        sub = self.external.steps_per(h)

        def record(r: int, b: int, t: float, x: Arr, plant: Any, applied: Arr) -> None:
            k.eval_robots(0, N, t, x, DZ, SG, True, G, dist, *consts)
            # the loop's F = M0 qdd + h0 - tau used cftlab's plant's qdd (DZ's qd rows): moved to the external
            # plant's acceleration by M0 (its difference); eps = F - net moves with it
            q = x[lay.oq:lay.oqd].reshape(N, d)
            dF = np.einsum("nij,nj->ni", self.nominal.inertia(q),
                           plant.acceleration(applied) - DZ[lay.oqd:lay.oxi].reshape(N, d))
            SG[:, jf] += dF
            SG[:, je] += dF
            k.record_one(r, b, x, SG, G, REC, RSIG, RLEAD, N, lay.oq, lay.oqd, lay.oxi, lay.oc, K)

        for b in range(X.shape[0]):
            x = X[b]
            FAIL[b] = -1
            if b not in self._external_plants or k0 == 0:
                self._external_plants[b] = (self.external.make(), np.zeros((N, d)))
                self._external_plants[b][0].set_state(x[lay.oq:lay.oqd].reshape(N, d),
                                                      x[lay.oqd:lay.oxi].reshape(N, d), k0 * h)
            plant, applied = self._external_plants[b]
            kk = k0
            while kk < k1:
                t = kk * h
                if kk % kc == 0:
                    k.external_inputs(t, x, DZ, SG, G, dist, PSI, TB, PSB, *consts)
                    applied[...] = PSI
                if kk % stride == 0:
                    record(kk // stride - r0, b, t, x, plant, applied)
                nxt = min(k1, (kk // kc + 1) * kc, (kk // stride + 1) * stride)
                bad = k.obs_steps(b, kk, nxt, h, x, KS, YS, GS, DS, hA, hB, cc, *consts)
                plant.step(applied, sub * (nxt - kk))
                x[lay.oq:lay.oqd] = plant.q.ravel()
                x[lay.oqd:lay.oxi] = plant.qd.ravel()
                if bad != 0.0 or not np.isfinite(x).all():
                    FAIL[b] = nxt
                    break
                kk = nxt
            if final and k1 % stride == 0 and FAIL[b] < 0:
                record(k1 // stride - r0, b, k1 * h, x, plant, applied)

    # ------------------------------------------------------------------ initial state and errors
    def initial_state(self, q0: Arr, qd0: Arr, xi0: Arr | None = None, ctrl0: dict[str, Any] | None = None) -> Arr:
        """Flat state with the given joint state; observers (unless ``xi0`` is given) and the controller
        state (unless ``ctrl0 = {block: value}`` gives a block: a number, one value per robot, or the block's
        full shape per robot) start at 0 (docs/model.md §9)."""
        q0 = np.asarray(q0, dtype=float)
        N, d = self.n_robots, self.dof
        for name, v in (("q0", q0), ("qd0", np.asarray(qd0, dtype=float))):
            if v.shape[-2:] != (N, d):
                raise ValueError(f"System.initial_state: {name} must have shape (..., {N}, {d}), got {v.shape}")
        if xi0 is not None and np.shape(xi0)[-3:] != (N, 3, d):
            raise ValueError(f"System.initial_state: xi0 must have shape (..., {N}, 3, {d}), got {np.shape(xi0)}")
        parts = {"q": q0, "qd": np.asarray(qd0, dtype=float)}
        if self.sampling.controller:   # the last sampled positions: the first difference is zero
            parts["q_sampled"] = self.sampling.quantise(q0)
        if xi0 is not None:
            parts["xi"] = np.asarray(xi0, dtype=float)
        shapes = {b.name: b.shape for b in self.layout.ctrl_blocks}
        for name, v in (ctrl0 or {}).items():
            if name not in shapes:
                raise ConfigError(f"initial.controller.{name}: the controller {type(self.controller).__name__} has "
                                  f"no state block {name!r} (blocks: {', '.join(shapes) or 'none'})")
            a = np.asarray(v, dtype=float)
            full = (N, *shapes[name])
            if a.shape == (N,) and shapes[name]:
                a = a.reshape((N,) + (1,) * len(shapes[name]))
            try:
                parts[name] = np.broadcast_to(a, full)
            except ValueError:
                raise ConfigError(f"initial.controller.{name}: shape {a.shape} does not fit the block's {full} "
                                  "(a number, one value per robot, or the full shape)") from None
            if not np.isfinite(parts[name]).all():
                raise ConfigError(f"initial.controller.{name}: expected finite numbers")
        return self.layout.pack(parts, q0.shape[:-2])

    def diverged(self, t: float, x: Arr, sample_ids: list[int] | None = None) -> SimulationDiverged:
        """The error naming the time, robot and quantity of the first non-finite entry of ``x``."""
        x = np.atleast_2d(x)
        bad = np.argwhere(~np.isfinite(x))
        if not len(bad):
            return SimulationDiverged(t, self.topology.index_base, "state", None)
        b, flat = int(bad[0][0]), int(bad[0][1])
        sample = sample_ids[b] if sample_ids is not None else (b if x.shape[0] > 1 else None)
        block, robot, comp = self.layout.locate(flat)
        return SimulationDiverged(t, robot + self.topology.index_base, block, sample,
                                  detail=f"component {comp}" if comp else "")
