"""Small dense linear algebra for the kernels: d x d symmetric positive definite solves.

Written out here because the kernels call it once per robot and evaluation, where a LAPACK call
(``np.linalg.solve``) would allocate and cost microseconds for d = 2..7.
"""

from __future__ import annotations

import math

from .part import law

__all__ = ["computed_torque", "solve_default", "spd_solve"]


@law
def spd_solve(M, b, x, d):
    """Solve ``M x = b`` for a symmetric positive definite ``M`` (d x d) by Cholesky, in place of ``M``.

    ``M`` is overwritten by its Cholesky factor (lower triangle). A non-positive pivot gives NaN, which the
    engine reports as a divergence.
    """
    for j in range(d):
        s = M[j, j]
        for k in range(j):
            s -= M[j, k] * M[j, k]
        ljj = math.sqrt(s) if s > 0.0 else math.nan
        M[j, j] = ljj
        for i in range(j + 1, d):
            t = M[i, j]
            for k in range(j):
                t -= M[i, k] * M[j, k]
            M[i, j] = t / ljj
    for i in range(d):
        t = b[i]
        for k in range(i):
            t -= M[i, k] * x[k]
        x[i] = t / M[i, i]
    for i in range(d - 1, -1, -1):
        t = x[i]
        for k in range(i + 1, d):
            t -= M[k, i] * x[k]
        x[i] = t / M[i, i]


@law
def solve_default(P, i, M, b, x):
    """The default ``solve`` law of a robot: Cholesky (``M`` is overwritten)."""
    spd_solve(M, b, x, M.shape[0])


@law
def computed_torque(M0, h0, v, out):
    r"""The computed-torque term of the nominal model, :math:`h_0+M_0v` (``out`` of size d), shared by every
    controller's :math:`\tau_{i,2}`."""
    d = out.shape[0]
    for k in range(d):
        t = h0[k]
        for j in range(d):
            t += M0[k, j] * v[j]
        out[k] = t
