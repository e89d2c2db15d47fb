import numpy as np
import pytest

from cftlab.errors import ConfigError
from cftlab.integrate import integrate, n_steps


def osc(t, x):
    return np.stack([x[..., 1], -x[..., 0] + 0.1 * np.cos(t)], -1)


def exact(t):
    # x'' + x = 0.1 cos t, x(0)=1, x'(0)=0  ->  x = cos t + 0.05 t sin t
    return np.array([np.cos(t) + 0.05 * t * np.sin(t), -np.sin(t) + 0.05 * (np.sin(t) + t * np.cos(t))])


@pytest.mark.parametrize(("method", "order"), [("rk4", 4), ("heun", 2), ("euler", 1)])
def test_convergence_order(method, order):
    errs = []
    hs = [0.1, 0.05, 0.025]
    for h in hs:
        ts, xs = integrate(osc, np.array([1.0, 0.0]), 5.0, h, method=method)
        errs.append(np.abs(xs[-1] - exact(5.0)).max())
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert rates == pytest.approx([order, order], abs=0.25)


def test_recording_and_batch():
    x0 = np.array([[1.0, 0.0], [2.0, 0.0]])
    ts, xs = integrate(osc, x0, 1.0, 0.01, record_every=0.1)
    assert len(ts) == 11 and xs.shape == (11, 2, 2)
    np.testing.assert_allclose(ts, np.linspace(0, 1, 11), atol=1e-15)
    ts1, xs1 = integrate(osc, x0[0], 1.0, 0.01, record_every=0.1)
    np.testing.assert_array_equal(xs[:, 0], xs1)
    seen = []
    integrate(osc, x0, 0.05, 0.01, on_record=lambda k, t, x: seen.append((k, round(t, 12))))
    assert seen == [(k, round(0.01 * k, 12)) for k in range(6)]


def test_errors():
    with pytest.raises(ConfigError, match="multiple of dt"):
        n_steps(1.0, 0.3)
    with pytest.raises(ConfigError, match="positive step"):
        n_steps(1.0, 0.0)
    with pytest.raises(ConfigError, match="integrator"):
        integrate(osc, np.zeros(2), 1.0, 0.1, method="rk45")  # type: ignore[arg-type]
    with pytest.raises(FloatingPointError, match="t = 0.2"):
        integrate(lambda t, x: x * np.inf if t > 0.15 else x, np.ones(2), 1.0, 0.1)
