import math

import numpy as np
import pytest
from scipy.signal import lfilter

from mpc_landing.control.pid import PID, PIDSettings

T0 = 0.1
KP, TI, TD = 2.0, 1.5, 0.3
rng = np.random.default_rng(3)
E = rng.standard_normal(200)


def run_open_loop(pid, e):
    """Drive the controller with reference e and output 0, so the error is e."""
    pid.reset(0.0, np.zeros(1), 0.0)
    pid._fresh = False  # start from zero history, as lfilter does
    pid.e1 = pid.e2 = 0.0
    pid.u_I = 0.0
    return np.array([pid.step(k * T0, np.zeros(1), ek) for k, ek in enumerate(e)])


def test_positional_equals_eq14_transfer_function():
    # (14): K_P (1 + T0/T_I * z/(z-1) ... ) with the forward rectangle of (13):
    # I-part T0/T_I * 1/(1 - z^-1), D-part T_D/T0 (1 - z^-1).
    u = run_open_loop(PID(PIDSettings(KP, TI, TD, T0, form="positional")), E)
    ref = KP * (E + lfilter([T0 / TI], [1, -1], E) + TD / T0 * lfilter([1, -1], [1], E))
    np.testing.assert_allclose(u, ref, rtol=1e-10, atol=1e-12)


def test_incremental_equals_its_transfer_function():
    # (15): (1 - z^-1) U = K_P [(1 - z^-1) + T0/T_I z^-1 + T_D/T0 (1 - z^-1)^2] E
    num = KP * (np.array([1, -1, 0]) + np.array([0, T0 / TI, 0])
                + TD / T0 * np.array([1, -2, 1]))
    u = run_open_loop(PID(PIDSettings(KP, TI, TD, T0, form="incremental")), E)
    np.testing.assert_allclose(u, lfilter(num, [1, -1], E), rtol=1e-10, atol=1e-12)


def test_filtered_component_form_equals_eq16():
    N = 10.0
    beta = math.exp(-T0 * N / TD)
    u = run_open_loop(PID(PIDSettings(KP, TI, TD, T0, form="component", N=N)), E)
    # (16): K_P (1 + T0/T_I z/(z-1) + N (z-1)/(z-beta)), forward-rectangle integral.
    ref = KP * (E + lfilter([T0 / TI], [1, -1], E) + N * lfilter([1, -1], [1, -beta], E))
    np.testing.assert_allclose(u, ref, rtol=1e-10, atol=1e-12)


def test_takahashi_eq24():
    y = rng.standard_normal(50)
    w = 1.0
    pid = PID(PIDSettings(KP, TI, TD, T0, form="takahashi"))
    pid.reset(0.0, np.array([0.0]), 0.0)
    pid._fresh = False
    pid.y1 = pid.y2 = 0.0
    u_prev, y1, y2 = 0.0, 0.0, 0.0
    for k in range(50):
        u = pid.step(k * T0, np.array([y[k]]), w)
        ref = KP * (-y[k] + y1 + T0 / TI * (w - y[k]) + TD / T0 * (2 * y1 - y[k] - y2)) + u_prev
        assert u == pytest.approx(ref, rel=1e-12)
        u_prev, y2, y1 = ref, y1, y[k]


def _saturated_first_order(pid, steps=400):
    # y+ = 0.9 y + 0.1 u, set-point 1, |u| <= 1.2: the integral winds up without tracking.
    y, out = 0.0, []
    pid.reset(0.0, np.zeros(1), 0.0)
    for k in range(steps):
        u = pid.step(k * T0, np.array([y]), 1.0)
        y = 0.9 * y + 0.1 * u
        out.append(y)
    return np.array(out)


def test_anti_windup_reduces_overshoot():
    common = dict(K_P=2.0, T_I=0.3, T_D=0.0, T0=T0, form="component", u_min=-1.1, u_max=1.1)
    with_aw = _saturated_first_order(PID(PIDSettings(**common)))
    without = _saturated_first_order(PID(PIDSettings(**common, T_t=1e9)))
    assert with_aw.max() - 1 < without.max() - 1
    assert abs(with_aw[-1] - 1) < 1e-3


def test_bumpless_reset():
    pid = PID(PIDSettings(KP, TI, TD, T0, form="positional"))
    pid.reset(0.0, np.array([0.5]), 3.0)
    u = pid.step(0.0, np.array([0.5]), 0.5)  # zero error: the command stays where it was
    assert u == pytest.approx(3.0)


@pytest.mark.parametrize("kw, field", [(dict(K_P=0), "K_P"), (dict(T_I=0), "T_I"),
                                       (dict(N=50, form="component"), "N"),
                                       (dict(N=5), "component form"),
                                       (dict(form="weird"), "form")])
def test_bad_settings(kw, field):
    args = dict(K_P=1.0, T_I=1.0, T_D=0.1, T0=0.1)
    args.update(kw)
    with pytest.raises(ValueError, match=field):
        PIDSettings(**args)
