"""The Euler-Lagrange protocol ``H(q) q'' + C(q, q') q' + G(q) = u`` (paper eq. (2))."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = ["EulerLagrange"]


@runtime_checkable
class EulerLagrange(Protocol):
    """A batch of N robots with d joints each; every array has shape ``(..., N, d)``.

    ``inertia`` returns ``H`` of shape ``(..., N, d, d)`` (Property 1: symmetric positive
    definite), ``coriolis`` returns ``C`` with ``H' - 2C`` skew-symmetric (Property 2).
    """

    n_robots: int
    dof: int

    def inertia(self, q: NDArray[np.float64]) -> NDArray[np.float64]: ...

    def coriolis(self, q: NDArray[np.float64], qd: NDArray[np.float64]) -> NDArray[np.float64]: ...

    def gravity(self, q: NDArray[np.float64]) -> NDArray[np.float64]: ...

    def terms(self, q: NDArray[np.float64], qd: NDArray[np.float64]
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(H, C q', G)`` in one pass (the hot path)."""
        ...

    def solve(self, H: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        """``H^{-1} b`` for a batch of inertia matrices."""
        ...
