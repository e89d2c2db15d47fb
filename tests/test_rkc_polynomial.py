"""The RKC stability polynomial in its Chebyshev closed form and the stability limits computed on it (issue 29,
item 4: "correct numerics statements").

References, independent of the code under test:
* the published three-term recurrence of RKC (Sommeijer, Shampine & Verwer 1997, eqs. (2.5)-(2.9)) applied
  stage by stage to the test equation y' = lambda y, in exact rational arithmetic for real z (so no round-off at
  all) and in complex floating point off the axis;
* the closed forms of the real stability limit: 2 w0 / w1 for even s, (w0 + cosh(arccosh((1 + a_s)/b_s)/s)) / w1
  for odd s, and the classical RK4 limit 2.785293563405282 (where |1 + z + z^2/2 + z^3/6 + z^4/24| = 1).
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from cftlab.engine.tableau import (
    RKC_DAMPING,
    TABLEAUX,
    _polynomial,
    fixed_tableau,
    rkc,
    rkc_coefficients,
    rkc_polynomial,
    stability_function,
    stability_limit,
)

STAGES = range(2, 21)


def _recurrence(s: int, damping: Fraction, z):
    """R(z) of s-stage RKC from its stages: Y_0 = 1, Y_1 = 1 + mu~_1 z, Y_j = (1 - mu_j - nu_j) + mu_j Y_{j-1}
    + nu_j Y_{j-2} + mu~_j z Y_{j-1} + gamma~_j z (published form). Exact when ``damping`` and ``z`` are
    Fractions; the Chebyshev values at w0 come from their own recurrence in the same arithmetic."""
    w0 = 1 + damping / s**2
    T, dT, d2T = [1, w0], [0, 1], [0, 0]
    for j in range(2, s + 1):
        T.append(2 * w0 * T[j - 1] - T[j - 2])
        dT.append(2 * T[j - 1] + 2 * w0 * dT[j - 1] - dT[j - 2])
        d2T.append(4 * dT[j - 1] + 2 * w0 * d2T[j - 1] - d2T[j - 2])
    w1 = dT[s] / d2T[s]
    b = [None, None] + [d2T[j] / dT[j] ** 2 for j in range(2, s + 1)]
    b[0] = b[1] = b[2]
    a = [1 - b[j] * T[j] for j in range(s + 1)]
    Y = [1, 1 + b[1] * w1 * z]
    for j in range(2, s + 1):
        mu, nu = 2 * b[j] * w0 / b[j - 1], -b[j] / b[j - 2]
        mut = 2 * b[j] * w1 / b[j - 1]
        Y.append((1 - mu - nu) + mu * Y[j - 1] + nu * Y[j - 2] + mut * z * Y[j - 1] - a[j - 1] * mut * z)
    return Y[s]


EPS = Fraction(2, 13)


@pytest.mark.parametrize("s", STAGES)
def test_closed_form_equals_the_stage_by_stage_evaluation(s):
    """On the real stability interval (exact rational reference) and on a strip around it (complex floats)."""
    beta = stability_limit(f"rkc{s}")
    ys = [Fraction(k, 40) * Fraction(beta).limit_denominator(10**6) for k in range(41)]
    exact = np.array([float(_recurrence(s, EPS, -y)) for y in ys])
    closed = rkc_polynomial(s, -np.array([float(y) for y in ys]))
    assert np.abs(closed - exact).max() < 1e-11   # the last point: |dR/dz| ~ b s^2 w1 there
    z = -np.linspace(0, beta, 17)[:, None] + 1j * np.array([-2.0, -0.5, 0.5, 2.0])[None, :]
    ref = np.array([[_recurrence(s, 2 / 13, complex(zz)) for zz in row] for row in z])
    assert np.abs(rkc_polynomial(s, z) - ref).max() < 1e-10 * max(1.0, np.abs(ref).max())
    assert np.abs(stability_function(f"rkc{s}", z.ravel()) - ref.ravel()).max() < 1e-10 * max(1.0, np.abs(ref).max())


def test_the_monomial_sum_is_what_lost_accuracy():
    """Why the closed form: the Butcher table's monomial sum is 3e-2 off at s = 20 inside the interval (the
    issue's measurement), while the closed form agrees with the exact stages to 1e-12 (above)."""
    s = 20
    t = rkc(s)
    ys = np.linspace(0, stability_limit("rkc20"), 401)
    exact = np.array([float(_recurrence(s, EPS, -Fraction(y))) for y in ys])
    assert np.abs(_polynomial(t.A, t.b, -ys + 0j) - exact).max() > 1e-2
    assert np.abs(rkc_polynomial(s, -ys) - exact).max() < 1e-12


