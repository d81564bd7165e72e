import math

import numpy as np
import pytest

from mpc_landing import units as U


def test_pitch_sign_nose_down_is_forward():
    # AR.Drone: theta < 0 is nose down (forward); REP-103 pitch > 0 is nose down.
    assert U.pitch_from_navdata(-1000.0) == pytest.approx(math.radians(1.0))
    assert U.pitch_to_navdata(math.radians(1.0)) == pytest.approx(-1000.0)


def test_roll_and_yaw_signs():
    assert U.roll_from_navdata(2000.0) == pytest.approx(math.radians(2.0))
    # psi clockwise > 0 -> REP-103 yaw counter-clockwise > 0
    assert U.yaw_from_navdata(90_000.0) == pytest.approx(-math.pi / 2)


def test_velocity_frames():
    v = U.velocity_from_navdata(100.0, 200.0, -300.0)  # fwd, right, down (mm/s)
    np.testing.assert_allclose(v, [0.1, -0.2, 0.3])
    np.testing.assert_allclose(U.velocity_to_navdata(v), [100.0, 200.0, -300.0])


@pytest.mark.parametrize("x", [-0.3, -1e-4, 0.0, 0.2, 0.5])
def test_round_trips(x):
    assert U.pitch_from_navdata(U.pitch_to_navdata(x)) == pytest.approx(x, abs=1e-15)
    assert U.roll_from_navdata(U.roll_to_navdata(x)) == pytest.approx(x, abs=1e-15)
    assert U.yaw_from_navdata(U.yaw_to_navdata(x)) == pytest.approx(x, abs=1e-15)


def test_wrap_angle():
    np.testing.assert_allclose(U.wrap_angle(np.array([3 * math.pi / 2, -3 * math.pi / 2, 0.1])),
                               [-math.pi / 2, math.pi / 2, 0.1])


def test_pcmd_conventions():
    lim = dict(tilt_max=0.21, vz_max=0.7, yaw_rate_max=1.75)
    # Forward (nose down) pitch -> negative PCMD pitch; left roll -> negative PCMD roll;
    # up -> positive gaz; counter-clockwise yaw -> negative PCMD yaw (clockwise > 0).
    roll, pitch, gaz, yaw = U.command_to_pcmd(0.105, -0.105, 0.35, 0.875, **lim)
    assert (roll, pitch, gaz, yaw) == pytest.approx((-0.5, -0.5, 0.5, -0.5))
    back = U.command_from_pcmd(roll, pitch, gaz, yaw, **lim)
    np.testing.assert_allclose(back, [0.105, -0.105, 0.35, 0.875])
    assert U.command_to_pcmd(1.0, 0, 0, 0, **lim)[1] == -1.0  # clipped
