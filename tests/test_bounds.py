import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cftlab import bounds as B
from cftlab.errors import ConfigError


def test_known_values():
    assert B.settling_time(1, 1, 1.5, 0.5) == pytest.approx(4.0)
    assert B.settling_time(1, 1, 1.5, 0.5, "exact") == pytest.approx(math.pi, abs=1e-12)
    assert B.settling_time(8, 8, 2, 0.5) == pytest.approx(0.375)
    assert B.settling_time(8, 8, 2, 0.5, "exact") == pytest.approx(0.302300, abs=1e-6)
    # theta = 1: 1/(sigma(p-1)) + arctan(sqrt(sigma/eta)) / ((1-q) sqrt(sigma eta)) = 2 + pi/2
    assert B.settling_time(1, 1, 1.5, 0.5, "theta") == pytest.approx(2 + math.pi / 2)


def test_exact_matches_quadrature():
    from scipy.integrate import quad

    for s, e, p, q in [(1, 1, 1.5, 0.5), (8, 8, 2, 0.5), (2.6390, 1.8517, 1.4, 8 / 9), (0.3, 5.0, 3.0, 0.2)]:
        def f(v, s=s, e=e, p=p, q=q):
            return 1 / (s * v**p + e * v**q)

        val = quad(f, 0, 1)[0] + quad(f, 1, np.inf)[0]
        assert B.settling_time(s, e, p, q, "exact") == pytest.approx(val, rel=1e-7)


def test_errors():
    with pytest.raises(ConfigError, match="theta = .* > 1"):
        B.settling_time(8, 8, 2, 0.5, "theta")
    with pytest.raises(ConfigError, match="p > 1"):
        B.settling_time(1, 1, 1.0, 0.5)
    with pytest.raises(ConfigError, match="0 < q < 1"):
        B.settling_time(1, 1, 2.0, 1.0)
    with pytest.raises(ConfigError, match="sigma"):
        B.settling_time(0, 1, 2.0, 0.5)
    with pytest.raises(ConfigError, match="method"):
        B.settling_time(1, 1, 2.0, 0.5, "bogus")  # type: ignore[arg-type]


@settings(max_examples=200, deadline=None)
@given(st.floats(0.01, 100), st.floats(0.01, 100), st.floats(1.01, 5), st.floats(0.01, 0.99))
def test_exact_never_exceeds_classical(sigma, eta, p, q):
    exact = B.settling_time(sigma, eta, p, q, "exact")
    assert 0 < exact <= B.settling_time(sigma, eta, p, q, "classical") * (1 + 1e-12)
    if B.theta(p, q) <= 1:
        assert exact <= B.settling_time(sigma, eta, p, q, "theta") * (1 + 1e-12)
        assert B.settling_time(sigma, eta, p, q, "theta") <= B.settling_time(sigma, eta, p, q) * (1 + 1e-12)


def test_simulated_scalar_system_settles_before_exact_bound():
    sigma, eta, p, q = 1.0, 1.0, 1.5, 0.5
    x0 = np.array([1e2, 1e3, 1e4, 1e5, 1e6])
    tstar = B.settling_time(sigma, eta, p, q, "exact")
    f = lambda t, x: -sigma * np.sign(x) * np.abs(x) ** p - eta * np.sign(x) * np.abs(x) ** q  # noqa: E731
    h, n = 1e-4, 35_000  # classical RK4, written out (the engine's integrator is tested in test_engine.py)
    x = x0.astype(float)
    rec = [x.copy()]
    for k in range(n):
        t = k * h
        k1 = f(t, x)
        k2 = f(t + h / 2, x + h / 2 * k1)
        k3 = f(t + h / 2, x + h / 2 * k2)
        k4 = f(t + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if (k + 1) % 10 == 0:
            rec.append(x.copy())
    ts = np.arange(len(rec)) * 10 * h
    xs = np.array(rec)
    for j, x in enumerate(x0):
        settled = ts[np.argmax(np.abs(xs[:, j]) < 1e-6)]
        assert np.abs(xs[ts >= settled, j]).max() < 1e-6
        exact_from_x = 2 * math.atan(math.sqrt(x))  # integral_0^x dV/(V^1.5 + V^0.5)
        assert settled <= tstar
        assert settled == pytest.approx(exact_from_x, abs=5e-3)


def test_paper_times(paper):
    t = B.paper_times(paper)
    assert t["paper"]["T_e"] == pytest.approx(0.375, abs=1e-3)
    assert t["paper"]["T_l"] == pytest.approx(9.3603, abs=1e-3)
    assert t["paper"]["T_f"] == pytest.approx(9.7353, abs=1e-3)
    assert t["classical"]["T_e"] == pytest.approx(0.375, abs=1e-3)
    assert t["classical"]["T_l"] == pytest.approx(11.558, abs=1e-3)
    assert t["classical"]["T_f"] == pytest.approx(11.933, abs=1e-3)
    assert round(t["paper"]["T_e"], 2) == 0.38 and round(t["paper"]["T_l"], 2) == 9.36
    assert round(t["paper"]["T_f"], 2) == 9.74
    assert B.observer_time(paper) == pytest.approx(0.375)
    assert B.local_time(paper, "classical") == pytest.approx(11.5576, abs=1e-4)
    reach, slide = B.local_phases(paper)
    assert reach.theta == pytest.approx(3.6) and B.observer_phase(paper).theta == pytest.approx(2.0)
    with pytest.raises(ConfigError, match="convention"):
        B.local_time(paper, "bogus")  # type: ignore[arg-type]