def _limit_closed_form(s: int, damping: float) -> float:
    w0, w1, a, b = rkc_coefficients(s, damping)
    if s % 2 == 0:
        return 2 * w0 / w1
    return (w0 + math.cosh(math.acosh((1 + a) / b) / s)) / w1


@pytest.mark.parametrize("damping", [None, 0.5, 4.0])
@pytest.mark.parametrize("s", STAGES)
def test_stability_limit_against_its_closed_form(s, damping):
    eps = RKC_DAMPING if damping is None else damping
    assert stability_limit(f"rkc{s}", damping) == pytest.approx(_limit_closed_form(s, eps), rel=1e-8)


def test_known_limits():
    """The values the docs quote: rkc8 41.22 (not 41.6), rkc10 64.74, rkc20 260.752 (the monomial sum gave
    260.772), rkc8 at epsilon = 4: 30.18 (the small-epsilon formula 2/3 (s^2 - 1)(1 - 2 eps/15) gives 19.6);
    RK4 2.7853, Heun and Euler 2."""
    assert stability_limit("rkc8") == pytest.approx(41.2161, abs=1e-4)
    assert stability_limit("rkc10") == pytest.approx(64.7381, abs=1e-4)
    assert stability_limit("rkc20") == pytest.approx(260.7526, abs=1e-4)
    assert stability_limit("rkc8", 4.0) == pytest.approx(30.1758, abs=1e-4)
    assert 2 / 3 * 63 * (1 - 2 * 4 / 15) == pytest.approx(19.6)
    assert stability_limit("rk4") == pytest.approx(2.785293563405282, rel=1e-8)
    assert stability_limit("heun") == pytest.approx(2.0, rel=1e-8)
    assert stability_limit("euler") == pytest.approx(2.0, rel=1e-8)


@pytest.mark.parametrize("s", STAGES)
def test_interior_maxima_are_a_plus_b_not_one_minus_eps_over_3(s):
    """Between 0 and -beta the local maxima of |R| are a_s + b_s, taken where T_s(w0 + w1 z) = 1
    (x = cos(2 pi k / s)): 0.951-0.964 at the default damping, above 1 - eps/3 = 0.9487, below 1."""
    w0, w1, a, b = rkc_coefficients(s, RKC_DAMPING)
    xk = np.cos(2 * np.pi * np.arange(1, s // 2 + 1) / s)
    assert np.abs(rkc_polynomial(s, (xk - w0) / w1)) == pytest.approx(a + b, abs=1e-12)
    x = np.linspace(-1, math.cos(math.pi / s), 20001)       # from the first interior maximum on to x = -1
    assert np.abs(rkc_polynomial(s, (x - w0) / w1)).max() <= a + b + 1e-12
    assert 1 - RKC_DAMPING / 3 < a + b < 0.965


def test_damped_tables_carry_their_damping_and_other_tables_none():
    assert fixed_tableau("rkc8", 4.0).damping == 4.0 and TABLEAUX["rkc8"].damping == pytest.approx(RKC_DAMPING)
    assert TABLEAUX["rk4"].damping is None
