r"""The robot interface of the engine: :math:`M(q)\ddot q+C(q,\dot q)\dot q+g(q)=u` (docs/model.md §5).

A robot model is a :class:`Robot` part whose laws are

* ``mass(P, i, q, M)``: the mass matrix :math:`M(q)` of robot ``i`` into the d x d array ``M``;
* ``bias(P, i, q, qd, h)``: the bias forces :math:`h=C(q,\dot q)\dot q+g(q)` (e.g. by Newton–Euler), **or**
  ``coriolis(P, i, q, qd, C)``: the Coriolis matrix :math:`C(q,\dot q)` (Property 2: :math:`\dot M-2C` skew), from
  which the engine composes :math:`h=C\dot q+g`;
* ``gravity(P, i, q, g)``: the gravity vector :math:`g(q)`;
* optionally ``solve(P, i, M, b, x)``: :math:`x=M^{-1}b` (default: Cholesky, :func:`cftlab.engine.linalg.spd_solve`);
* optionally ``features(Q, lo, n, F)``, with :attr:`Robot.n_features` > 0: quantities of the joint angles alone
  (their sines and cosines) for n robots at once, robot ``l``'s angles at ``Q[lo + l d : lo + (l + 1) d]``, into
  ``F[:, l]``. The engine evaluates it for a block of robots (a loop that vectorises when written without
  branches, e.g. with :func:`cftlab.model.trig.lane_sincos`) and passes robot i's column as a last argument
  ``f`` to ``mass``, ``bias``/``coriolis`` and ``gravity``. Since the features do not depend on the
  parameters, a nominal model of the same kind, evaluated at the same angles, shares them.

The methods :meth:`Robot.inertia`, :meth:`Robot.coriolis`, :meth:`Robot.gravity` and :meth:`Robot.bias`
evaluate the *same* compiled laws on numpy arrays of shape ``(..., N, d)``. For a robot with a ``bias`` law,
:meth:`Robot.coriolis` is the Christoffel-consistent :math:`C` obtained from it by polarisation:
:math:`c(x)=h(q,x)-g(q)=C(q,x)x` is a quadratic form, so
:math:`C(q,\dot q)e_j=\tfrac12\,[c(\dot q+e_j)-c(\dot q)-c(e_j)]` exactly.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any, ClassVar

import numba as nb
import numpy as np
from numpy.typing import NDArray

from ...engine.part import Part

__all__ = ["Robot"]

Arr = NDArray[np.float64]

_TERMS = ("mass", "bias", "coriolis", "gravity")


def _with_features(law: Any, name: str) -> Any:
    """``law`` (of a model without features) called with the features argument ``f`` last, which it ignores: the
    engine calls every model's terms the same way (:meth:`Robot.engine_laws`)."""
    if name in ("mass", "gravity"):
        def f4(P: Any, i: int, a: Any, b: Any, F: Any) -> None:
            law(P, i, a, b)
        return nb.njit(inline="always", nogil=True, error_model="numpy")(f4)

    def f5(P: Any, i: int, a: Any, b: Any, c: Any, F: Any) -> None:
        law(P, i, a, b, c)
    return nb.njit(inline="always", nogil=True, error_model="numpy")(f5)


