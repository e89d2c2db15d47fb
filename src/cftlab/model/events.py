r"""Events: switching topology, silent robots, dropped leader links, actuator faults, sensor noise, delays and
packet loss (docs/model.md §12).

A scenario's ``[[events]]`` each act at a time ``t`` (until the end of the run) or over an ``interval = [t0,
t1]``. The event times cut the run into intervals on which every condition is constant; :class:`EventSet`
tabulates per interval

* the Laplacian on the union of every interval's sparsity pattern (``ldata``, one row per interval) and the
  pinning gains (``bpin``): ``edge_drop`` (a_ij = 0), ``edge_add``, ``edge_weight``, ``robot_silent`` (every edge
  out of the robot carries nothing: a_ji = 0 for all j; the robot still acts on what it hears) and ``pin_drop``
  (b_i = 0 for the pinned robots of a cluster);
* actuator faults on the applied torque, :math:`\psi'=\rho\,\psi+b` (``effectiveness`` ρ, ``bias`` b) or
  :math:`\psi'=\tau_s` (``stuck``), per robot and joint;
* Gaussian measurement noise of standard deviation ``sigma_q`` / ``sigma_qd`` on the q and q̇ that the local
  controller sees (:math:`\hat e`, :math:`\dot{\hat e}`, the nominal model and the control law; the plant and the
  recorded tracking error e use the true state). The noise is a piecewise-constant function of time on the step
  grid, :math:`n(t)=\nu_{\lfloor t/h\rfloor}`, drawn by a counter-based generator (splitmix64 of the sample's
  seed, the step, the robot, the joint; one Box–Muller pair per joint gives its q and q̇ noise), so it is
  reproducible from the seed and independent of chunking, batching and threads;
* a communication delay τ on neighbour information: robot i uses :math:`\xi_j(t-\tau)` of its neighbours
  (its own :math:`\xi_i(t)` and the leader's :math:`\gamma_0(t)` undelayed), linearly interpolated in a ring
  buffer of the observer states on the step grid (:math:`\xi_j(s)=\xi_j(0)` for s ≤ 0);
* packet loss with probability p per link and step: at every step a link either delivers its (delayed)
  sender state or its receiver keeps the last one it received (counter-based draws as for the noise).

The rules (checked in :func:`check_events`, called by the scenario's cross-table check; messages name the
event by its index): every time inside the run; robots, clusters, joints and edges that exist (``edge_add``
only of an edge the graph does not have); no contradiction, i.e. no two events acting on the same edge, the
same robot's joint, the same robot's sensors, or the delay / loss of the network at overlapping times; noise,
delay and loss need a fixed-step integrator (they are defined on its step grid), and the delay must be at least
two steps.
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import Annotated, Any, ClassVar, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from ..engine.part import Config, Part, law
from ..errors import RuleError

__all__ = ["EVENT_KINDS", "EventSet", "check_events", "event_config"]

Arr = NDArray[np.float64]
Finite = Annotated[float, Field(allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class _Event(Config):
    t: NonNeg | None = None
    interval: Annotated[list[NonNeg], Field(min_length=2, max_length=2)] | None = None

    @model_validator(mode="after")
    def _when(self) -> _Event:
        if (self.t is None) == (self.interval is None):
            raise RuleError("t", "give exactly one of t (from t to the end) or interval = [t0, t1]")
        if self.interval is not None and not self.interval[0] < self.interval[1]:
            raise RuleError("interval", f"= {self.interval}: expected [t0, t1] with t0 < t1")
        return self

    def span(self, t_end: float) -> tuple[float, float]:
        """[t0, t1) of the event (t1 = inf for ``t``)."""
        return (float(self.t), math.inf) if self.interval is None else (float(self.interval[0]),
                                                                        float(self.interval[1]))


class EdgeDrop(_Event):
    kind: Literal["edge_drop"]
    edge: Annotated[list[int], Field(min_length=2, max_length=2)]   # [j, i]: the edge "i receives from j"


class EdgeAdd(_Event):
    kind: Literal["edge_add"]
    edge: Annotated[list[Finite], Field(min_length=3, max_length=3)]   # [j, i, weight]


class EdgeWeight(_Event):
    kind: Literal["edge_weight"]
    edge: Annotated[list[int], Field(min_length=2, max_length=2)]
    weight: Finite


class RobotSilent(_Event):
    kind: Literal["robot_silent"]
    robot: int


class PinDrop(_Event):
    kind: Literal["pin_drop"]
    cluster: int


class ActuatorFault(_Event):
    kind: Literal["actuator"]
    robots: list[int] | None = None      # default: every robot
    joints: list[int] | None = None      # default: every joint (numbered from graph.index_base)
    effectiveness: NonNeg = 1.0
    bias: Finite = 0.0
    stuck: Finite | None = None

    @model_validator(mode="after")
    def _some(self) -> ActuatorFault:
        if self.stuck is not None and (self.effectiveness != 1.0 or self.bias != 0.0):
            raise RuleError("stuck", "a stuck actuator has no effectiveness or bias; give stuck alone")
        if self.stuck is None and self.effectiveness == 1.0 and self.bias == 0.0:
            raise RuleError("effectiveness", "= 1 with bias = 0 and no stuck value changes nothing")
        return self


class SensorNoise(_Event):
    kind: Literal["sensor_noise"]
    sigma_q: NonNeg = 0.0
    sigma_qd: NonNeg = 0.0
    robots: list[int] | None = None

    @model_validator(mode="after")
    def _some(self) -> SensorNoise:
        if self.sigma_q == 0.0 and self.sigma_qd == 0.0:
            raise RuleError("sigma_q", "= 0 with sigma_qd = 0: no noise; give a standard deviation > 0")
        return self


class CommDelay(_Event):
    kind: Literal["comm_delay"]
    delay: Annotated[float, Field(gt=0, allow_inf_nan=False)]


class PacketLoss(_Event):
    kind: Literal["packet_loss"]
    p: Annotated[float, Field(gt=0, lt=1, allow_inf_nan=False)]


EVENT_KINDS = (EdgeDrop, EdgeAdd, EdgeWeight, RobotSilent, PinDrop, ActuatorFault, SensorNoise, CommDelay,
               PacketLoss)
event_config = Annotated[EdgeDrop | EdgeAdd | EdgeWeight | RobotSilent | PinDrop | ActuatorFault | SensorNoise
                         | CommDelay | PacketLoss, Field(discriminator="kind")]


def _overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return a[0] < b[1] and b[0] < a[1]


def check_events(sc: Any) -> list[tuple[str, str]]:
    """The events' rules (module docstring): ``[(key, message)]`` of the first violation, empty when valid."""
    ev = list(getattr(sc, "events", ()) or ())
    if not ev:
        return []
    g, s = sc.graph, sc.simulation
    N, base, K, d = g.n_robots, g.index_base, len(g.clusters), sc.dof
    T = s.t_end
    edges = {(int(e[0]), int(e[1])) for e in g.edges}
    pinned = {int(i) for i, b in g.pinning if b > 0}
    claims: dict[tuple[Any, ...], list[tuple[int, tuple[float, float]]]] = {}

    def claim(key: tuple[Any, ...], k: int, sp: tuple[float, float], what: str) -> list[tuple[str, str]]:
        for k2, sp2 in claims.get(key, []):
            if _overlap(sp, sp2):
                return [(f"events.{k}", f"{what} is also changed by events.{k2} at overlapping times "
                         f"([{sp[0]:g}, {sp[1]:g}) and [{sp2[0]:g}, {sp2[1]:g})); give one event per quantity and "
                         "time")]
        claims.setdefault(key, []).append((k, sp))
        return []

    def robot_ok(k: int, field: str, r: int) -> list[tuple[str, str]]:
        if not base <= r < N + base:
            return [(f"events.{k}.{field}", f"= {r}: unknown robot (robots are {base}..{N - 1 + base})")]
        return []

    for k, e in enumerate(ev):
        t0, t1 = e.span(T)
        if t0 >= T or (math.isfinite(t1) and t1 > T * (1 + 1e-12)):
            where = "t" if e.interval is None else "interval"
            val = e.t if e.interval is None else e.interval
            return [(f"events.{k}.{where}", f"= {val}: outside the run [0, t_end = {T:g}]")]
        sp = (t0, t1)
        if e.kind in ("sensor_noise", "comm_delay", "packet_loss") and s.adaptive:
            return [(f"events.{k}.kind", f"= {e.kind!r} is defined on the step grid of a fixed-step integrator; "
                     f"use a fixed-step one (rk4, heun, euler, rkcS), not simulation.integrator = {s.integrator!r}")]
        if e.kind in ("edge_drop", "edge_weight", "edge_add"):
            j, i = int(e.edge[0]), int(e.edge[1])
            if e.edge[0] != j or e.edge[1] != i:
                return [(f"events.{k}.edge", f"= {e.edge}: robot indices must be integers")]
            for r in (j, i):
                bad = robot_ok(k, "edge", r)
                if bad:
                    return bad
            if j == i:
                return [(f"events.{k}.edge", f"= {e.edge}: a self-loop is not an edge")]
            if e.kind == "edge_add":
                if (j, i) in edges:
                    return [(f"events.{k}.edge", f"= {e.edge}: the graph already has the edge {j}->{i}; use "
                             "edge_weight")]
            elif (j, i) not in edges and not any(
                    o.kind == "edge_add" and (int(o.edge[0]), int(o.edge[1])) == (j, i)
                    and o.span(T)[0] <= t0 and t1 <= o.span(T)[1] for o in ev):
                return [(f"events.{k}.edge", f"= {e.edge}: unknown edge {j}->{i} (not in graph.edges, nor added by an "
                         "edge_add event over this time)")]
            if e.kind != "edge_add":
                bad = claim(("edge", j, i), k, sp, f"edge {j}->{i}")
                if bad:
                    return bad
        elif e.kind == "robot_silent":
            bad = robot_ok(k, "robot", e.robot) or claim(("silent", e.robot), k, sp, f"robot {e.robot}'s transmitter")
            if bad:
                return bad
        elif e.kind == "pin_drop":
            c = e.cluster
            if not base <= c < K + base:
                return [(f"events.{k}.cluster", f"= {c}: unknown cluster (clusters are {base}..{K - 1 + base})")]
            if not any(r in pinned for r in g.clusters[c - base]):
                return [(f"events.{k}.cluster", f"= {c}: the cluster has no pinned robot to drop")]
            bad = claim(("pin", c), k, sp, f"cluster {c}'s leader link")
            if bad:
                return bad
        elif e.kind in ("actuator", "sensor_noise"):
            robots = e.robots if e.robots is not None else list(range(base, N + base))
            for r in robots:
                bad = robot_ok(k, "robots", r)
                if bad:
                    return bad
            joints = getattr(e, "joints", None)
            joints = joints if joints is not None else list(range(base, d + base))
            for jn in joints:
                if not base <= jn < d + base:
                    return [(f"events.{k}.joints", f"= {jn}: unknown joint (joints are {base}..{d - 1 + base})")]
            for r in robots:
                if e.kind == "actuator":
                    for jn in joints:
                        bad = claim(("act", r, jn), k, sp, f"the actuator of robot {r}, joint {jn}")
                        if bad:
                            return bad
                else:
                    bad = claim(("noise", r), k, sp, f"the sensors of robot {r}")
                    if bad:
                        return bad
        elif e.kind == "comm_delay":
            if e.delay < 2 * s.dt * (1 - 1e-9):
                return [(f"events.{k}.delay", f"= {e.delay:g}: expected >= 2 dt = {2 * s.dt:g} (the delay line is "
                         "sampled on the step grid)")]
            bad = claim(("delay",), k, sp, "the network delay")
            if bad:
                return bad
        elif e.kind == "packet_loss":
            bad = claim(("loss",), k, sp, "the packet-loss probability")
            if bad:
                return bad
    return []


