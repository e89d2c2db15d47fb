r"""The linearly implicit integrator: a Rosenbrock-W method under error control (docs/model.md §Integration).

The closed loop's stiffness sits in each robot's local layer: the boundary layer's gain
:math:`(\beta_i+\hat\varpi_i)/\epsilon_b` acts on :math:`\dot q_i` through :math:`M_i^{-1}` and the deadzone's slope,
and :math:`\hat\varpi_i` grows with the integral of :math:`\|\hat s_i\|_1`, so from large initial errors
(the fixed-time study's 10³, 10⁴) the fast mode reaches :math:`10^6`-:math:`10^7\,s^{-1}` and an explicit
method crawls at :math:`h\sim10^{-7}`. The Jacobian is block lower-triangular (the observer states do not
depend on any robot; robot i's local layer depends only on its own states and its estimates), so
:math:`W` is built from finite differences exactly in that structure:

* the observer columns: one perturbed evaluation per observer entry (all rows, so the coupling of every
  robot to its estimates is kept);
* the local blocks: column c of every robot's block at once (no robot's local layer sees another's),
  :math:`2d+n_c` evaluations for any N (:meth:`cftlab.engine.assemble.System.local_jacobian`).

A linear solve is then one dense LU of the observer block and one small solve per robot, by block forward
substitution. The method is :data:`cftlab.engine.tableau.LINEARLY_IMPLICIT` ``["ros34pw2"]`` (order 3(2),
L-stable). A W-method keeps its order with an approximate Jacobian, so W is kept for :data:`REUSE`
accepted steps and rebuilt at once after a rejection and at every record time (faster than rebuilding every
step for the same error; CHANGELOG.md has the measurement). Steps land exactly on the record times (no
interpolation). The stepping loop is Python and
every evaluation is the compiled closed loop; it suits the small networks of studies (the observer block is
factored densely: at most :data:`MAX_OBSERVER` entries).
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

from .linalg import lu_factor_inplace, lu_solve_inplace
from .tableau import RosenbrockTableau, step_accepted, step_rejected

Arr = NDArray[np.float64]

MAX_OBSERVER = 600   # observer entries 3 N d factored densely per step (N d <= 200)
REUSE = 4            # accepted steps before W is rebuilt (at once after a rejection): a W-method keeps its order


class _W:
    """The block-triangular difference Jacobian of one state and the factors of :math:`I/(h\\gamma) - W`."""

    def __init__(self, system: Any, f: Any) -> None:
        lay = system.layout
        self.system, self.f = system, f
        self.ox = np.arange(lay.oxi, lay.oc)
        self.idx = system.local_index()             # (N, m) robot-major local entries
        self.hg = -1.0
        self.evaluations = 0
        no, (N, m) = self.ox.size, self.idx.shape
        self.LUo, self.pivo = np.empty((no, no)), np.empty(no, dtype=np.int64)
        self.LUl, self.pivl = np.empty((N, m, m)), np.empty((N, m), dtype=np.int64)

    def build(self, t: float, x: Arr, f0: Arr, h: float) -> None:
        """W at (t, x) by differences ``sqrt(eps) max(1, |x_j|)``, and for the observer block (its rows of its
        columns) at least one step's increment ``h |f_j|``: secants over what a step moves.

        The observer's sig(Phi)^(1/2) is not Lipschitz at 0, and a tangent there made W far stiffer than any
        step sees; the method then damped that component without the error estimate noticing, and a settled
        observer's error jumped from 1e-4 to 1.3e-2 in one step (an observer-family study sample at 10^-2).
        The robots' rows keep tangents, also in the observer columns (a second set of evaluations): their
        stiff term is the smooth tanh layer, narrower than a step's increment, which a secant flattens (on a
        much thinner layer secants took over ten times the steps of tangents; CHANGELOG.md).
        """
        ox, idx = self.ox, self.idx
        no = ox.size
        eps = math.sqrt(np.finfo(float).eps) * np.maximum(1.0, np.abs(x))
        sec = np.maximum(eps[ox], h * np.abs(f0[ox]))
        X = np.repeat(x[None], 2 * no, axis=0)
        X[np.arange(no), ox] += eps[ox]              # tangents: the robots' rows (their smooth tanh layer)
        X[no + np.arange(no), ox] += sec             # secants: the observer's own rows
        F = self.f(t, X) - f0[None]
        self.Jro = np.ascontiguousarray((F[:no, idx] / eps[ox][:, None, None]).transpose(1, 2, 0))   # (N, m, no)
        self.Joo = (F[no:, ox] / sec[:, None]).T.copy()
        self.Jl = self.system.local_jacobian(t, x, f0, eps[idx], f=self.f)
        self.evaluations += 2 * no + idx.shape[1]
        self.hg = -1.0

    def factor(self, hg: float) -> None:
        if hg == self.hg:
            return
        self.hg = hg
        _factor(self.Joo, self.Jl, hg, self.LUo, self.pivo, self.LUl, self.pivl)

    def solve(self, r: Arr) -> Arr:
        u = np.empty_like(r)
        _solve(self.LUo, self.pivo, self.LUl, self.pivl, self.Jro, self.ox, self.idx, r, u)
        return u


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _factor(Joo, Jl, hg, LUo, pivo, LUl, pivl):   # pragma: no cover - compiled
    """LU factors of I/(h gamma) - W_obs and of every robot's I/(h gamma) - W_i."""
    g = 1.0 / hg
    no = Joo.shape[0]
    for a in range(no):
        for c in range(no):
            LUo[a, c] = -Joo[a, c]
        LUo[a, a] += g
    lu_factor_inplace(LUo, pivo)
    m = Jl.shape[1]
    for i in range(Jl.shape[0]):
        for a in range(m):
            for c in range(m):
                LUl[i, a, c] = -Jl[i, a, c]
            LUl[i, a, a] += g
        lu_factor_inplace(LUl[i], pivl[i])


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _solve(LUo, pivo, LUl, pivl, Jro, ox, idx, r, u):   # pragma: no cover - compiled
    """(I/(h gamma) - W) u = r by block forward substitution: the observer block, then each robot's block with
    its right-hand side corrected by the observer coupling W_ro u_obs."""
    no = ox.shape[0]
    uo = np.empty(no)
    for a in range(no):
        uo[a] = r[ox[a]]
    lu_solve_inplace(LUo, pivo, uo)
    for a in range(no):
        u[ox[a]] = uo[a]
    N, m = idx.shape
    v = np.empty(m)
    for i in range(N):
        for a in range(m):
            t = r[idx[i, a]]
            for c in range(no):
                t += Jro[i, a, c] * uo[c]
            v[a] = t
        lu_solve_inplace(LUl[i], pivl[i], v)
        for a in range(m):
            u[idx[i, a]] = v[a]


