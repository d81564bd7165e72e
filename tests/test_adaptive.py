import numpy as np
import pytest

from mpc_landing.thesis.axis_sim import simulate_arx
from mpc_landing.control.adaptive import AdaptivePID, AdaptivePIDSettings
from mpc_landing.model import plant32

A, B = plant32()
REF = lambda k: np.where((k // 1000) % 2 == 0, 1.0, 2.0)  # noqa: E731


def test_alg1_thesis_settings_settle_on_plant32():
    ctl = AdaptivePID(AdaptivePIDSettings(u_min=-20, u_max=20))
    r = simulate_arx(A, B, ctl, REF, 4000)
    ends = np.arange(999, 4000, 1000)
    # after each set-point change the output settles on the new set-point
    np.testing.assert_allclose(r.y[ends], r.r[ends], atol=2e-3)
    d = ctl.diagnostics
    assert 0 < d.g < 1 and 1 <= d.T0_steps < 30  # the gain and period have adapted


def test_alg1_holds_the_command_between_algorithm_instants():
    ctl = AdaptivePID(AdaptivePIDSettings(T0_steps=5))
    ctl.reset(0.0, np.zeros(1), 0.0)
    us = [ctl.step(k, np.zeros(1), 1.0) for k in range(5)]
    assert us[0] != 0.0 and len(set(us)) == 1


def _gain_change(noise_variant, e_hist_new_to_old):
    ctl = AdaptivePID(AdaptivePIDSettings(noise_variant=noise_variant, h0=1.0, T0_steps=1))
    e, e1, e2, e3, e4 = e_hist_new_to_old
    ctl.reset(0.0, np.zeros(1), 0.0)
    ctl.w1 = 0.0
    ctl.e_hist = [e1, e2, e3, e4]
    g0 = ctl.g
    # w = 2e gives w1 = e after the set-point filter and y = 0, so the error is e
    ctl.step(0.0, np.zeros(1), 2.0 * e)
    return ctl.g - g0


def test_eq18_is_blind_to_period_four_oscillation():
    hist = (1.0, 0.0, -1.0, 0.0, 1.0)  # e(l), e(l-1), ..., e(l-4)
    assert _gain_change(False, hist) < 0  # Alg. 1 sees the oscillation
    assert _gain_change(True, hist) > 0  # eq. (18) as printed does not


def test_alg1_raises_on_divergence_without_limits():
    ctl = AdaptivePID(AdaptivePIDSettings(noise_variant=True))
    with pytest.raises(FloatingPointError, match="diverged"):
        simulate_arx(A, B, ctl, REF, 40000)


def test_bad_settings():
    with pytest.raises(ValueError, match="c2"):
        AdaptivePIDSettings(c2=1.5)