class EventParams(NamedTuple):
    """Per-interval tables of the compiled laws (NI intervals starting at ``tb``)."""

    tb: Arr                      # (NI,): interval start times, tb[0] = 0
    ldata: Arr                   # (NI, nnz): Laplacian entries on the union pattern
    bpin: Arr                    # (NI, N)
    eff: Arr                     # (NI, N, d): actuator effectiveness
    bias: Arr                    # (NI, N, d)
    stuck: NDArray[np.bool_]     # (NI, N, d)
    stuck_val: Arr               # (NI, N, d)
    sq: Arr                      # (NI, N): sensor noise std on q
    sqd: Arr                     # (NI, N)
    tau: Arr                     # (NI,): communication delay (0: none)
    ploss: Arr                   # (NI,): packet-loss probability
    act_on: NDArray[np.bool_]    # (NI,): an actuator fault is active
    noise_on: NDArray[np.bool_]  # (NI,): sensor noise is active
    h: float                     # the step size (noise, delay and loss grid)
    seeds: NDArray[np.uint64]    # (B,): noise / loss seed per sample
    hist: Arr                    # (B, L, N * 3 * d): ring buffer of observer states (delay)
    hist0: Arr                   # (B, N * 3 * d): observer states at t = 0
    held: Arr                    # (B, nnz, 3 * d): last received neighbour states (packet loss)
    nb: Arr                      # (B, nnz, 3 * d): neighbour states as received in the current stage
    qm: Arr                      # (B, N, 2d): measured q, qd in the current stage
    nval: Arr                    # (B, N, 2d): the noise draws of step nstep (a cache)
    nstep: NDArray[np.int64]     # (B, N)


