"""Compiled fast path of the closed loop (numba, optional extra ``cftlab[fast]``).

The same mathematics as :mod:`cftlab.closed_loop` (paper eqs. (2), (6), (7)) written as scalar loops and
compiled once (``cache=True``: the machine code is cached on disk and reused by every later process).
The whole fixed-step integration (RK4 / Heun / Euler) runs inside the compiled code; the right-hand
side is parallel over (sample, robot) pairs, and neighbour sums use the sparse CSR Laplacian (no dense
N x N matrix). Leader states and the disturbance are tabulated on the half-step grid before the run,
so any leader trajectory works. The numpy path stays the reference; ``backend="auto"`` uses this path
when numba is installed and the model is supported (two-link arms; HFNA and its baselines).
"""

from __future__ import annotations

import importlib.util
from typing import Any

import numpy as np

__all__ = ["FastLoop", "available", "supported"]

_KERNELS: dict[str, Any] = {}


def available() -> bool:
    """True when numba can be imported."""
    return importlib.util.find_spec("numba") is not None


def supported(model) -> str | None:
    """None when ``model`` can run on the fast path, else the reason why not."""
    from .actuators import Deadzone, NoDeadzone, Saturation
    from .control.baselines import NTSMController, PDController
    from .control.hfna import HFNAController
    from .robots.two_link import TwoLinkArm

    if not (isinstance(model.plant, TwoLinkArm) and isinstance(model.nominal, TwoLinkArm)):
        return "only TwoLinkArm robots are compiled"
    act = model.actuator
    inner = act.inner if isinstance(act, Saturation) else act
    if not isinstance(inner, Deadzone | NoDeadzone):
        return f"actuator {type(act).__name__} is not compiled"
    c = model.controller
    if isinstance(c, HFNAController):
        par = (c.p_a.signed, c.p_a1.signed, c.p_w.signed, c.p_N.signed, c.p_eq.signed, c.p_hi.signed, c.p_lo.signed)
        if par != (False, True, True, False, True, True, True):
            return f"HFNA exponent parities {par} differ from the odd-integer case"
        if c.rbf.form not in ("half", "full"):
            return "unknown RBF form"
    elif isinstance(c, NTSMController):
        if not (c.p_s.signed and c.p_eq.signed):
            return "NTSM exponent parities are not the odd-integer case"
    elif not isinstance(c, PDController):
        return f"controller {type(c).__name__} is not compiled"
    return None


def _kernels() -> dict[str, Any]:
    if not _KERNELS:
        from . import _fast_kernels as k

        _KERNELS.update(rhs_all=k.rhs_all, run=k.run)
    return _KERNELS


