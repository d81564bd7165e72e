"""An emulated PX4 or ArduPilot multicopter over the simulated world (no sockets here:
:mod:`.emulator` puts it behind MAVLink).

The world is :class:`~mpc_landing.world.world.SimWorld` (the truth plant, the robot carrying the
heliport, contact, the centering mechanics), the vehicle resting on the floor until it takes
off.  What the autopilot does, from the MAVLink definitions and the autopilots' docs
(``docs/mavlink.md``):

* modes: idle on the ground, take-off (to the commanded altitude, then hold), hold (position,
  altitude and heading; the heading set by PX4's ``MAV_CMD_DO_REPOSITION`` or ArduPilot's
  ``MAV_CMD_CONDITION_YAW``), land (straight down; with a ``LANDING_TARGET`` in the last 2 s
  and precision landing enabled, over the target: it closes on the target, with the target's
  velocity fed forward when the moving-target option is set, and sinks within PX4's
  ``PLD_HACC_RAD`` / ArduPilot's ``PLND_XY_DIST_MAX`` of it (ArduPilot's 0: always), and
  offboard (PX4 OFFBOARD, ArduPilot
  GUIDED_NOGPS): ``SET_ATTITUDE_TARGET`` flown;
* arming (``MAV_CMD_COMPONENT_ARM_DISARM``) on the ground; disarm on the ground, or forced in
  the air (ArduPilot's 21196: the motors stop); ``MAV_CMD_DO_FLIGHTTERMINATION`` stops them;
  after landing the vehicle disarms itself (PX4 ``COM_DISARM_LAND``, 2 s; ArduPilot 2 s);
* the switch to offboard is refused without a setpoint stream (one in the last 0.5 s);
* failsafes, with the autopilots' own parameters: setpoints older than the setpoint timeout
  (PX4 ``COM_OF_LOSS_T``, ArduPilot ``GUID_TIMEOUT``) -> hold (PX4 ``COM_OBL_RC_ACT`` = 4 lands
  instead); no heartbeat from the companion for the link timeout (PX4 ``COM_DL_LOSS_T`` with
  ``NAV_DLL_ACT``, ArduPilot ``FS_GCS_TIMEOUT`` with ``FS_GCS_ENABLE``) -> land when enabled;
* a drill's fault, ``land_climb`` (m/s): the next land request climbs at that rate until another
  mode is asked for, as PX4 1.17 SIH's AUTO.LAND did when asked for at the impact of a
  touchdown (its land detector had not yet fired: a request up to 1 s after a touchdown is
  taken in the air); and ``takeoff_hops`` (a count): the next take-offs rise to
  ``HOP_HEIGHT``, land and disarm, as PX4 1.17 SIH did once on a loaded CI machine
  ("Landing detected", "Disarmed by landing" with the take-off acknowledged), and
  ``arming_refusals`` (a count): the next arming requests are denied, as PX4 denies them
  while its pre-arm checks fail (it printed "Preflight Fail: No valid data from Baro 0" then);
* the attitude target's tilt clamped to the tilt parameter (PX4 ``MPC_TILTMAX_AIR`` deg,
  ArduPilot ``ANGLE_MAX`` cdeg); no climb above the altitude limit.

The inner loops are the truth plant's (the AR.Drone's identified tilt and yaw-rate models).
ArduPilot reads the thrust as a climb rate (4.6's default, ``GUID_OPTIONS`` bit 3 clear: 0.5
holds, 1 climbs at ``WPNAV_SPEED_UP``, 0 sinks at ``WPNAV_SPEED_DN``).  Otherwise thrust
drives the vertical speed as ``dvz/dt = g (T cos(roll) cos(pitch) / T_hover - 1)``
(``T_hover``: PX4 ``MPC_THR_HOVER``, ArduPilot ``MOT_THST_HOVER``), realised through the
plant's first-order vertical model by the speed command that gives that acceleration (so
the acceleration saturates where that command reaches the plant's 2 m/s limit).  The
autopilot's own modes fly with the plant's speed inputs (a velocity loop with
feed-forward, a position loop on the true position: the autopilot's estimate is taken as exact).
"""

