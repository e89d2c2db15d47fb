"""Small dense linear algebra for the kernels: d x d symmetric positive definite solves, and the LU
factorisation (partial pivoting) of the linearly implicit integrator's blocks.

Written out here because the kernels call it once per robot and evaluation, where a LAPACK call
(``np.linalg.solve``) would allocate and cost microseconds for d = 2..7; the integrator factors N blocks of
(2d + n_c)^2 per step, where one batched ``np.linalg.inv`` cost 190 us against a few for this loop.
"""

from __future__ import annotations

import math

from .part import law

__all__ = ["computed_torque", "lu_factor_inplace", "lu_solve_inplace", "solve_default", "spd_solve"]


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
    controller's :math:`\tau_{i,2}`; per entry in the order j = 0, 1, ... ``out`` may be ``h0`` itself (entry k
    reads only h0[k] before writing out[k]): the engine composes the bias forces :math:`h=C\dot q+g` so, from the
    gravity vector already in h (docs/model.md §5)."""
    d = out.shape[0]
    for k in range(d):
        t = h0[k]
        for j in range(d):
            t += M0[k, j] * v[j]
        out[k] = t


@law
def lu_factor_inplace(A, piv):
    """LU factorisation with partial pivoting of the square ``A``, in place (unit lower L below the diagonal, U on
    and above it; row k was swapped with row ``piv[k]``). A zero pivot is left as is: the solve then gives inf or
    NaN, which the integrator rejects."""
    n = A.shape[0]
    for k in range(n):
        p = k
        big = abs(A[k, k])
        for r in range(k + 1, n):
            if abs(A[r, k]) > big:
                big = abs(A[r, k])
                p = r
        piv[k] = p
        if p != k:
            for c in range(n):
                t = A[k, c]
                A[k, c] = A[p, c]
                A[p, c] = t
        dk = A[k, k]
        if dk != 0.0:
            for r in range(k + 1, n):
                f = A[r, k] / dk
                A[r, k] = f
                if f != 0.0:
                    for c in range(k + 1, n):
                        A[r, c] -= f * A[k, c]


@law
def lu_solve_inplace(A, piv, b):
    """Solve with the factors of :func:`lu_factor_inplace`; ``b`` is overwritten by the solution."""
    n = A.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            t = b[k]
            b[k] = b[p]
            b[p] = t
    for r in range(n):
        t = b[r]
        for c in range(r):
            t -= A[r, c] * b[c]
        b[r] = t
    for r in range(n - 1, -1, -1):
        t = b[r]
        for c in range(r + 1, n):
            t -= A[r, c] * b[c]
        b[r] = t / A[r, r]
