"""What the real autopilots in SITL found (docs/sitl.md), pinned without a SITL: each defect
the client or the emulator had, with a value seen on the real autopilot where there is one."""

from __future__ import annotations

import math
import struct

import pytest

pytest.importorskip("pymavlink")
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from mpc_landing.links.mavlink.client import ATTITUDE_MASK, _decode_param, _encode_param  # noqa: E402
from mpc_landing.links.mavlink.telemetry import Telemetry  # noqa: E402
from mpc_landing.links.mavlink.thrust import ClimbRateThrust  # noqa: E402
from mpc_landing.world.emulators.autopilot import EmulatedAutopilot  # noqa: E402
from mpc_landing.world.scenario import Scenario  # noqa: E402

S0 = Scenario.load("experiments/s0_calm.toml")
MAV = mavlink2.MAVLink(None, 1, 1)
INT32 = mavlink2.MAV_PARAM_TYPE_INT32


def test_px4_integer_parameters_travel_bytewise():
    # PX4 1.17 SITL answered COM_DL_LOSS_T (INT32, value 10) with this float: 10's bytes
    seen = 1.401298464324817e-44
    assert _decode_param(seen, INT32) == 10.0
    # and 2 must go out as the float whose bytes are the int 2 (a float 2.0 is 1073741824)
    wire = _encode_param(2.0, INT32)
    assert struct.unpack("<i", struct.pack("<f", wire))[0] == 2
    assert struct.unpack("<i", struct.pack("<f", 2.0))[0] == 1073741824
    assert _encode_param(0.25, mavlink2.MAV_PARAM_TYPE_REAL32) == 0.25


def test_a_distance_sensor_is_the_height_within_its_own_range_zero_included():
    # PX4 1.17 SIH spinning up for its take-off: current_distance 0 cm, min 0, max 10000,
    # while its EKF's local height climbed to 0.99 m and the truth stayed 0.00 m
    tel = Telemetry()
    tel.take(MAV.local_position_ned_encode(0, 0.0, 0.0, -0.99, 0.0, 0.0, -0.2), 1.0)
    tel.take(MAV.distance_sensor_encode(0, 0, 10000, 0, 0, 0, 25, 0), 1.0)
    tel.take(MAV.attitude_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 1.0)
    assert tel.nav.altitude == 0.0  # the rangefinder's, not the EKF's
    # (ArduPilot's RNGFND1_MIN 0.2 m: 10 cm is outside its range, no height)
    tel = Telemetry()
    tel.take(MAV.local_position_ned_encode(0, 0.0, 0.0, -0.21, 0.0, 0.0, 0.0), 1.0)
    tel.take(MAV.distance_sensor_encode(0, 20, 1000, 10, 0, 0, 25, 0), 1.0)
    tel.take(MAV.attitude_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 1.0)
    assert tel.nav.altitude == pytest.approx(0.21)  # the local position's
    tel.take(MAV.distance_sensor_encode(0, 0, 10000, 184, 0, 0, 25, 0), 1.1)
    tel.take(MAV.attitude_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 1.1)
    assert tel.nav.altitude == pytest.approx(1.84)  # in flight: the rangefinder's


def test_the_height_falls_back_on_the_local_position_shifted_to_the_last_range():
    # PX4 1.17 SIH, touchdown on the pad (seed 0): the rangefinder's last reading 4 cm while
    # the EKF's local height said 0.58 m; then no reading in range.  The bare local position
    # told the lander it was 0.58 m up half a second after the touchdown.
    tel = Telemetry()
    tel.take(MAV.local_position_ned_encode(0, 0.0, 0.0, -0.58, 0.0, 0.0, 0.6), 1.0)
    tel.take(MAV.distance_sensor_encode(0, 0, 10000, 4, 0, 0, 25, 0), 1.0)
    tel.take(MAV.attitude_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 1.0)
    assert tel.nav.altitude == pytest.approx(0.04)
    tel.take(MAV.local_position_ned_encode(0, 0.0, 0.0, -0.57, 0.0, 0.0, 0.0), 1.7)
    tel.take(MAV.distance_sensor_encode(0, 5, 10000, 0, 0, 0, 25, 0), 1.7)  # (out of range)
    tel.take(MAV.attitude_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 1.7)
    assert tel.nav.altitude == pytest.approx(0.03)  # the local height less 0.54 m


def test_ardupilot_gets_every_body_rate_and_the_emulator_drops_a_partial_mask():
    # ArduPilot 4.6 ignores a SET_ATTITUDE_TARGET that ignores some rates but not all
    assert ATTITUDE_MASK["ardupilot"] & 7 in (0, 7)
    ap = EmulatedAutopilot(S0, 0, "ardupilot")
    ap.attitude_target(1.0, 1 | 2, (1.0, 0.0, 0.0, 0.0), 0.1, 0.5)
    assert ap._setpoint is None
    ap.attitude_target(1.0, ATTITUDE_MASK["ardupilot"], (1.0, 0.0, 0.0, 0.0), 0.1, 0.5)
    assert ap._setpoint is not None


