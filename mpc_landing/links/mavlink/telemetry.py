"""A MAVLink vehicle's telemetry as navdata in SI/REP-103 (``units.py``: FRD/NED -> FLU/ENU).

:class:`Telemetry` takes the decoded messages of the vehicle's system and keeps the latest
:class:`~mpc_landing.messages.Navdata`, made on each ``ATTITUDE`` from it and the latest
``LOCAL_POSITION_NED`` (velocity, its slow error taken out by the same message's position:
:class:`PositionAidedVelocity`), ``DISTANCE_SENSOR`` (height, when one in the sensor's own
range came within 0.5 s; else the local position's, shifted by its offset from the last such
reading: PX4 SIH's EKF put the pad 0.54 m below the vehicle on it), ``EXTENDED_SYS_STATE`` (landed state), ``SYS_STATUS`` (battery) and the
accelerometer (PX4's ``HIGHRES_IMU`` or ArduPilot's ``SCALED_IMU``, when one came within
0.5 s).  A message with a non-finite float is no measurement: it is dropped and counted
(:attr:`Telemetry.bad`), and so is a local position beyond 10 km and a navdata sample out of
a multicopter's bounds (:data:`~mpc_landing.links.gates.MULTICOPTER`).
"""

from __future__ import annotations

import math
from collections import deque

from ...units import MS2_PER_MG, euler_frd_to_flu, frd_to_flu, ned_to_enu, world_to_body
from ...messages import ControlState, Navdata
from ...protocols.mavlink import LANDED_STATES
from ..gates import LOCAL_POSITION_MAX, MULTICOPTER

# the float fields read from each telemetry message (a message with a non-finite one is dropped)
_FLOAT_FIELDS = {"ATTITUDE": ("roll", "pitch", "yaw", "yawspeed"),
                 "LOCAL_POSITION_NED": ("x", "y", "z", "vx", "vy", "vz"),
                 "HIGHRES_IMU": ("xacc", "yacc")}
KINDS = frozenset({*_FLOAT_FIELDS, "SCALED_IMU", "DISTANCE_SENSOR", "EXTENDED_SYS_STATE",
                   "SYS_STATUS"})
FRESH = 0.5  # s: a height or accelerometer reading this recent goes into the navdata
VELOCITY_TAU = 1.0  # s: the local position's rate corrects the velocity's error slower than this
POSITION_GAP = 0.5  # s: local positions farther apart than this are no rate
POSITION_STEP = 3.0  # m/s: a rate this far off the velocity is a reset of the position


class PositionAidedVelocity:
    """The EKF's horizontal velocity, its error slower than ``tau`` taken out by the rate of
    the EKF's own (GNSS-aided) position: a complementary filter, ``v + LP_tau(dp/dt - v)``.
    Its integral follows the local position (drift bounded by the position's error) where
    the velocity's own integral drifts: PX4 1.17 SIH's velocity was 0.26-0.31 m/s rms off
    SITL's truth (east), the filter's with ``tau`` 1 s 0.20-0.21, 0.2 s 0.14-0.15, 0.1 s
    0.13 (three offboard landings' local positions; `benchmarks/sitl_truth_gap.py
    --velocity-tau`).  1 s, not less: the controllers fly on this velocity too, and with
    0.2 s the position's faster noise moved the MPC's touchdowns on PX4 SITL from a median
    of 29 mm (14/20 landed) to 96 mm (9/11).  ``tau`` 0: the velocity as it comes.  Times:
    the autopilot's (``time_boot_ms``)."""

    def __init__(self, tau: float = VELOCITY_TAU):
        if not tau >= 0.0:
            raise ValueError(f"velocity_tau: a time constant >= 0 s, got {tau!r}")
        self.tau = tau
        self.correction = (0.0, 0.0)  # m/s, north, east
        self._last: tuple[float, float, float] | None = None  # (s, north m, east m)

    def __call__(self, t: float, north: float, east: float, vn: float, ve: float):
        """One local position and velocity at autopilot time ``t`` -> (vn, ve) aided."""
        if self.tau <= 0.0:
            return vn, ve
        last, self._last = self._last, (t, north, east)
        if last is not None and 0.0 < t - last[0] <= POSITION_GAP:
            dt = t - last[0]
            dn, de = (north - last[1]) / dt - vn, (east - last[2]) / dt - ve
            if math.hypot(dn, de) <= POSITION_STEP:  # (else a reset: no rate)
                a = min(1.0, dt / self.tau)
                cn, ce = self.correction
                self.correction = (cn + a * (dn - cn), ce + a * (de - ce))
        cn, ce = self.correction
        return vn + cn, ve + ce