class Robot(Part):
    """Base class of N robots with ``dof`` joints each (true or nominal parameters)."""

    dof: int
    n_robots: int
    kind: ClassVar[str]
    n_features: ClassVar[int] = 0
    """Rows of the ``features`` law's output (0: the model has none, and its laws take no ``f``)."""

    @classmethod
    def dof_of(cls, cfg: object) -> int:
        """Joints per robot of the model the validated table ``cfg`` describes (a class constant here)."""
        return int(cls.dof)

    @classmethod
    def has_bias_law(cls) -> bool:
        """True when the model gives the bias forces directly (law ``bias``) rather than ``coriolis``."""
        return "bias" in cls.laws

    @classmethod
    def engine_laws(cls) -> dict[str, Any]:
        """The model's laws as the engine calls them: ``mass``, ``bias`` or ``coriolis``, ``gravity`` with the
        features argument ``f`` last (a model without features gets wrappers that drop it), ``features`` and
        ``solve`` when the model has them."""
        out = {}
        for k, v in cls.laws.items():
            out[k] = _with_features(v, k) if k in _TERMS and not cls.n_features else v
        return out

    @cached_property
    def _terms_kernel(self) -> Any:
        from ...engine import compose, evals

        laws = self.engine_laws()
        nf = int(self.n_features)
        ns = {"mass": laws["mass"], "gravity": laws["gravity"], "HAS_BIAS": self.has_bias_law(), "NF": nf}
        ns["bias" if self.has_bias_law() else "coriolis"] = laws["bias" if self.has_bias_law() else "coriolis"]
        if nf:
            ns["features"] = laws["features"]
        return compose.compose(evals, ns, f"robot_{self.kind}".replace("-", "_"))

    def _terms(self, q: Arr, qd: Arr | None = None) -> tuple[Arr, Arr, Arr]:
        """(M, X, g): X is the bias h for robots with a ``bias`` law, the Coriolis matrix C otherwise."""
        q = np.asarray(q, dtype=float)
        qd = np.zeros_like(q) if qd is None else np.asarray(qd, dtype=float)
        N, d = self.n_robots, self.dof
        if q.shape[-2:] != (N, d) or qd.shape != q.shape:
            raise ValueError(f"{type(self).__name__}: q and qd must have the same shape (..., {N}, {d}), got "
                             f"{q.shape} and {qd.shape}")
        lead = q.shape[:-2]
        Q = np.ascontiguousarray(q.reshape(-1, N, d))
        QD = np.ascontiguousarray(qd.reshape(-1, N, d))
        has_bias = self.has_bias_law()
        M = np.zeros((Q.shape[0], N, d, d))
        X = np.zeros((Q.shape[0], N, d) if has_bias else (Q.shape[0], N, d, d))
        G = np.zeros((Q.shape[0], N, d))
        nf = int(self.n_features)
        self._terms_kernel.eval_terms(self.params(), Q, QD, M, X, G, np.zeros((max(nf, 1), N)))
        return M.reshape(*lead, N, d, d), X.reshape(*lead, *X.shape[1:]), G.reshape(*lead, N, d)

    def inertia(self, q: Arr) -> Arr:
        """Mass matrix :math:`M(q)`, shape ``(..., N, d, d)``."""
        return self._terms(q)[0]

    def coriolis(self, q: Arr, qd: Arr) -> Arr:
        r"""Coriolis matrix :math:`C(q,\dot q)`, shape ``(..., N, d, d)`` (by polarisation of ``bias`` when the
        model has no ``coriolis`` law; see the module docstring)."""
        if not self.has_bias_law():
            return self._terms(q, qd)[1]
        q = np.asarray(q, float)
        qd = np.asarray(qd, float)
        d = self.dof
        g = self._terms(q)[2]
        E = np.eye(d)

        def c(x: Arr) -> Arr:
            return self._terms(q, x)[1] - g

        cq = c(qd)
        cols = [0.5 * (c(qd + E[j]) - cq - c(np.broadcast_to(E[j], qd.shape))) for j in range(d)]
        return np.stack(cols, axis=-1)

    def gravity(self, q: Arr) -> Arr:
        """Gravity vector :math:`g(q)`, shape ``(..., N, d)``."""
        return self._terms(q)[2]

    def bias(self, q: Arr, qd: Arr) -> Arr:
        r"""Bias forces :math:`C(q,\dot q)\dot q+g(q)`, shape ``(..., N, d)``."""
        _, X, G = self._terms(q, qd)
        if self.has_bias_law():
            return X
        return np.einsum("...ij,...j->...i", X, np.asarray(qd, float)) + G

    def solve(self, q: Arr, b: Arr) -> Arr:
        """:math:`M(q)^{-1}b` (numpy, for users and tests)."""
        return np.linalg.solve(self.inertia(q), np.asarray(b, float)[..., None])[..., 0]