def test_the_climb_rate_thrust_is_arducopters_mapping():
    # ArduCopter 4.6: 0.5 holds, (thrust - 0.5) * 2 * WPNAV_SPEED_UP climbing, the same with
    # WPNAV_SPEED_DN sinking
    m = ClimbRateThrust(0.7, 0.5)
    assert m.thrust(0.0, 0.0, 0.0, 1.0) == 0.5
    for vz in (0.35, 0.7, -0.25, -0.5):
        t = m.thrust(0.0, vz, 0.0, 1.0)
        speed = 0.7 if t > 0.5 else 0.5
        assert (t - 0.5) * 2.0 * speed == pytest.approx(vz)
    assert m.thrust(0.0, 5.0, 0.0, 1.0) == 1.0 and m.thrust(0.0, -5.0, 0.0, 1.0) == 0.0
    with pytest.raises(ValueError):
        ClimbRateThrust(0.0, 1.0)
    assert math.isfinite(m.hover)


def test_the_take_off_wait_runs_on_the_vehicle_s_clock_within_a_wall_bound():
    """Seen in a CI run: ArduCopter SITL on a loaded 2-core machine climbed slower than its
    speed-up, and the take-off wait, on the wall, gave up (then landed it). The wait now runs
    on the vehicle's clock (simulated time), bounded by 4 x the timeout on the wall (a silent
    link stops that clock)."""
    import time

    from mpc_landing.messages import ControlState
    from mpc_landing.trials.live import _wait_taken_off

    class Slow:  # a simulated clock at half the wall's speed; airborne at 0.8 s of it
        def __init__(self, rate):
            self.t0, self.rate = time.monotonic(), rate

        def now(self):
            return self.rate * (time.monotonic() - self.t0)

        @property
        def control_state(self):
            return ControlState.FLYING if self.now() >= 0.8 else ControlState.LANDED

    t0 = time.monotonic()
    assert _wait_taken_off(Slow(0.5), "offboard", 1.0)  # (1.6 s of wall for 0.8 s of its time)
    assert time.monotonic() - t0 >= 1.5  # (past the 1 s a wall-clock wait would have given)
    t0 = time.monotonic()
    assert not _wait_taken_off(Slow(0.0), "offboard", 0.5)  # (a stopped clock: the wall bound)
    assert time.monotonic() - t0 >= 1.9


def _aided_flight(tau: float, bias, seconds: float = 30.0, step_at: float | None = None):
    """A vehicle flying east at 1 m/s (then north), its EKF's velocity off by ``bias(t)``
    (m/s, north, east), its local position the truth (a jump of 5 m north at ``step_at``: an
    EKF reset); 30 Hz.  -> (the navdata's world velocities, the truth's, the dead-reckoned
    displacement's error at the end, m)."""
    tel = Telemetry(velocity_tau=tau)
    dt, n, e = 1.0 / 30.0, 0.0, 0.0
    got, true, reckoned = [], [], [0.0, 0.0]
    for k in range(int(seconds / dt)):
        t = k * dt
        vn, ve = (0.0, 1.0) if t < seconds / 2 else (1.0, 0.0)
        n, e = n + vn * dt, e + ve * dt
        jump = 5.0 if step_at is not None and t >= step_at else 0.0
        bn, be = bias(t)
        tel.take(MAV.local_position_ned_encode(int(1000 * t), n + jump, e, -2.0, vn + bn,
                                               ve + be, 0.0), t)
        tel.take(MAV.attitude_encode(int(1000 * t), 0.0, 0.0, 0.3, 0.0, 0.0, 0.0), t)
        c, s = math.cos(tel.nav.yaw), math.sin(tel.nav.yaw)
        vx, vy = tel.nav.velocity_body
        w = (c * vx - s * vy, s * vx + c * vy)  # (world ENU)
        got.append(w)
        true.append((ve, vn))
        reckoned[0] += w[0] * dt
        reckoned[1] += w[1] * dt
    err = math.hypot(reckoned[0] - e, reckoned[1] - n)
    return got, true, err


def test_the_velocity_is_aided_by_the_local_positions_rate():
    # PX4 1.17 SIH: its EKF's velocity 0.25 m/s rms off SITL's truth, correlated over
    # 2.5 s (identify), where its position's rate was 0.10 m/s off; flying on the velocity
    # alone, the dead-reckoned search drifted 2-5 m from the pad in 30 s (ACQUIRE timeouts)
    def bias(t):  # a slow error of 0.3-0.4 m/s
        return 0.3 + 0.1 * math.sin(0.5 * t), -0.25

    _, _, raw = _aided_flight(0.0, bias)
    got, true, aided = _aided_flight(1.0, bias)
    assert raw > 10.0  # the velocity's own integral (30 s of 0.4 m/s)
    # the position's: no drift, only the filter's lag, tau x the error (0.5 m/s here)
    assert aided < 0.55
    late = [math.hypot(g[0] - w[0], g[1] - w[1]) for g, w in zip(got[300:], true[300:])]
    assert max(late) < 0.2  # the slow error taken out (the fast turn at 15 s: the filter's lag)
    # a consistent EKF (ArduCopter SITL: position and velocity agree) is left as it is
    got, true, err = _aided_flight(1.0, lambda t: (0.0, 0.0))
    assert max(math.hypot(g[0] - w[0], g[1] - w[1]) for g, w in zip(got, true)) < 0.04
    # an EKF reset (a 5 m step of the position) is no rate: no spike in the velocity
    got, true, _ = _aided_flight(1.0, lambda t: (0.0, 0.0), step_at=7.0)
    assert max(math.hypot(g[0] - w[0], g[1] - w[1]) for g, w in zip(got, true)) < 0.04


def test_the_velocity_aid_refuses_a_bad_time_constant():
    with pytest.raises(ValueError, match="velocity_tau"):
        Telemetry(velocity_tau=float("nan"))
    with pytest.raises(ValueError, match="velocity_tau"):
        Telemetry(velocity_tau=-1.0)
