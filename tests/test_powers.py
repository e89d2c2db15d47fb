import numpy as np
import pytest

from cftlab.errors import ConfigError
from cftlab.powers import OddPower, odd_power, sat, sig, smooth_sign


def test_sig_closed_form_and_zero():
    x = np.array([-4.0, -1.0, 0.0, 1.0, 9.0])
    np.testing.assert_allclose(sig(x, 0.5), [-2.0, -1.0, 0.0, 1.0, 3.0])
    np.testing.assert_allclose(sig(x, 2.0), [-16.0, -1.0, 0.0, 1.0, 81.0])
    assert np.all(np.isfinite(sig(np.zeros(3), 0.5)))


@pytest.mark.parametrize(("num", "den", "signed"), [
    (46, 45, False),   # a = m3/n3 - m4/n4: even numerator -> |x|^a (spec §1)
    (1, 45, True),     # a - 1
    (9, 7, True),      # n4/m4
    (2, 7, False),     # (n4 - m4)/m4
    (5, 7, True),      # (2 m4 - n4)/m4
    (9, 5, True), (7, 9, True),
    (4, 6, False),     # reduces to 2/3: even numerator
])
def test_parity_rule(num, den, signed):
    p = OddPower(num, den)
    assert p.signed is signed
    x = np.array([-2.0, 2.0])
    y = p(x)
    assert y[1] == pytest.approx(2.0 ** (num / den))
    assert y[0] == pytest.approx(-y[1] if signed else y[1])


def test_odd_power_rejects_even_denominator_and_nonpositive():
    with pytest.raises(ConfigError, match="even denominator"):
        OddPower(1, 2)
    with pytest.raises(ConfigError, match="positive"):
        OddPower(0, 3)
    assert odd_power(-8.0, 1, 3) == pytest.approx(-2.0)


def test_boundary_layer_signs():
    x = np.array([-1.0, -0.01, 0.0, 0.01, 1.0])
    np.testing.assert_allclose(smooth_sign(x, "sign"), np.sign(x))
    np.testing.assert_allclose(smooth_sign(x, "tanh", 0.05), np.tanh(x / 0.05))
    np.testing.assert_allclose(smooth_sign(x, "sat", 0.05), [-1, -0.2, 0, 0.2, 1])
    np.testing.assert_allclose(sat(x, 0.05), smooth_sign(x, "sat", 0.05))
    with pytest.raises(ConfigError, match="sign mode"):
        smooth_sign(x, "bogus")  # type: ignore[arg-type]