def run_rosenbrock(system: Any, tab: RosenbrockTableau, X: Arr, ST: Arr, RT: Arr, rbase: int, rlim: int,
                   tstop: float, rtol: float, ATOL: Arr, hmax: float, hmin: float
                   ) -> tuple[NDArray[np.float32], NDArray[np.float32], Arr, Arr]:
    """Advance ``X`` (B, n) in place with ``tab`` under error control; the contract of
    :meth:`cftlab.engine.assemble.System.run_adaptive` (``ST`` columns, records ``RT[rbase:rlim]``, ``FAIL``).

    The error is the RMS over the state of :math:`\\sum_ie_iu_i/(atol+rtol\\max(|x|,|x_{new}|))`; the step
    controller is the PI rule of the explicit pairs with exponent 1/3. A non-finite trial is rejected and
    retried at a quarter of the step; ``FAIL[b]`` is the time at which the step fell below ``hmin``.
    """
    from .assemble import SIGNALS

    lay = system.layout
    N, d = lay.n_robots, lay.dof
    B, n = X.shape
    nr = rlim - rbase
    REC = np.zeros((nr, B, N, lay.n_rec), dtype=np.float32)
    RSIG = np.zeros((nr, B, N, len(SIGNALS), d), dtype=np.float32)
    RLEAD = np.zeros((nr, len(system.leaders), 3, d))
    FAIL = np.full(B, -1.0)
    k = system.kernel
    consts = system._consts()
    rows = max(6 * N * d, 2 * d + lay.nc) + 1   # the largest batch: both sets of observer columns
    SIGb = np.zeros((rows, N, len(SIGNALS), d))
    SG = np.zeros((N, len(SIGNALS), d))
    G = np.zeros((len(system.leaders), 3, d))
    DZ = np.empty(n)
    dist = np.zeros(d)

    def f(t: float, Y: Arr) -> Arr:
        Y2 = np.ascontiguousarray(np.atleast_2d(Y))
        DX = np.empty_like(Y2)
        k.rhs_eval(float(t), Y2, DX, SIGb[:Y2.shape[0]], False, *consts)
        return DX.reshape(np.shape(Y))

    def record(r: int, b: int, t: float, x: Arr) -> None:
        k.eval_robots(0, N, float(t), x, DZ, SG, True, G, dist, *consts)
        k.record_one(r - rbase, b, x, SG, G, REC, RSIG, RLEAD, *consts[:5], consts[11])

    A, C, m, e = tab.transformed
    c, S = tab.c, tab.stages
    kexp = 1.0 / (tab.error_order + 1)
    nrt = len(RT)
    for b in range(B):
        x = X[b]
        t, h, errold, r = float(ST[b, 0]), float(ST[b, 1]), float(ST[b, 2]), int(ST[b, 12])
        if r >= rlim:
            continue
        W = _W(system, f)
        f0 = f(t, x)
        ST[b, 11] += 1
        while r < rlim and r < nrt and RT[r] <= t * (1 + 1e-13):
            record(r, b, t, x)
            r += 1
        W.build(t, x, f0, h)
        age = 0          # accepted steps since W was built
        rejected = False
        while r < rlim and r < nrt:
            h = min(h, hmax)
            if not (h >= hmin):
                FAIL[b] = t
                break
            hh, clipped = h, False
            target = min(float(RT[r]), tstop)
            if t + 1.0001 * hh >= target:
                hh, clipped = target - t, True
            if hh <= 0.0:   # the record time is t itself
                record(r, b, t, x)
                r += 1
                continue
            W.factor(hh * tab.gamma)
            U = np.empty((S, n))
            for i in range(S):
                if i == 0:
                    fi = f0
                else:
                    fi = f(t + c[i] * hh, x + A[i, :i] @ U[:i])
                U[i] = W.solve(fi + (C[i, :i] @ U[:i]) / hh)
            ST[b, 11] += S - 1
            x1 = x + m @ U
            with np.errstate(over="ignore", invalid="ignore"):
                q = (e @ U) / (ATOL + rtol * np.maximum(np.abs(x), np.abs(x1)))
                err = math.sqrt(float(np.mean(q * q)))
            if not (err <= 1.0):
                ST[b, 4] += 1
                h = hh * step_rejected(err, kexp)
                rejected = True
                if age:   # W is from an earlier state: rebuild it at x before retrying
                    W.build(t, x, f0, h)
                    age = 0
                if h < hmin:
                    FAIL[b] = t
                    if not np.isfinite(x1).all():
                        x[:] = x1
                    break
                continue
            t += hh
            x[:] = x1
            if system.has_projection:
                k.project_range(0, N, x, lay.oc, consts[15])
            ST[b, 3] += 1
            if not clipped:
                ST[b, 5] = min(ST[b, 5], hh)
                ST[b, 6] = max(ST[b, 6], hh)
            fac = step_accepted(err, errold, kexp, rejected)
            errold = max(err, 1e-4)
            rejected = False
            h = hh * fac if not clipped else (h if fac >= 1.0 else min(h, hh * fac))
            recorded = False
            if clipped and t >= target * (1 - 1e-13):
                t = target
                if target == RT[r]:
                    record(r, b, t, x)
                    r += 1
                    recorded = True
            if t >= tstop:
                break
            f0 = f(t, x)
            ST[b, 11] += 1
            age += 1
            if age >= REUSE or recorded:   # W is rebuilt at every record time, where a call may end: the
                #                            steps do not depend on how a run is split into calls
                W.build(t, x, f0, h)
                age = 0
        ST[b, 11] += W.evaluations
        ST[b, 0], ST[b, 1], ST[b, 2], ST[b, 12] = t, h, errold, r
    return REC, RSIG, RLEAD, FAIL
