r"""The robot interface of the engine: :math:`M(q)\ddot q+C(q,\dot q)\dot q+g(q)=u` (docs/model.md §5).

A robot model is a :class:`Robot` part whose laws are

* ``mass(P, i, q, M)``: the mass matrix :math:`M(q)` of robot ``i`` into the d x d array ``M``;
* ``coriolis(P, i, q, qd, C)``: the Coriolis matrix :math:`C(q,\dot q)` (Property 2: :math:`\dot M-2C` skew);
* ``gravity(P, i, q, g)``: the gravity vector :math:`g(q)`;
* optionally ``solve(P, i, M, b, x)``: :math:`x=M^{-1}b` (default: Cholesky, :func:`cftlab.engine.linalg.spd_solve`).

The bias forces :math:`C(q,\dot q)\dot q+g(q)` are composed by the engine from these laws (one definition
each). The methods :meth:`Robot.inertia`, :meth:`Robot.coriolis`, :meth:`Robot.gravity` and
:meth:`Robot.bias` evaluate the *same* compiled laws on numpy arrays of shape ``(..., N, d)``.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from ...engine.part import Part

__all__ = ["Robot"]

Arr = NDArray[np.float64]

_EVAL_SOURCE = '''
import numba as nb


@nb.njit(cache=True, nogil=True, error_model="numpy")
def eval_terms(P, Q, QD, M, C, G):
    for r in range(Q.shape[0]):
        for i in range(Q.shape[1]):
            mass(P, i, Q[r, i], M[r, i])
            coriolis(P, i, Q[r, i], QD[r, i], C[r, i])
            gravity(P, i, Q[r, i], G[r, i])
'''


class Robot(Part):
    """Base class of N robots with ``dof`` joints each (true or nominal parameters)."""

    dof: int
    n_robots: int
    kind: ClassVar[str]

    def _terms(self, q: Arr, qd: Arr | None = None) -> tuple[Arr, Arr, Arr]:
        from ...engine.codegen import load_module

        q = np.asarray(q, dtype=float)
        qd = np.zeros_like(q) if qd is None else np.asarray(qd, dtype=float)
        N, d = self.n_robots, self.dof
        if q.shape[-2:] != (N, d) or qd.shape != q.shape:
            raise ValueError(f"{type(self).__name__}: q and qd must have the same shape (..., {N}, {d}), got "
                             f"{q.shape} and {qd.shape}")
        lead = q.shape[:-2]
        Q = np.ascontiguousarray(q.reshape(-1, N, d))
        QD = np.ascontiguousarray(qd.reshape(-1, N, d))
        M = np.zeros((Q.shape[0], N, d, d))
        C = np.zeros((Q.shape[0], N, d, d))
        G = np.zeros((Q.shape[0], N, d))
        ns = {k: v for k, v in type(self).laws.items() if k in ("mass", "coriolis", "gravity")}
        mod = load_module(f"robot_{self.kind}".replace("-", "_"), _EVAL_SOURCE, ns)
        mod.eval_terms(self.params(), Q, QD, M, C, G)
        return M.reshape(*lead, N, d, d), C.reshape(*lead, N, d, d), G.reshape(*lead, N, d)

    def inertia(self, q: Arr) -> Arr:
        """Mass matrix :math:`M(q)`, shape ``(..., N, d, d)``."""
        return self._terms(q)[0]

    def coriolis(self, q: Arr, qd: Arr) -> Arr:
        r"""Coriolis matrix :math:`C(q,\dot q)`, shape ``(..., N, d, d)``."""
        return self._terms(q, qd)[1]

    def gravity(self, q: Arr) -> Arr:
        """Gravity vector :math:`g(q)`, shape ``(..., N, d)``."""
        return self._terms(q)[2]

    def bias(self, q: Arr, qd: Arr) -> Arr:
        r"""Bias forces :math:`C(q,\dot q)\dot q+g(q)`, shape ``(..., N, d)``."""
        _, C, G = self._terms(q, qd)
        return np.einsum("...ij,...j->...i", C, np.asarray(qd, float)) + G

    def solve(self, q: Arr, b: Arr) -> Arr:
        """:math:`M(q)^{-1}b` (numpy, for users and tests)."""
        return np.linalg.solve(self.inertia(q), np.asarray(b, float)[..., None])[..., 0]