from __future__ import annotations

import math
from dataclasses import replace

from ... import units
from ...units import STANDARD_GRAVITY
from ...model import vertical_model
from ..scenario import Scenario
from ..world import SimWorld
from ...messages import Command, ControlState
from ...protocols.mavlink_flavours import (
    ALIASES, ARDUPILOT, FLAVOURS, GUID_OPTIONS_THRUST, IGNORE_ATTITUDE, IGNORE_THRUST,
    IGNORE_YAW_RATE, LANDED_IN_AIR, LANDED_LANDING, LANDED_ON_GROUND, LANDED_TAKEOFF,
    MAV_FRAME_BODY_FRD, MAV_FRAME_BODY_NED, MAV_FRAME_LOCAL_NED, MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED, PX4,
    px4_mode)
from ...protocols.mavlink import LANDED_STATES, param_int

TAKEOFF_VZ = 1.0  # m/s
HOLD_VELOCITY_GAIN = 0.25  # rad of tilt per m/s of velocity error
HOLD_VELOCITY_FEEDFORWARD = 1.0 / 17.1  # rad per m/s: the plant's steady tilt for a speed
# (its DC gain, 17.1 m/s per rad of tilt, measured by holding a tilt in the truth plant)
HOLD_POSITION_GAIN = 0.8  # 1/s: velocity per m of position error
ALTITUDE_GAIN = 1.5  # 1/s
YAW_GAIN = 2.0  # 1/s: yaw rate per rad of heading error (attitude targets without a rate)
PRECLAND_SPEED = 1.0  # m/s, the largest closing speed on the target
PRECLAND_GAIN = 0.5  # 1/s: closing speed per m from the target
TARGET_VELOCITY_TAU = 0.5  # s, the smoothing of a moving target's velocity
STREAM_WINDOW = 0.5  # s: a setpoint this recent lets offboard start
DISARM_AFTER_LANDING = 2.0  # s
HOP_HEIGHT = 0.3  # m, a hopping take-off's top (the ``takeoff_hops`` fault)
PLANT_LIMITS = {"tilt_max": 0.52, "vz_max": 2.0, "yaw_rate_max": 3.5}

class Target:
    """A ``LANDING_TARGET`` as the autopilot took it: the pad's world (ENU) position and its
    velocity (smoothed differences)."""

    __slots__ = ("t", "x", "y", "vx", "vy")

    def __init__(self, t: float, x: float, y: float, before: "Target | None" = None):
        self.t, self.x, self.y = t, x, y
        self.vx = self.vy = 0.0
        if before is None or t - before.t >= 1.0:
            return  # (a first target, or one after a gap: no velocity yet)
        if t - before.t <= 1e-3:  # two in one step: the velocity so far, from the earlier one
            self.t, self.x, self.y, self.vx, self.vy = (before.t, before.x, before.y,
                                                        before.vx, before.vy)
            return
        a = math.exp(-(t - before.t) / TARGET_VELOCITY_TAU)
        self.vx = a * before.vx + (1 - a) * (x - before.x) / (t - before.t)
        self.vy = a * before.vy + (1 - a) * (y - before.y) / (t - before.t)

# Parameters whose value the world divides by or scales with: a PARAM_SET outside the range the
# autopilot documents keeps the old value (PX4 MPC_THR_HOVER 0.1-0.8; ArduPilot MOT_THST_HOVER
# 0.125-0.6875), as a real one would not fly on 0 either.
# SET_POSITION_TARGET_LOCAL_NED: its type mask's "ignore" bits, and the frames it flies
POSITION_TARGET_IGNORE_POSITION, POSITION_TARGET_IGNORE_VELOCITY = 1 | 2 | 4, 8 | 16 | 32
POSITION_TARGET_IGNORE_YAW, POSITION_TARGET_IGNORE_YAW_RATE = 1024, 2048
PARAM_RANGES = {"MPC_THR_HOVER": (0.1, 0.8), "MOT_THST_HOVER": (0.125, 0.6875)}


