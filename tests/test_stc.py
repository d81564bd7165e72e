import math

import numpy as np
import pytest

from mpc_landing.thesis.axis_sim import simulate_arx, simulate_state_space
from mpc_landing.control.stc import SelfTuningRegulator, STCSettings
from mpc_landing.control.tuning import critical_parameters
from mpc_landing.model import arx_polynomials, plant32, thesis_axis_model

A, B = plant32()


def test_stc_on_plant32_tracks_and_finds_the_critical_point():
    theta0 = (-2.0, 1.0, -0.3, 0.01, 0.02, 0.01)
    stc = SelfTuningRegulator(STCSettings(T0=1.0, theta0=theta0, lam=0.998))
    ref = lambda k: np.where((k // 750) % 2 == 0, 1.0, 2.0)  # noqa: E731
    r = simulate_arx(A, B, stc, ref, 3000)
    ends = np.arange(749, 3000, 750)
    np.testing.assert_allclose(r.y[ends], r.r[ends], atol=1e-3)
    true = critical_parameters(A, B, 1.0)
    d = stc.diagnostics
    # Closed-loop data excite the plant mostly near the loop's crossover, which is where the
    # critical point lies: its estimate is good even where individual parameters are not.
    assert d.K_PK == pytest.approx(true.K_PK, rel=0.1)
    assert d.T_K == pytest.approx(true.T_K, rel=0.1)
    assert d.tuned


def test_stc_alg3_on_a_second_order_plant():
    A2, B2 = [1.0, -1.5, 0.7], [0.0, 0.1, 0.05]
    stc = SelfTuningRegulator(STCSettings(T0=1.0, theta0=(-1.4, 0.6, 0.08, 0.06),
                                          method="alg3", lam=0.995))
    r = simulate_arx(A2, B2, stc, 1.0, 600)
    assert abs(r.y[-1] - 1.0) < 1e-3


def test_stc_on_the_drone_model_reverse_acting():
    m = thesis_axis_model()
    A3, B3 = arx_polynomials(m)
    theta0 = tuple(np.concatenate([A3[1:], B3[1:] * 1.3]))  # gain 30 % off
    stc = SelfTuningRegulator(STCSettings(T0=m.Ts, theta0=theta0, action=-1, lam=0.999,
                                          P0=1e-6))
    r = simulate_state_space(m, stc, 1000.0, int(120 / m.Ts))
    assert abs(r.y[-1] - 1000.0) < 20.0  # mm, within 2 % after 2 minutes


def test_bad_settings():
    with pytest.raises(ValueError, match="alg3"):
        STCSettings(T0=1.0, theta0=(0, 0, 0, 0, 0, 0), method="alg3")


def test_the_critical_parameters_are_recomputed_only_when_the_estimate_moved():
    """retune_tol (issue 33): the costly frequency sweep runs when theta moved by more than
    the tolerance since the last one, and the gains in between are those of that estimate;
    retune_tol = 0 is the thesis's every-sample schedule."""
    theta0 = (-2.0, 1.0, -0.3, 0.01, 0.02, 0.01)
    ref = lambda k: np.where((k // 750) % 2 == 0, 1.0, 2.0)  # noqa: E731
    calls = {}
    for tol in (0.0, 1e-4):
        stc = SelfTuningRegulator(STCSettings(T0=1.0, theta0=theta0, lam=0.998,
                                              retune_tol=tol))
        n = [0]
        gains, tuned = stc._gains, []

        def counted(theta, gains=gains, n=n):
            n[0] += 1
            tuned.append(theta.copy())
            return gains(theta)

        stc._gains = counted
        r = simulate_arx(A, B, stc, ref, 3000)
        calls[tol] = n[0]
        ends = np.arange(749, 3000, 750)
        np.testing.assert_allclose(r.y[ends], r.r[ends], atol=1e-3)  # it still tracks
        if tol:  # between recomputations the estimate stayed within the tolerance
            last = tuned[-1]
            assert np.max(np.abs(stc.rls.theta - last)) <= tol * np.max(np.abs(last))
    assert calls[0.0] >= 2990  # every sample (but for those with no new estimate)
    assert calls[1e-4] < calls[0.0] / 10


def test_a_retune_tolerance_out_of_range_is_refused():
    with pytest.raises(ValueError, match="retune_tol"):
        STCSettings(T0=1.0, theta0=(-1.0, 0.1), retune_tol=1.5)


def test_a_gain_change_stays_in_the_incremental_command():
    """The mechanism behind every-sample retuning's failures (docs/results.md): eq. (24) is
    incremental, u(k) = u(k-1) + K_P(k) b(k), so a one-sample gain blip at a sample with a large
    bracket b leaves (K_P' - K_P) b in the command for good, while at a fixed gain the same measurement
    history returns the command to where it was (closed form: the sums telescope)."""
    from mpc_landing.control.pid import PID, PIDSettings

    y = np.zeros(40)
    y[10:12] = 1.0  # a 2-sample jump of the measurement (a bracket of size ~1 and back)
    runs = {}
    for change in (False, True):
        pid = PID(PIDSettings(0.5, math.inf, 0.0, 0.1, form="takahashi"))
        pid.reset(0.0, 0.0, 0.0)
        u = []
        for k, yk in enumerate(y):
            if change and k in (10, 11):  # +0.1 on the jump's sample only (a K_PK spike)
                pid.set_parameters(0.6 if k == 10 else 0.5, math.inf, 0.0)
            u.append(pid.step(0.1 * k, yk, 0.0))
        runs[change] = np.array(u)
    assert runs[False][-1] == pytest.approx(0.0, abs=1e-15)  # (P only: back to zero)
    b10 = -(y[10] - y[9])  # the bracket -(y(k) - y(k-1)) at k = 10 (no I, no D)
    assert runs[True][-1] == pytest.approx((0.6 - 0.5) * b10, rel=1e-12)