class FastLoop:
    """Compiled twin of a :class:`~cftlab.closed_loop.ClosedLoop` (same state layout)."""

    def __init__(self, model) -> None:
        why = supported(model)
        if why:
            from .errors import ConfigError

            raise ConfigError(f"backend = 'numba': {why}")
        from .actuators import Deadzone, Saturation
        from .control.baselines import NTSMController, PDController

        self.model = model
        lay = model.layout
        self.N, self.m = lay.n_robots, lay.n_neurons
        L = model.L.tocsr()
        L.sort_indices()
        self.indptr = L.indptr.astype(np.int64)
        self.indices = L.indices.astype(np.int64)
        self.data = L.data.astype(float)
        self.b = model.topology.pinning.astype(float)
        self.cl = model.cluster_of.astype(np.int64)
        self.off = np.ascontiguousarray(model.offsets, dtype=float)
        self.lt = np.ascontiguousarray(model.plant.lam)
        self.ln = np.ascontiguousarray(model.nominal.lam)
        if model.plant.g != model.nominal.g:
            from .errors import ConfigError

            raise ConfigError("backend = 'numba': true and nominal models must share g")
        self.g = float(model.plant.g)
        o = model.observer
        fast_sig = 1.0 if (o.p_hi == 2.0 and o.p_lo == 0.5) else 0.0
        self.obs = np.array([*o.sigma, *o.eta, o.p_hi, fast_sig, o.p_lo, o.varsigma], dtype=float)
        c = model.controller
        mode = {"tanh": 0.0, "sat": 1.0, "sign": 2.0}
        rbf = c.rbf
        self.centers = np.zeros((rbf.n_neurons, 4))
        self.centers[:, : rbf.n_inputs] = rbf.centers
        self.inv = rbf._inv.astype(float)
        if isinstance(c, PDController):
            self.cp = np.array([1.0, c.kp, c.kd])
            beta = np.zeros(self.N)
        elif isinstance(c, NTSMController):
            ps = c.p / c.q
            self.cp = np.array([2.0, c.gamma, ps, 2.0 - ps, c.q / c.p, c.k, mode[c.sign], c.boundary_layer])
            beta = np.full(self.N, float(c.beta))
        else:
            self.cp = np.array([0.0, c.sigma0, c.eta0, c.sigma4, c.eta4, c.a, c.p_a1.exponent, c.p_w.exponent,
                                c.p_N.exponent, c.p_eq.exponent, c.p_hi.exponent, c.p_lo.exponent, c.m4 / c.n4,
                                c.alpha1, c.alpha2, c.leakage, mode[c.sign], c.boundary_layer,
                                1.0 if c.compensation else 0.0])
            beta = np.broadcast_to(c.beta, (self.N,)).astype(float)
        self.beta = np.ascontiguousarray(beta)
        act = model.actuator
        lim = np.inf
        if isinstance(act, Saturation):
            lim, act = act.limit, act.inner
        if isinstance(act, Deadzone):
            self.dz = np.array([1.0, act.delta_h, act.delta_l, *act.right, *act.left, lim])
        else:
            self.dz = np.array([0.0, 0, 0, 0, 0, 0, 0, 0, 0, lim], dtype=float)
        self.k = _kernels()

    def _args(self):
        return (self.N, self.m, self.indptr, self.indices, self.data, self.b, self.cl, self.off, self.lt, self.ln,
                self.g)

    def tables(self, t0: float, n_steps: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Leader states and disturbance on the half-step grid ``t0 + j dt/2``, j = 0..2 n_steps."""
        ts = t0 + 0.5 * dt * np.arange(2 * n_steps + 1)
        gam = self.model.leaders.gamma_many(ts)
        d = self.model.disturbance
        if hasattr(d, "many"):
            dist = d.many(ts)
        else:
            dist = np.stack([np.asarray(d(float(t)), float) for t in ts])
        return np.ascontiguousarray(gam), np.ascontiguousarray(dist)

    def rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        """``dx/dt`` (same as :meth:`ClosedLoop.rhs`); x of shape (n,) or (B, n)."""
        X = np.ascontiguousarray(np.atleast_2d(x), dtype=float)
        DX = np.empty_like(X)
        sig = np.empty((X.shape[0], 1, 20))
        gam = self.model.leaders.gamma(t)
        dist = np.asarray(self.model.disturbance(t), float)
        self.k["rhs_all"](X, DX, sig, False, *self._args(), gam, dist, self.obs, self.cp, self.centers, self.inv,
                          self.beta, self.dz)
        return DX.reshape(x.shape)

    def signals_raw(self, t: float, X: np.ndarray) -> np.ndarray:
        """The 20 internal signals per robot, shape (B, N, 20) (see the kernel for the order)."""
        X = np.ascontiguousarray(X, dtype=float)
        DX = np.empty_like(X)
        sig = np.empty((X.shape[0], self.N, 20))
        gam = self.model.leaders.gamma(t)
        dist = np.asarray(self.model.disturbance(t), float)
        self.k["rhs_all"](X, DX, sig, True, *self._args(), gam, dist, self.obs, self.cp, self.centers, self.inv,
                          self.beta, self.dz)
        return sig

    def signals(self, t: float, X: np.ndarray) -> dict[str, np.ndarray]:
        """Same keys as :meth:`ClosedLoop.signals`."""
        sig = self.signals_raw(t, X)
        names = ("s", "e_hat", "ed_hat", "tau", "tau1", "tau2", "psi", "qdd", "F", "eps")
        out = {k: sig[:, :, 2 * j:2 * j + 2] for j, k in enumerate(names)}
        gam = self.model.leaders.gamma(t)
        out.update(x0=gam[:, 0], v0=gam[:, 1], a0=gam[:, 2])
        return out

    def run(self, X: np.ndarray, k0: int, nsteps: int, stride: int, method: str, dt: float, gam: np.ndarray,
            dist: np.ndarray) -> tuple[np.ndarray, int]:
        """Advance ``X`` in place by ``nsteps`` steps; returns (recorded states, failure step or -1)."""
        meth = {"rk4": 0, "heun": 1, "euler": 2}[method]
        n_rec = (k0 + nsteps) // stride - k0 // stride
        REC = np.empty((n_rec, *X.shape))
        fail = self.k["run"](X, k0, nsteps, stride, meth, dt, REC, *self._args(), gam, dist, self.obs, self.cp,
                             self.centers, self.inv, self.beta, self.dz)
        return REC, int(fail)