class EmulatedAutopilot:
    """One vehicle in one scenario.  Feed it messages (:meth:`handle`) with their arrival
    times and :meth:`step` it every ``dt``; read its state for telemetry."""

    def __init__(self, scenario: Scenario, seed: int = 0, flavour: str = "px4",
                 heliport=None, mechanics: str = "physics"):
        from ...heliport.link import ModelHeliport

        if flavour not in FLAVOURS:
            raise ValueError(f"autopilot: px4 or ardupilot, got {flavour!r}")
        self.flavour = f = FLAVOURS[flavour]
        x, y, _ = scenario.start
        self.scenario = sc = replace(scenario, start=(x, y, 0.0))  # on the floor
        self.heliport = heliport if heliport is not None else ModelHeliport()
        self.world = SimWorld(sc, seed, self.heliport, mechanics, floor=True,
                              limits=PLANT_LIMITS)
        self.dt = self.world.dt
        self.t = 0.0
        self.params = dict(f.params)
        self.armed = False
        self.terminated = False
        self.mode = "manual"
        self.landed_state = LANDED_ON_GROUND
        self.precision = False  # the land command asked for precision landing (PX4)
        self._setpoint = None  # (t, type_mask, roll, pitch, yaw, yaw_rate, thrust)
        self._velocity_setpoint = None  # (world velocity (e, n), up, yaw or None, rate or None)
        self._position_setpoint = None  # PX4 OFFBOARD: ((e, n, up) held, heading or None)
        self._setpoint_count = 0
        self._target: Target | None = None
        # (t, target - truth x, y, the vehicle's true horizontal distance from the pad), m
        self.targets: list[tuple[float, float, float, float]] = []
        self._heartbeat_t = None  # the companion's last heartbeat
        self._takeoff_altitude = 1.0
        self._yaw_target: float | None = None  # rad, ENU: the heading the own modes hold
        self._hold = None  # (x, y, z) held
        self._landed_t = None
        # the plant's speed command whose first-order response moves vz by dt x (accel)
        self._accel_to_speed = self.dt / (1.0 - float(vertical_model(self.dt).F[0, 0]))
        self.battery_offset = 0.0
        self.failsafes: list[tuple[float, str]] = []
        self.last_command = Command()
        self.land_climb = 0.0  # m/s, a drill's fault: the next land request climbs
        self._climb = 0.0  # m/s, the land mode's climb (the fault, taken)
        self.takeoff_hops = 0  # a fault: this many take-offs hop, land and disarm
        self._hop = False  # the present take-off hops
        self.arming_refusals = 0  # a fault: this many arming requests are denied

    # --- what the telemetry reads -------------------------------------------------------
    @property
    def custom_mode(self) -> int:
        f = self.flavour
        return f.modes.get(ALIASES.get(f.name, {}).get(self.mode, self.mode), 0)

    @property
    def battery(self) -> float:
        return max(0.0, self.world.navdata().battery - self.battery_offset)

    @property
    def airborne(self) -> bool:
        return self.landed_state in (LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING)

    # --- messages in ----------------------------------------------------------------------
    def command(self, cmd: int, p: tuple, t: float) -> int:
        """A ``COMMAND_LONG`` (or ``COMMAND_INT``) with params ``p[0..6]``; returns the
        MAV_RESULT."""
        if cmd == 400:  # MAV_CMD_COMPONENT_ARM_DISARM
            if p[0] >= 0.5:
                if self.armed:
                    return MAV_RESULT_ACCEPTED
                if self.airborne or self.terminated:
                    return MAV_RESULT_DENIED
                if self.arming_refusals > 0:  # (the fault: its pre-arm checks failing)
                    self.arming_refusals -= 1
                    return MAV_RESULT_DENIED
                self.armed = True
                return MAV_RESULT_ACCEPTED
            if self.airborne and param_int(p[1], 0) != 21196:
                return MAV_RESULT_DENIED  # (a disarm in the air must be forced)
            self._disarm(t, "disarmed in the air" if self.airborne else None)
            return MAV_RESULT_ACCEPTED
        if cmd == 22:  # MAV_CMD_NAV_TAKEOFF
            if not self.armed or self.terminated:
                return MAV_RESULT_DENIED
            if self.flavour is ARDUPILOT and self.mode != "guided":
                return MAV_RESULT_DENIED  # (ArduPilot takes off in GUIDED)
            alt = p[6]  # (PX4: NaN or below 0.2 m takes MIS_TAKEOFF_ALT)
            self._takeoff_altitude = alt if math.isfinite(alt) and alt > 0.2 else \
                self.params.get("MIS_TAKEOFF_ALT", 1.0)
            self.mode = "takeoff"
            self._hop, self.takeoff_hops = self.takeoff_hops > 0, max(0, self.takeoff_hops - 1)
            if not self.airborne:
                self.world.lift_off()
                self.landed_state = LANDED_TAKEOFF
            return MAV_RESULT_ACCEPTED
        if cmd == 21:  # MAV_CMD_NAV_LAND
            if not self.airborne and not self._climbs_from_touchdown(t):
                return MAV_RESULT_DENIED
            self.precision = param_int(p[1], 0) in (1, 2)  # PX4: opportunistic / required
            self._land()
            return MAV_RESULT_ACCEPTED
        if cmd == 176:  # MAV_CMD_DO_SET_MODE
            return self._set_mode(p, t)
        if cmd == 185:  # MAV_CMD_DO_FLIGHTTERMINATION
            if p[0] >= 0.5:
                self.terminated = True
                self._disarm(t, "flight termination")
            return MAV_RESULT_ACCEPTED
        if cmd == 192 and self.flavour is PX4 and self.airborne:  # MAV_CMD_DO_REPOSITION
            if math.isfinite(p[3]):  # (the position params: NaN, hold where it is)
                self._yaw_target = units.yaw_ned_to_enu(math.radians(p[3]))
            self.mode, self.landed_state = "hold", LANDED_IN_AIR
            return MAV_RESULT_ACCEPTED
        if cmd == 115 and self.flavour is ARDUPILOT and self.airborne and \
                self.mode in ("guided", "takeoff"):  # MAV_CMD_CONDITION_YAW (GUIDED only)
            if not math.isfinite(p[0]):
                return MAV_RESULT_DENIED  # (no angle to turn to)
            if param_int(p[3], 0) == 1:  # relative, clockwise for direction 1
                sign = -1.0 if param_int(p[2], 0) != -1 else 1.0
                self._yaw_target = units.wrap_angle(self.world.state.yaw
                                                    + sign * math.radians(p[0]))
            else:
                self._yaw_target = units.yaw_ned_to_enu(math.radians(p[0]))
            return MAV_RESULT_ACCEPTED
        return MAV_RESULT_UNSUPPORTED  # (the emulator answers the message requests itself)

    def _set_mode(self, p: tuple, t: float) -> int:
        f = self.flavour
        if f is PX4:
            value = px4_mode(param_int(p[1], 0), param_int(p[2], 0))
        else:
            value = param_int(p[1], -1)
        mode = next((m for m, v in f.modes.items() if v == value), None)
        if mode is None:
            return MAV_RESULT_UNSUPPORTED
        if mode == "offboard":
            if self._setpoint is None or t - self._setpoint[0] > STREAM_WINDOW:
                return MAV_RESULT_DENIED  # offboard needs the setpoint stream first
            if not self.airborne:
                return MAV_RESULT_DENIED
        if mode in ("land", "precland"):
            if not self.airborne and not self._climbs_from_touchdown(t):
                return MAV_RESULT_DENIED
            self.precision = mode == "precland" or self._precland_enabled()
            self._land()
            return MAV_RESULT_ACCEPTED
        self.mode = mode
        self._hold = None
        self._climb = 0.0
        if self.airborne and self.landed_state == LANDED_LANDING:
            self.landed_state = LANDED_IN_AIR  # (a landing left for another mode)
        if mode == "offboard":
            self._yaw_target = None
        return MAV_RESULT_ACCEPTED

    def _precland_enabled(self) -> bool:
        name = self.flavour.precland
        return bool(name) and self.params.get(name, 0.0) != 0.0

    def _climbs_from_touchdown(self, t: float) -> bool:
        """The ``land_climb`` fault on a land request within 1 s of a touchdown: the vehicle
        takes it in the air, and leaves the pad."""
        if self.land_climb <= 0.0 or not self.armed or self._landed_t is None or \
                t - self._landed_t > 1.0:
            return False
        self.world.lift_off()
        return True

    def _land(self) -> None:
        self._climb, self.land_climb = self.land_climb, 0.0
        if self.flavour is ARDUPILOT:
            self.precision = self.precision or self._precland_enabled()
        self.mode = "precland" if self.precision and self.flavour is PX4 else "land"
        self.landed_state = LANDED_LANDING
        self._hold = None

    def _disarm(self, t: float, why: str | None) -> None:
        self.armed = False
        if why is not None:
            self.failsafes.append((t, why))
        if not self.airborne:
            self.mode = "manual"

    def param_set(self, name: str, value: float) -> float | None:
        """A ``PARAM_SET``: the value kept, or None for an unknown name (no reply)."""
        if name not in self.params:
            return None
        lo, hi = PARAM_RANGES.get(name, (-math.inf, math.inf))
        if math.isfinite(value) and lo <= value <= hi:  # (else the value kept is echoed)
            self.params[name] = float(value)
        return self.params[name]

    def attitude_target(self, t: float, type_mask: int, q, body_yaw_rate: float,
                        thrust: float) -> None:
        """A ``SET_ATTITUDE_TARGET`` (MAVLink frames: FRD in NED).  ArduPilot drops one that
        ignores some body rates but not all (4.6, ``handle_message_set_attitude_target``)."""
        values = (*q, body_yaw_rate, thrust)
        if not all(math.isfinite(v) for v in values):
            return
        if self.flavour is ARDUPILOT and int(type_mask) & 7 not in (0, 7):
            return
        roll, pitch, yaw = units.euler_frd_from_quaternion(q) if any(q) else (0.0, 0.0, 0.0)
        self._setpoint = (t, int(type_mask), roll, pitch, yaw, body_yaw_rate,
                          min(max(thrust, 0.0), 1.0))
        self._velocity_setpoint = self._position_setpoint = None
        self._setpoint_count += 1

    def position_target(self, t: float, frame: int, type_mask: int, velocity_ned,
                        yaw: float, yaw_rate: float, position_ned=None) -> None:
        """A ``SET_POSITION_TARGET_LOCAL_NED`` with a velocity (MAVSDK's own offboard:
        ``set_velocity_ned``, ``set_velocity_body``), flown by the autopilot's velocity loop;
        in ArduPilot's GUIDED a position alone (local NED, the velocity ignored), held as the
        hold point; in PX4's OFFBOARD a position alone flown by its position loop (a stream,
        as an attitude target is).  Other combinations are not flown: such a setpoint is
        ignored."""
        position_only = (frame == MAV_FRAME_LOCAL_NED and position_ned is not None
                         and all(map(math.isfinite, position_ned))
                         and type_mask & POSITION_TARGET_IGNORE_VELOCITY
                         == POSITION_TARGET_IGNORE_VELOCITY
                         and not type_mask & POSITION_TARGET_IGNORE_POSITION)
        if position_only and self.flavour is ARDUPILOT and self.mode == "guided":
            n, e, d = position_ned
            self._hold = (e, n, -d)
            return
        if position_only and self.flavour is PX4:
            # PX4's OFFBOARD flies a position alone with its position loop (seen on PX4 1.17
            # SITL: the lander's target-mode goto), the heading with it unless ignored
            n, e, d = position_ned
            heading = None if type_mask & POSITION_TARGET_IGNORE_YAW or not math.isfinite(yaw) \
                else units.yaw_ned_to_enu(yaw)
            self._setpoint = (t, int(type_mask), 0.0, 0.0, 0.0, 0.0, 0.0)  # (the stream)
            self._velocity_setpoint = None
            self._position_setpoint = ((e, n, -d), heading)
            self._setpoint_count += 1
            return
        if type_mask & POSITION_TARGET_IGNORE_VELOCITY or \
                (type_mask & POSITION_TARGET_IGNORE_POSITION) != POSITION_TARGET_IGNORE_POSITION:
            return
        if not all(math.isfinite(v) for v in velocity_ned):
            return
        n, e, d = velocity_ned
        if frame == MAV_FRAME_BODY_NED:  # (x forward, y right, z down, turned by the yaw)
            ve, vn = units.body_to_world(self.world.state.yaw, n, -e)
        elif frame == MAV_FRAME_LOCAL_NED:
            ve, vn = e, n
        else:
            return
        heading = None if type_mask & POSITION_TARGET_IGNORE_YAW or not math.isfinite(yaw) \
            else units.yaw_ned_to_enu(yaw)
        rate = None if type_mask & POSITION_TARGET_IGNORE_YAW_RATE or \
            not math.isfinite(yaw_rate) else -yaw_rate
        self._setpoint = (t, int(type_mask), 0.0, 0.0, 0.0, 0.0, 0.0)  # (its time: the stream)
        self._position_setpoint = None
        self._velocity_setpoint = ((ve, vn), -d, heading, rate)
        self._setpoint_count += 1

    def landing_target(self, t: float, frame: int, x: float, y: float, z: float,
                       position_valid: bool) -> None:
        """A ``LANDING_TARGET`` in position form: local NED (PX4) or body FRD (ArduPilot)."""
        if not position_valid or not all(math.isfinite(v) for v in (x, y, z)):
            return
        s = self.world.state
        if frame == MAV_FRAME_LOCAL_NED:
            e, n, _ = units.ned_to_enu(x, y, z)
        elif frame == MAV_FRAME_BODY_FRD:
            roll, pitch, yaw = units.euler_flu_to_frd(s.roll, s.pitch, s.yaw)
            dn, de, _ = units.frd_to_ned((x, y, z), roll, pitch, yaw)
            e, n = s.position[0] + de, s.position[1] + dn
        else:
            return
        self._target = Target(t, e, n, self._target)
        pad = self.world.pad.position
        self.targets.append((t, e - pad[0], n - pad[1],
                             math.hypot(s.position[0] - pad[0], s.position[1] - pad[1])))

    def heartbeat(self, t: float) -> None:
        self._heartbeat_t = t

    # --- time -----------------------------------------------------------------------------
    def step(self) -> None:
        """One plant step: the failsafes, the mode's controller, then the world."""
        t, w = self.t, self.world
        self._failsafes(t)
        if self.landed_state == LANDED_TAKEOFF and self.mode != "takeoff":
            self.landed_state = LANDED_IN_AIR  # (the take-off left for another mode)
        if self.armed and not self.terminated and self.airborne:
            cmd = self._control(t)
        else:
            cmd = Command(0.0, 0.0, -PLANT_LIMITS["vz_max"], 0.0) if self.airborne \
                else Command()  # (motors off in the air: it falls at the plant's limit)
        self.last_command = cmd
        if self.airborne:
            w.send(cmd)
            if w.on_pad or w.on_floor:
                self.landed_state = LANDED_ON_GROUND
                self._landed_t = t
                self.mode = "manual" if not self.armed else self.mode
        else:
            w.send(Command())  # (resting: the world's clock and the robot go on)
            if self.armed and self._landed_t is not None and \
                    t - self._landed_t > self.params.get("COM_DISARM_LAND",
                                                         DISARM_AFTER_LANDING):
                self._disarm(t, None)
                self.mode = "manual"
        self.t = t + self.dt

    def _failsafes(self, t: float) -> None:
        if not self.airborne or not self.armed:
            return
        f, p = self.flavour, self.params
        if self.mode == "offboard":
            sp = self._setpoint
            if sp is None or t - sp[0] > p[f.setpoint_timeout]:
                if f is PX4 and round(p["COM_OBL_RC_ACT"]) == 4:
                    self._fail(t, "setpoints lost: land")
                    self._land()
                else:
                    self._fail(t, "setpoints lost: hold")
                    self.mode, self._hold = "hold", None
        hb = self._heartbeat_t
        lands = round(p[f.link_action]) == round(f.link_lands)
        if lands and hb is not None and t - hb > p[f.link_timeout] and \
                self.mode not in ("land", "precland"):
            self._fail(t, "companion link lost: land")
            self._land()

    def _fail(self, t: float, why: str) -> None:
        self.failsafes.append((t, why))

    def _control(self, t: float) -> Command:
        w, nav = self.world, self.world.navdata()
        s = w.state
        if self.mode == "offboard":
            return self._offboard(s)
        if self.mode == "takeoff":
            alt = HOP_HEIGHT if self._hop else self._takeoff_altitude
            vz = min(TAKEOFF_VZ, ALTITUDE_GAIN * (alt - nav.altitude))
            if nav.altitude >= alt - 0.05 and self._hop:  # (the fault: down again)
                self._hop = False
                self._land()
            elif nav.altitude >= alt - 0.05:
                self.landed_state = LANDED_IN_AIR
                if self.flavour is PX4:
                    self.mode = "hold"
                    self._hold = None
            return self._velocity(s, self._hold_xy(s), vz)
        if self.mode in ("land", "precland"):
            if self._climb > 0.0:  # (the drill's fault)
                return self._velocity(s, self._hold_xy(s), self._climb)
            speed = self.params["MPC_LAND_SPEED"] if self.flavour is PX4 else \
                self.params["LAND_SPEED"] / 100.0
            tgt = self._target
            if self.precision and tgt is not None and t - tgt.t < 2.0:
                ahead = t - tgt.t
                moving = int(round(self.params[self.flavour.moving])) & self.flavour.moving_bit
                vt = (tgt.vx, tgt.vy) if moving else (0.0, 0.0)
                dx = tgt.x + vt[0] * ahead - s.position[0]
                dy = tgt.y + vt[1] * ahead - s.position[1]
                v = (PRECLAND_GAIN * dx, PRECLAND_GAIN * dy)
                n = math.hypot(*v)
                if n > PRECLAND_SPEED:
                    v = (v[0] * PRECLAND_SPEED / n, v[1] * PRECLAND_SPEED / n)
                self._hold = None
                radius = self.params["PLD_HACC_RAD"] if self.flavour is PX4 else \
                    self.params["PLND_XY_DIST_MAX"] or math.inf  # (ArduPilot: 0 = always)
                near = math.hypot(dx, dy) < radius
                return self._velocity(s, (v[0] + vt[0], v[1] + vt[1]),
                                      -speed if near else 0.0)
            return self._velocity(s, self._hold_xy(s), -speed)
        # hold (and ArduPilot's GUIDED after its take-off)
        if self._hold is None:
            self._hold = (s.position[0], s.position[1], nav.altitude)
        return self._velocity(s, self._hold_xy(s),
                              ALTITUDE_GAIN * (self._hold[2] - nav.altitude))

    def _hold_xy(self, s) -> tuple[float, float]:
        """The world velocity that holds the position where the hold began."""
        if self._hold is None:
            self._hold = (s.position[0], s.position[1], s.position[2])
        hx, hy, _ = self._hold
        return (HOLD_POSITION_GAIN * (hx - s.position[0]),
                HOLD_POSITION_GAIN * (hy - s.position[1]))

    def _velocity(self, s, v_world, vz: float) -> Command:
        """The autopilot's velocity loop (body frame: the steady tilt of the wanted velocity
        plus a proportional term) with a vertical speed."""
        lim = self._tilt_limit()
        tx, ty = units.world_to_body(s.yaw, *v_world)
        vx, vy = s.velocity_body
        ff = HOLD_VELOCITY_FEEDFORWARD
        pitch = max(-lim, min(lim, ff * tx + HOLD_VELOCITY_GAIN * (tx - vx)))
        roll = max(-lim, min(lim, -(ff * ty + HOLD_VELOCITY_GAIN * (ty - vy))))
        rate = 0.0
        if self._yaw_target is not None:
            f = self.flavour
            rmax = math.radians(self.params[f.yaw_rate] / (100.0 if f is ARDUPILOT else 1.0))
            rate = max(-rmax, min(rmax, YAW_GAIN * units.wrap_angle(self._yaw_target - s.yaw)))
        return Command(pitch, roll, self._vz_limit(s, vz), rate)

    def _tilt_limit(self) -> float:
        f = self.flavour
        return min(self.params[f.tilt] / f.tilt_scale, PLANT_LIMITS["tilt_max"])

    def _vz_limit(self, s, vz: float) -> float:
        ceiling = math.inf if self.flavour is PX4 else \
            self.params["FENCE_ALT_MAX"]
        if s.position[2] >= ceiling and vz > 0:
            return 0.0
        return vz

    def _offboard(self, s) -> Command:
        if self._position_setpoint is not None:  # (PX4: its position loop)
            (px, py, pz), heading = self._position_setpoint
            if heading is not None:
                self._yaw_target = heading
            nav = self.world.navdata()
            return self._velocity(s, (HOLD_POSITION_GAIN * (px - s.position[0]),
                                      HOLD_POSITION_GAIN * (py - s.position[1])),
                                  ALTITUDE_GAIN * (pz - nav.altitude))
        if self._velocity_setpoint is not None:
            v_world, vz, heading, rate = self._velocity_setpoint
            if heading is not None:
                self._yaw_target = heading
            cmd = self._velocity(s, v_world, vz)
            return cmd if rate is None or heading is not None else cmd._replace(yaw_rate=rate)
        _, mask, roll_frd, pitch_frd, yaw_ned, yaw_rate_frd, thrust = self._setpoint
        lim = self._tilt_limit()
        if mask & IGNORE_ATTITUDE:
            roll_frd = pitch_frd = 0.0
        roll, pitch, yaw = units.euler_frd_to_flu(roll_frd, pitch_frd, yaw_ned)
        if mask & IGNORE_YAW_RATE:
            rate = YAW_GAIN * units.wrap_angle(yaw - s.yaw)
        else:
            rate = -yaw_rate_frd  # (FRD: clockwise > 0)
        climb_rate = self.flavour is ARDUPILOT and \
            not int(self.params["GUID_OPTIONS"]) & GUID_OPTIONS_THRUST
        if climb_rate and not mask & IGNORE_THRUST:
            # ArduPilot's default reading: the thrust field is a climb rate, 0.5 holding
            # (WPNAV_SPEED_UP at 1, WPNAV_SPEED_DN at 0), which its altitude loop flies
            up, down = self.params["WPNAV_SPEED_UP"] / 100.0, self.params["WPNAV_SPEED_DN"] / 100.0
            vz = (thrust - 0.5) * 2.0 * (up if thrust > 0.5 else down)
            return Command(max(-lim, min(lim, pitch)), max(-lim, min(lim, roll)),
                           self._vz_limit(s, vz), rate)
        hover = self.params[self.flavour.hover_thrust]
        if mask & IGNORE_THRUST:
            thrust = hover / max(math.cos(s.roll) * math.cos(s.pitch), 0.5)
        accel = STANDARD_GRAVITY * (thrust * math.cos(s.roll) * math.cos(s.pitch) / hover - 1.0)
        vz = self._vz_limit(s, s.vz + self._accel_to_speed * accel)
        return Command(max(-lim, min(lim, pitch)), max(-lim, min(lim, roll)), vz, rate)

    # --- state for the telemetry ------------------------------------------------------------
    @property
    def control_state(self) -> ControlState:
        return LANDED_STATES[self.landed_state]