class Telemetry:
    """The latest navdata from a vehicle's telemetry messages (times: the link's clock);
    ``velocity_tau``: :class:`PositionAidedVelocity`'s time constant (0: the EKF's velocity)."""

    def __init__(self, velocity_tau: float = VELOCITY_TAU):
        self.nav: Navdata | None = None  # the latest sample, None before an ATTITUDE
        self.t = -math.inf  # s, when the latest ATTITUDE came
        self.times: deque[float] = deque(maxlen=600)  # s, the ATTITUDE arrivals
        self.position_ned: tuple[float, float, float] | None = None  # m, local
        self.velocity_ned: tuple[float, float, float] | None = None  # m/s, local
        self.bad = 0  # messages dropped for a non-finite value
        self._att = None  # (roll, pitch, yaw, yaw rate), FRD
        self._dist: tuple[float, float] | None = None  # (arrival, m)
        self._dist_offset = 0.0  # m, the last in-range reading - the local position's height
        self._accel: tuple[float, float, float] | None = None  # (arrival, m/s^2 x, y FLU)
        self._landed_state = 0
        self._battery = 1.0
        self._aided = PositionAidedVelocity(velocity_tau)

    def take(self, msg, t: float) -> None:
        """Fuse one message of a kind in :data:`KINDS` that came at ``t`` (s)."""
        kind = msg.get_type()
        fields = _FLOAT_FIELDS.get(kind)
        if fields is not None and not all(math.isfinite(getattr(msg, f)) for f in fields):
            self.bad += 1
            return
        if kind == "ATTITUDE":
            self._att = (msg.roll, msg.pitch, msg.yaw, msg.yawspeed)
            self.t = t
            self.times.append(t)
            self._navdata(t)
        elif kind == "LOCAL_POSITION_NED":
            if not all(abs(v) <= LOCAL_POSITION_MAX for v in (msg.x, msg.y, msg.z)):
                self.bad += 1
                return
            vn, ve = self._aided(msg.time_boot_ms / 1000.0, msg.x, msg.y, msg.vx, msg.vy)
            self.velocity_ned = (vn, ve, msg.vz)
            self.position_ned = (msg.x, msg.y, msg.z)
        elif kind == "HIGHRES_IMU":  # PX4: m/s^2, body FRD
            x, y, _ = frd_to_flu(msg.xacc, msg.yacc, 0.0)
            self._accel = (t, x, y)
        elif kind == "SCALED_IMU":  # ArduPilot: mG, body FRD
            x, y, _ = frd_to_flu(msg.xacc * MS2_PER_MG, msg.yacc * MS2_PER_MG, 0.0)
            self._accel = (t, x, y)
        elif kind == "DISTANCE_SENSOR":
            # a reading outside the sensor's own range is none; within it, 0 cm is a height
            # (PX4 SIH's, min 0 cm, on the ground: its EKF said 1 m as the motors spun up)
            if msg.min_distance <= msg.current_distance <= msg.max_distance:
                self._dist = (t, msg.current_distance / 100.0)
                if self.position_ned is not None:
                    self._dist_offset = self._dist[1] + self.position_ned[2]
        elif kind == "EXTENDED_SYS_STATE":
            self._landed_state = msg.landed_state
        elif kind == "SYS_STATUS":
            if msg.battery_remaining >= 0:
                self._battery = msg.battery_remaining / 100.0

    def _navdata(self, t: float) -> None:
        """A navdata sample from the latest telemetry (on each ATTITUDE)."""
        roll, pitch, yaw = euler_frd_to_flu(*self._att[:3])
        vx = vy = vz = 0.0
        if self.velocity_ned is not None:
            ve, vn, vu = ned_to_enu(*self.velocity_ned)
            vx, vy = world_to_body(yaw, ve, vn)
            vz = vu
        if self._dist is not None and t - self._dist[0] < FRESH:
            altitude = self._dist[1]
        else:
            altitude = -self.position_ned[2] + self._dist_offset \
                if self.position_ned is not None else 0.0
        state = LANDED_STATES.get(self._landed_state, ControlState.DEFAULT)
        a = self._accel
        accel = (a[1], a[2]) if a is not None and t - a[0] < FRESH else None
        nav = Navdata(t, pitch, roll, yaw, (vx, vy), vz, altitude, -self._att[3], state,
                      self._battery, accel)
        if MULTICOPTER.violation(nav) is not None:  # (absurd: never handed to the lander)
            self.bad += 1
            return
        self.nav = nav
