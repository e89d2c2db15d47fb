r"""The closed loop of the paper as one flat ODE state (design.md; paper eqs. (2), (6), (7)).

State blocks, in this order, each contiguous over robots: ``q``, ``qd`` (plant, eq. (2)); ``xi`` of
shape (N, 3, d) holding ``col(x_hat, v_hat, a_hat)`` per robot (observer, eq. (7)); ``Khat`` (N, m, d)
and ``varpi`` (N,) (update laws of eq. (6)).
A leading batch axis carries independent Monte Carlo samples through the same code.

Plant: :math:`H_i\ddot q_i+C_i\dot q_i+G_i+d_i(t)=\psi(\tau_i)` with the *true* parameters; the controller
only sees the nominal model :math:`H_{i0},C_{i0},G_{i0}`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from .control.hfna import HFNAController
from .errors import ConfigError, SimulationDiverged
from .graph import Topology
from .leaders import LeaderSet
from .observer import FixedTimeObserver
from .robots.two_link import TwoLinkArm

__all__ = ["ClosedLoop", "StateLayout"]

Arr = NDArray[np.float64]


@dataclass(frozen=True)
class StateLayout:
    """Named slices of the flat state vector (block-major, robot-contiguous)."""

    n_robots: int
    dof: int
    n_neurons: int

    @cached_property
    def blocks(self) -> list[tuple[str, tuple[int, ...]]]:
        N, d, m = self.n_robots, self.dof, self.n_neurons
        return [("q", (N, d)), ("qd", (N, d)), ("xi", (N, 3, d)), ("Khat", (N, m, d)), ("varpi", (N,))]

    @cached_property
    def slices(self) -> dict[str, tuple[slice, tuple[int, ...]]]:
        out, o = {}, 0
        for name, shape in self.blocks:
            size = int(np.prod(shape))
            out[name] = (slice(o, o + size), shape)
            o += size
        return out

    @cached_property
    def size(self) -> int:
        return sum(int(np.prod(s)) for _, s in self.blocks)

    def unpack(self, x: Arr) -> dict[str, Arr]:
        """Views of every block, shape ``(..., *block_shape)``."""
        lead = x.shape[:-1]
        return {k: x[..., sl].reshape(*lead, *shp) for k, (sl, shp) in self.slices.items()}

    def pack(self, parts: dict[str, Arr], lead: tuple[int, ...] = ()) -> Arr:
        x = np.empty((*lead, self.size))
        for k, (sl, shp) in self.slices.items():
            x[..., sl] = np.broadcast_to(parts[k], (*lead, *shp)).reshape(*lead, -1)
        return x

    def locate(self, flat_index: int) -> tuple[str, int, str]:
        """``(block, robot, component)`` of an index into the flat state."""
        for k, (sl, shp) in self.slices.items():
            if sl.start <= flat_index < sl.stop:
                idx = [int(i) for i in np.unravel_index(flat_index - sl.start, shp)]
                if k == "xi":  # name the observer estimate
                    k = ("xhat", "vhat", "ahat")[idx.pop(1)]
                comp = ",".join(str(i) for i in idx[1:])
                return k, idx[0], comp
        raise IndexError(flat_index)


class ClosedLoop:
    """The assembled system; :meth:`rhs` is pure and vectorised over robots (and a batch axis).

    Parameters
    ----------
    topology : Topology
    leaders : LeaderSet
        One leader per cluster (leader k drives cluster k).
    plant, nominal : TwoLinkArm
        True and nominal robot models.
    offsets : ndarray, shape (N, d)
        Formation offsets ``r_i``.
    observer : FixedTimeObserver
    controller : HFNAController
    actuator : callable
        ``psi(tau)``.
    disturbance : callable
        ``d(t)`` of shape ``(d,)`` applied to every robot.
    """

    def __init__(self, topology: Topology, leaders: LeaderSet, plant: TwoLinkArm, nominal: TwoLinkArm,
                 offsets: Arr, observer: FixedTimeObserver, controller: HFNAController,
                 actuator: Callable[[Arr], Arr], disturbance: Callable[[float], Arr]) -> None:
        N = topology.n
        d = plant.dof
        if plant.n_robots != N or nominal.n_robots != N:
            raise ConfigError(f"robots: {plant.n_robots} true and {nominal.n_robots} nominal robots "
                              f"for a graph of {N}")
        if len(leaders) != topology.n_clusters:
            raise ConfigError(f"leaders: {len(leaders)} leaders for {topology.n_clusters} clusters")
        if leaders.dim != d:
            raise ConfigError(f"leaders: dimension {leaders.dim} != robot joints {d}")
        offsets = np.asarray(offsets, dtype=float)
        if offsets.shape != (N, d):
            raise ConfigError(f"formation.offsets: expected shape ({N}, {d}), got {offsets.shape}")
        controller.check_dims(N, d)
        self.topology, self.leaders = topology, leaders
        self.plant, self.nominal = plant, nominal
        self.offsets = offsets
        self.observer, self.controller = observer, controller
        self.actuator, self.disturbance = actuator, disturbance
        self.layout = StateLayout(N, d, controller.n_neurons)
        self.L = topology.laplacian_sparse()
        self.b = topology.pinning[:, None, None]
        self.cluster_of = topology.cluster_of.copy()
        self._slice_list = [self.layout.slices[k] for k in ("q", "qd", "xi", "Khat", "varpi")]

    # ------------------------------------------------------------------ evaluation
    def unpack(self, x: Arr) -> dict[str, Arr]:
        """Views of the state blocks plus ``xhat``, ``vhat``, ``ahat`` (views into ``xi``)."""
        p = self.layout.unpack(x)
        xi = p["xi"]
        p["xhat"], p["vhat"], p["ahat"] = xi[..., 0, :], xi[..., 1, :], xi[..., 2, :]
        return p

    def _evaluate(self, t: float, x: Arr, full: bool):
        lead_shape = x.shape[:-1]
        sl = self._slice_list
        N, d = self.layout.n_robots, self.layout.dof
        q = x[..., sl[0][0]].reshape(*lead_shape, N, d)
        qd = x[..., sl[1][0]].reshape(*lead_shape, N, d)
        xi = x[..., sl[2][0]].reshape(*lead_shape, N, 3, d)
        K = x[..., sl[3][0]].reshape(*lead_shape, *sl[3][1])
        varpi = x[..., sl[4][0]].reshape(*lead_shape, N)
        xh, vh, ah = xi[..., 0, :], xi[..., 1, :], xi[..., 2, :]
        gam_k = self.leaders.gamma(t)
        dxi = self.observer.derivatives(self.L, self.b, xi, gam_k[self.cluster_of])
        H0, C0q, G0 = self.nominal.terms(q, qd)
        sig = self.controller.control(q, qd, xh, vh, ah, K, varpi, self.offsets, H0, C0q, G0,
                                      self.nominal.matvec)
        dK, dvarpi = self.controller.adaptation(sig, K, varpi)
        psi = self.actuator(sig.tau)
        H, Cq, G = self.plant.terms(q, qd)
        dist = self.disturbance(t)
        qdd = self.plant.solve(H, psi - Cq - G - dist)
        dx = np.empty_like(x)
        for (s_, _), v in zip(sl, (qd, qdd, dxi, dK, dvarpi), strict=True):
            dx[..., s_] = v.reshape(*lead_shape, -1)
        if not full:
            return dx
        # lumped uncertainty F_i (spec §5, eq. (3)) and the NN approximation error eps_i (Fig. 10)
        F = (self.nominal.matvec(H0, qdd) - self.plant.matvec(H, qdd) + (C0q - Cq) + (G0 - G)
             - dist - (sig.tau - psi))
        nn = sig.nn
        signals = {
            "s": sig.s, "e_hat": sig.e_hat, "ed_hat": sig.ed_hat, "tau": sig.tau, "tau1": sig.tau1,
            "tau2": sig.tau2, "psi": psi, "qdd": qdd, "F": F, "eps": F - nn,
            "x0": gam_k[:, 0], "v0": gam_k[:, 1], "a0": gam_k[:, 2],
        }
        return dx, signals

    def rhs(self, t: float, x: Arr) -> Arr:
        """``dx/dt`` of the whole closed loop; ``x`` has shape ``(..., layout.size)``."""
        return self._evaluate(t, x, False)

    def signals(self, t: float, x: Arr) -> dict[str, Arr]:
        """Internal signals at ``(t, x)``: ``s, e_hat, ed_hat, tau, tau1, tau2, psi, qdd, F, eps`` per robot
        and the leader states ``x0, v0, a0`` of shape ``(K, d)``."""
        return self._evaluate(t, x, True)[1]

    # ------------------------------------------------------------------ initial state and checks
    def initial_state(self, q0: Arr, qd0: Arr, xi0: Arr | None = None) -> Arr:
        """Flat state with the given joint state; observers (unless ``xi0`` is given), ``Khat`` and
        ``varpi`` start at 0 (spec §9.3)."""
        q0 = np.asarray(q0, dtype=float)
        lead = q0.shape[:-2]
        zeros = {k: np.zeros(shp) for k, (_, shp) in self.layout.slices.items()}
        zeros["q"], zeros["qd"] = q0, np.asarray(qd0, dtype=float)
        if xi0 is not None:
            zeros["xi"] = np.asarray(xi0, dtype=float)
        return self.layout.pack(zeros, lead)

    def diverged(self, t: float, x: Arr, sample_ids: list[int] | None = None) -> SimulationDiverged:
        """Build the error that names the time, robot and quantity of the first non-finite entry."""
        bad = np.argwhere(~np.isfinite(x))[0]
        flat = int(bad[-1])
        sample = int(bad[0]) if x.ndim > 1 else None
        if sample is not None and sample_ids is not None:
            sample = sample_ids[sample]
        block, robot, comp = self.layout.locate(flat)
        return SimulationDiverged(t, int(robot) + self.topology.index_base, block, sample,
                                  detail=f"component {comp}" if comp else "")