@law
def interval_at(E, t):
    """Index of the interval holding t (intervals are few: a linear scan)."""
    iv = 0
    n = E.tb.shape[0]
    while iv + 1 < n and t >= E.tb[iv + 1]:
        iv += 1
    return iv


@law
def _mix(z):
    """splitmix64 finaliser (uint64 -> uint64)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@law
def uniform(seed, a, b, c):
    """A uniform number in (0, 1) from the counter (seed, a, b, c)."""
    z = _mix(seed + np.uint64(0x9E3779B97F4A7C15) * np.uint64(a + 1))
    z = _mix(z ^ (np.uint64(b) * np.uint64(0xD1B54A32D192ED03)))
    z = _mix(z ^ (np.uint64(c) * np.uint64(0x8CB92BA72F3D8DD7)))
    return (float(z >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@law
def gauss(seed, a, b, c):
    """Two independent standard normal numbers from the counter (Box–Muller on two uniforms)."""
    u1 = uniform(seed, a, b, 2 * c)
    u2 = uniform(seed, a, b, 2 * c + 1)
    r = math.sqrt(-2.0 * math.log(u1))
    return r * math.cos(2.0 * math.pi * u2), r * math.sin(2.0 * math.pi * u2)


@law
def measure(E, b, iv, ts, Y, oq, oqd, lo, hi, base, d):
    """The measured q and q̇ of robots lo..hi-1 at time ts (sample b, interval iv): the true values (robot i's
    at ``Y[oq + (i - base) d + k]`` and ``Y[oqd + (i - base) d + k]``) plus the interval's noise, into ``E.qm[b]``
    (once per stage; the draws of a step are cached, since its stages share them)."""
    step = int(math.floor(ts / E.h + 1e-9))   # noqa: RUF046 (numba)
    seed = E.seeds[b]
    for i in range(lo, hi):
        sq = E.sq[iv, i]
        sqd = E.sqd[iv, i]
        if E.nstep[b, i] != step and (sq > 0.0 or sqd > 0.0):
            for k in range(d):   # the pair: q's and qd's noise of joint k
                E.nval[b, i, k], E.nval[b, i, d + k] = gauss(seed, step, i, k)
            E.nstep[b, i] = step
        j = i - base
        for k in range(d):
            E.qm[b, i, k] = Y[oq + j * d + k] + (sq * E.nval[b, i, k] if sq > 0.0 else 0.0)
            E.qm[b, i, d + k] = Y[oqd + j * d + k] + (sqd * E.nval[b, i, d + k] if sqd > 0.0 else 0.0)


@law
def actuate_fault(eff, bias, stuck, stuck_val, iv, i, k, psi):
    """The torque the faulty actuator k of robot i applies for the commanded ψ in interval iv (the tables of
    :class:`EventParams`)."""
    if stuck[iv, i, k]:
        return stuck_val[iv, i, k]
    return eff[iv, i, k] * psi + bias[iv, i, k]


@law
def delayed(hist, hist0, h, b, s, j, col, w3):
    """Observer entry ``col`` of robot j (``w3`` = 3d entries per robot) at the past time s, linear between the
    stored steps (``hist``: the ring of step states, ``hist0``: the initial state, ``h``: the step)."""
    if s <= 0.0:
        return hist0[b, j * w3 + col]
    L = hist.shape[1]
    kf = s / h
    k = int(math.floor(kf))   # noqa: RUF046 (numba)
    w = kf - k
    a = hist[b, k % L, j * w3 + col]
    c = hist[b, (k + 1) % L, j * w3 + col]
    return a + w * (c - a)


@law
def delay_point(hist, h, s):
    """Where the past time s falls in the delay line: (slot of step floor(s/h), slot of the next step, weight,
    s <= 0); computed once per stage, since every link of a stage looks back to the same time."""
    L = max(hist.shape[1], 1)
    kf = s / h
    k = int(math.floor(kf))   # noqa: RUF046 (numba)
    return k % L, (k + 1) % L, kf - k, s <= 0.0


@law
def neighbour(held, hist, hist0, ploss, tau, s0, s1, w, before, b, Y, oxi, p, j, col, w3):
    """Entry ``col`` of neighbour j's observer state as its receiver gets it over link p, in an interval with
    loss probability ``ploss`` and delay ``tau`` (``s0, s1, w, before``: :func:`delay_point` of t - tau): the
    held packet under packet loss, else the delayed state (linear between the stored steps), else the current
    one."""
    if ploss > 0.0:
        return held[b, p, col]
    if tau <= 0.0:
        return Y[oxi + j * w3 + col]
    if before:
        return hist0[b, j * w3 + col]
    a = hist[b, s0, j * w3 + col]
    return a + w * (hist[b, s1, j * w3 + col] - a)


@law
def gather(E, b, iv, ts, Y, oxi, indptr, indices, N, w3):
    """Every link's neighbour state as received at time ts in interval iv, into ``E.nb[b]`` (once per stage:
    the robot loop then reads plain numbers)."""
    ploss = E.ploss[iv]
    tau = E.tau[iv]
    s0, s1, w, before = delay_point(E.hist, E.h, ts - tau)
    for i in range(N):
        for p in range(indptr[i], indptr[i + 1]):
            j = indices[p]
            if j == i:
                continue
            for col in range(w3):
                E.nb[b, p, col] = neighbour(E.held, E.hist, E.hist0, ploss, tau, s0, s1, w, before, b, Y, oxi, p, j,
                                            col, w3)


@law
def remember(E, b, kk, x, oxi, n_xi):
    """Store the observer states after step kk (kk = 0: the initial state) in the delay line."""
    L = E.hist.shape[1]
    if L == 0:
        return
    if kk == 0:
        for m in range(n_xi):
            E.hist0[b, m] = x[oxi + m]
    slot = kk % L
    for m in range(n_xi):
        E.hist[b, slot, m] = x[oxi + m]


@law
def deliver(E, b, kk, t0, x, oxi, indptr, indices, N):
    """Packet loss at the start of step kk: each link delivers its sender's (delayed) state with probability
    1 - p, else its receiver keeps the last packet (kk = 0: every link delivers the initial state)."""
    if E.held.shape[1] == 0:
        return
    iv = interval_at(E, t0)
    p = E.ploss[iv]
    w3 = E.held.shape[2]
    tau = E.tau[iv]
    for i in range(N):
        for q in range(indptr[i], indptr[i + 1]):
            j = indices[q]
            if j == i:
                continue
            if kk > 0 and p > 0.0 and uniform(E.seeds[b], kk, q, 7) < p:
                continue
            for col in range(w3):
                if tau > 0.0:
                    E.held[b, q, col] = delayed(E.hist, E.hist0, E.h, b, t0 - tau, j, col, w3)
                else:
                    E.held[b, q, col] = x[oxi + j * w3 + col]


class EventSet(Part):
    """The events part: the per-interval conditions of a scenario's events (built once per scenario; see the
    module docstring), its tables (:meth:`params`, per sample) and the laws the loop calls where events act."""

    Config = _Event
    laws: ClassVar[dict[str, Any]] = {"interval_at": interval_at, "measure": measure, "actuate_fault": actuate_fault,
                                      "gather": gather, "remember": remember, "deliver": deliver}

    def __init__(self, sc: Any, topology: Any, dof: int) -> None:
        from ..graph import Topology

        self.events = list(getattr(sc, "events", ()) or ())
        s, g = sc.simulation, sc.graph
        self.t_end, self.h = float(s.t_end), float(s.dt)
        base, N, d = g.index_base, g.n_robots, int(dof)
        self.N, self.d, self.base = N, d, base
        spans = [e.span(self.t_end) for e in self.events]
        cuts = sorted({0.0, *(a for a, _ in spans), *(b for _, b in spans if b < self.t_end)})
        self.tb = np.asarray(cuts, float)
        NI = len(cuts)
        ends = [*cuts[1:], self.t_end]
        self.topologies = []
        pin0 = np.asarray(topology.pinning, float)
        for k in range(NI):
            tm = 0.5 * (cuts[k] + ends[k])
            act = [e for e, sp in zip(self.events, spans, strict=True) if sp[0] <= tm < sp[1]]
            w = {(int(a), int(b_)): float(c) for a, b_, c in zip(topology.src, topology.dst, topology.weight,
                                                                 strict=True)}
            pin = pin0.copy()
            for e in act:
                if e.kind == "edge_add":
                    w[(int(e.edge[0]) - base, int(e.edge[1]) - base)] = float(e.edge[2])
            for e in act:
                if e.kind == "edge_drop":
                    w.pop((e.edge[0] - base, e.edge[1] - base), None)
                elif e.kind == "edge_weight":
                    w[(e.edge[0] - base, e.edge[1] - base)] = float(e.weight)
                elif e.kind == "robot_silent":
                    for key in [key for key in w if key[0] == e.robot - base]:
                        w.pop(key)
                elif e.kind == "pin_drop":
                    for r in topology.clusters[e.cluster - base]:
                        pin[r] = 0.0
            src = np.array([a for a, _ in w], np.int64)
            dst = np.array([b_ for _, b_ in w], np.int64)
            self.topologies.append(Topology(N, src, dst, np.array(list(w.values()), float), pin, topology.clusters,
                                            index_base=base))
        Ls = [t.laplacian_sparse().tocsr() for t in self.topologies]
        import scipy.sparse as sp

        pattern = abs(Ls[0])
        for L in Ls[1:]:
            pattern = pattern + abs(L)
        pattern = (pattern + sp.identity(N, format="csr")).tocsr()
        pattern.sort_indices()
        self.indptr = pattern.indptr.astype(np.int64)
        self.indices = pattern.indices.astype(np.int64)
        rows = np.repeat(np.arange(N), np.diff(self.indptr))
        self.ldata = np.stack([np.asarray(L[rows, self.indices]).ravel() for L in Ls])
        self.bpin = np.stack([t.pinning for t in self.topologies])
        self.eff = np.ones((NI, N, d))
        self.bias = np.zeros((NI, N, d))
        self.stuck = np.zeros((NI, N, d), dtype=np.bool_)
        self.stuck_val = np.zeros((NI, N, d))
        self.sq = np.zeros((NI, N))
        self.sqd = np.zeros((NI, N))
        self.tau = np.zeros(NI)
        self.ploss = np.zeros(NI)
        for k in range(NI):
            tm = 0.5 * (cuts[k] + ends[k])
            for e, sp_ in zip(self.events, spans, strict=True):
                if not sp_[0] <= tm < sp_[1]:
                    continue
                if e.kind == "actuator":
                    rr = np.arange(N) if e.robots is None else np.asarray(e.robots) - base
                    jj = np.arange(d) if e.joints is None else np.asarray(e.joints) - base
                    ix = np.ix_(rr, jj)
                    if e.stuck is not None:
                        self.stuck[k][ix] = True
                        self.stuck_val[k][ix] = e.stuck
                    else:
                        self.eff[k][ix] = e.effectiveness
                        self.bias[k][ix] = e.bias
                elif e.kind == "sensor_noise":
                    rr = np.arange(N) if e.robots is None else np.asarray(e.robots) - base
                    self.sq[k, rr] = e.sigma_q
                    self.sqd[k, rr] = e.sigma_qd
                elif e.kind == "comm_delay":
                    self.tau[k] = e.delay
                elif e.kind == "packet_loss":
                    self.ploss[k] = e.p
        self._flags()
        kinds = {e.kind for e in self.events}
        self.graph = bool(kinds & {"edge_drop", "edge_add", "edge_weight", "robot_silent", "pin_drop"})
        self.actuator = "actuator" in kinds
        self.noise = "sensor_noise" in kinds
        self.delay = "comm_delay" in kinds
        self.loss = "packet_loss" in kinds
        self.hist_len = math.ceil(self.tau.max() / self.h) + 3 if self.delay else 0
        self._buffers(1)
        self.set_seeds([0])

    @classmethod
    def empty(cls, n_robots: int, dof: int) -> EventSet:
        """No events: one interval (what the kernel's signature carries when the scenario has none)."""
        self = object.__new__(cls)
        self.events, self.t_end, self.h = [], math.inf, 1.0
        self.N, self.d, self.base = int(n_robots), int(dof), 0
        self.tb = np.zeros(1)
        self.topologies = []
        self.indptr = self.indices = np.zeros(0, np.int64)
        self.ldata, self.bpin = np.zeros((1, 0)), np.zeros((1, self.N))
        self.eff, self.bias = np.ones((1, self.N, self.d)), np.zeros((1, self.N, self.d))
        self.stuck, self.stuck_val = np.zeros((1, self.N, self.d), np.bool_), np.zeros((1, self.N, self.d))
        self.sq = self.sqd = np.zeros((1, self.N))
        self.tau = self.ploss = np.zeros(1)
        self.graph = self.actuator = self.noise = self.delay = self.loss = False
        self._flags()
        self.hist_len = 0
        self._buffers(1)
        self.set_seeds([0])
        return self

    @property
    def any(self) -> bool:
        return bool(self.events)

    @cached_property
    def assumptions(self) -> list[str | None]:
        """Assumptions 1-2 on every topology interval (:meth:`cftlab.graph.Topology.check`): None where they
        hold, else the violation (robot and cluster named). Computed once per event set."""
        from ..errors import TopologyError

        out: list[str | None] = []
        for topo in self.topologies:
            try:
                topo.check()
                out.append(None)
            except TopologyError as exc:
                out.append(str(exc))
        return out

    def _flags(self) -> None:
        """Per interval: is an actuator fault / sensor noise active (the kernel's gates)."""
        self.act_on = (np.any(self.stuck, axis=(1, 2)) | np.any(self.eff != 1.0, axis=(1, 2))
                       | np.any(self.bias != 0.0, axis=(1, 2)))
        self.noise_on = np.any(self.sq > 0.0, axis=1) | np.any(self.sqd > 0.0, axis=1)

    def prepare(self, batch: int) -> None:
        """Fresh per-sample buffers before a run of ``batch`` samples starts (step 0)."""
        if self.seeds.size != batch:
            self.seeds = np.resize(self.seeds, batch).astype(np.uint64)
        self._buffers(batch)

    @property
    def network(self) -> bool:
        """True when neighbour information is delayed or lost (the kernel keeps a history)."""
        return self.delay or self.loss

    @property
    def intervals(self) -> list[tuple[float, float]]:
        ends = [*self.tb[1:].tolist(), self.t_end]
        return list(zip(self.tb.tolist(), ends, strict=True))

    def _buffers(self, B: int) -> None:
        n_xi = self.N * 3 * self.d
        self.hist = np.zeros((B, self.hist_len, n_xi if self.delay else 0))
        self.hist0 = np.zeros((B, n_xi))
        self.held = np.zeros((B, len(self.indices) if self.loss else 0, 3 * self.d))
        self.nb = np.zeros((B, len(self.indices) if (self.delay or self.loss) else 0, 3 * self.d))
        self.qm = np.zeros((B, self.N if self.noise else 0, 2 * self.d))
        self.nval = np.zeros((B, self.N if self.noise else 0, 2 * self.d))
        self.nstep = np.full((B, self.N if self.noise else 0), -1, dtype=np.int64)

    def set_seeds(self, seeds: Any) -> None:
        """The noise / packet-loss seed of each sample of the next run (the run's seeds)."""
        s = np.asarray([np.random.SeedSequence([int(x), 0x6576656E7473]).generate_state(1, np.uint64)[0]
                        for x in np.atleast_1d(seeds)], dtype=np.uint64)   # a stream apart from the initial draw
        self.seeds = s
        self._buffers(s.size)

    def params(self, lo: int = 0, hi: int | None = None) -> EventParams:
        """The tables, with the per-sample buffers of samples lo..hi-1 (a thread's share of a batch)."""
        sl = slice(lo, hi)
        return EventParams(self.tb, self.ldata, self.bpin, self.eff, self.bias, self.stuck, self.stuck_val, self.sq,
                           self.sqd, self.tau, self.ploss, self.act_on, self.noise_on, self.h, self.seeds[sl],
                           self.hist[sl], self.hist0[sl], self.held[sl], self.nb[sl], self.qm[sl], self.nval[sl],
                           self.nstep[sl])

    def label(self, k: int) -> str:
        """A short description of event k (user numbering), e.g. ``edge_drop 2->3 [6, 9) s``."""
        e = self.events[k]
        a, b = e.span(self.t_end)
        when = f"[{a:g}, {b:g}) s" if math.isfinite(b) else f"from {a:g} s"
        what = {"edge_drop": lambda: f"{e.edge[0]}->{e.edge[1]}",
                "edge_add": lambda: f"{int(e.edge[0])}->{int(e.edge[1])} w = {e.edge[2]:g}",
                "edge_weight": lambda: f"{e.edge[0]}->{e.edge[1]} w = {e.weight:g}",
                "robot_silent": lambda: f"robot {e.robot}", "pin_drop": lambda: f"cluster {e.cluster}",
                "actuator": lambda: (f"robots {e.robots or 'all'} joints {e.joints or 'all'} "
                                     + (f"stuck at {e.stuck:g}" if e.stuck is not None else
                                        f"x{e.effectiveness:g}" + (f" {e.bias:+g}" if e.bias else ""))),
                "sensor_noise": lambda: f"sigma_q = {e.sigma_q:g}, sigma_qd = {e.sigma_qd:g}",
                "comm_delay": lambda: f"{e.delay * 1e3:g} ms", "packet_loss": lambda: f"p = {e.p:g}"}[e.kind]()
        return f"{e.kind} {what} {when}"

    def describe(self) -> list[dict[str, Any]]:
        """One dict per interval: its span and the events active in it (for results and reports)."""
        out = []
        for k, (a, b) in enumerate(self.intervals):
            tm = 0.5 * (a + b)
            act = [j for j, e in enumerate(self.events) if e.span(self.t_end)[0] <= tm < e.span(self.t_end)[1]]
            out.append({"interval": k, "t0": a, "t1": b, "events": act})
        return out
