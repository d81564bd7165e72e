"""A PX4 or ArduPilot vehicle over MAVLink: a :class:`~mpc_landing.messages.Vehicle`
with the same interface as the AR.Drone link, so :func:`~mpc_landing.trials.live.run_trial` flies
either (facts: ``docs/mavlink.md``).

Two threads: **receive** decodes (pymavlink) the telemetry into navdata in SI/REP-103
(:mod:`.telemetry`), and the command acknowledgements and parameter values;
**monitor** sends the companion's ``HEARTBEAT`` at 1 Hz, re-sends an unacknowledged command
every 0.25 s (at most 4 times), and keeps the link's own stops: telemetry silent for 250 ms ->
hold (the autopilot's hold mode), for 2 s -> land, and :attr:`fault` says why (also when a
thread ended).

The vehicle is chosen by a stated rule: with ``udpout`` the endpoint itself; with ``udpin``
the source of the first PX4 or ArduPilot heartbeat that arrives there.  From then on only its
datagrams are taken, and a heartbeat from any other host is counted in :attr:`foreign`.  Each
datagram is parsed on its own (whole frames, no carry-over: junk costs that datagram only);
what is dropped is counted in :attr:`rejected` (and the telemetry's gates, :mod:`.telemetry`).

Offboard (:meth:`send`): each command becomes a ``SET_ATTITUDE_TARGET``: the tilt as the
attitude quaternion with the present heading, the yaw rate as the body yaw rate (roll and
pitch rates ignored), and the vertical speed through the thrust model of :mod:`.thrust`,
with the autopilot's own hover thrust (read at set-up, refused outside 0.1-0.9).  A command
that is not finite is not sent: the vehicle holds (counted).  The mode
switch (PX4 OFFBOARD, ArduPilot GUIDED_NOGPS) is asked once a few setpoints have gone out
(both refuse it without a stream).
"""

from __future__ import annotations

import math
import socket
import struct
import threading
import time
from collections import deque

from ...units import (enu_to_ned, euler_flu_to_frd, ned_to_enu, ned_to_frd,
                      quaternion_from_euler_frd, yaw_enu_to_ned)
from ..camera import VideoFixes
from ...messages import Command, ControlState, Limits, Navdata, TargetSetpoint
from ...protocols.mavlink_flavours import GUID_OPTIONS_THRUST
from ...protocols.mavlink import (Encoder, MavlinkError, StreamPruner, mavlink_module,
                                  parse_datagram, parse_endpoint)
from .settings import ARDUPILOT_MODES, PX4_MODES, autopilot_params
from .telemetry import KINDS as TELEMETRY, VELOCITY_TAU, Telemetry
from ..gates import LinkHealth, finite_command
from .thrust import ClimbRateThrust, VerticalSpeedThrust

TELEMETRY_HOLD = 0.25  # s of silent telemetry: hold
TELEMETRY_LAND = 2.0  # s of silent telemetry: land
RETRY_EVERY, RETRIES = 0.25, 4
PARAM_TRIES = 3  # a parameter read or set is sent up to this many times
SETPOINTS_BEFORE_OFFBOARD = 3
HOVER_RANGE = (0.1, 0.9)  # the hover thrust a set-up accepts (a fraction of full)
MAV_AUTOPILOT_PX4, MAV_AUTOPILOT_ARDUPILOTMEGA = 12, 3
MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID = 18, 8
MAV_STATE_EMERGENCY, MAV_STATE_FLIGHT_TERMINATION = 6, 8
MAV_MODE_FLAG_SAFETY_ARMED = 128
# SET_ATTITUDE_TARGET's type_mask: PX4 ignores the roll and pitch rates (bits 0, 1) and flies
# the yaw rate; ArduPilot (4.6) drops a message that ignores some rates but not all, so it gets
# all three (0, 0, the yaw rate: feed-forward about the present heading's quaternion)
ATTITUDE_MASK = {"px4": 1 | 2, "ardupilot": 0}
# the telemetry asked of the autopilot (message id -> Hz; ArduPilot streams LOCAL_POSITION_NED
# only when asked): ATTITUDE, LOCAL_POSITION_NED, EXTENDED_SYS_STATE, SYS_STATUS, the IMU
STREAMS = {30: 50.0, 32: 50.0, 245: 10.0, 1: 2.0}
IMU_STREAM = {"px4": (105, 50.0), "ardupilot": (26, 50.0)}  # HIGHRES_IMU, SCALED_IMU
IMU_KINDS = ("HIGHRES_IMU", "SCALED_IMU")
CLOCKS = ("wall", "autopilot")
POSITION_ONLY = 0x0DF8  # SET_POSITION_TARGET_LOCAL_NED: ignore velocity, acceleration, yaw


class MavlinkVehicle(LinkHealth):
    """The link to one autopilot.  ``endpoint``: ``udpin:HOST:PORT`` (listen there: PX4's
    companion port 14540) or ``udpout:HOST:PORT`` (send there first).  ``camera``: a camera
    of :mod:`mpc_landing.links.camera` (its :attr:`video` is the loop's camera), or None.
    Times are seconds of :meth:`now`: with ``clock="wall"`` the wall clock since the link was
    made, with ``clock="autopilot"`` the autopilot's ``time_boot_ms`` (a SITL at a speed-up:
    the lander steps on simulated time; the link's silence stops stay in wall seconds).
    ``velocity_tau``: the navdata's velocity is the EKF's with its error slower than this
    taken out by its local position's rate (s; 0: the EKF's alone; :mod:`.telemetry`)."""

    # m: how near the pad an autopilot's EKF height reads at rest there (PX4 1.17 SITL: 0.03
    # m), the contact by height its identified model carries (VehicleModel.contact_height)
    contact_height = 0.06
    # m: its altitude is the EKF's fusion, which the lander reads as it is
    # (VehicleModel.altitude_std 0; the AR.Drone's sonar is filtered, onboard/height.py)
    altitude_std = 0.0

    @property
    def touchdown_settle(self) -> float:
        """s: how long the lander sinks on the pad before asking for the land mode
        (VehicleModel.touchdown_settle): PX4's land mode, started at the impact, took its
        acceleration spike as its trajectory's start and climbed away (1.17 SIH)."""
        return 0.5 if self.autopilot == "px4" else 0.0

    def __init__(self, endpoint: str = "udpin:127.0.0.1:14540", *, camera=None,
                 source: tuple[int, int] = (1, 191), target_mode: bool = False,
                 takeoff_altitude: float = 1.0, clock: str = "wall",
                 accelerometer: bool = True, velocity_tau: float = VELOCITY_TAU):
        if clock not in CLOCKS:
            raise ValueError(f"clock: one of {', '.join(CLOCKS)}, got {clock!r}")
        self.clock = clock
        self._boot = 0.0  # s, the autopilot's latest time_boot_ms (clock "autopilot")
        self._wall_telemetry = -math.inf  # monotonic s of the latest ATTITUDE
        self.kind, self.host, self.port = parse_endpoint(endpoint)
        self.camera, self.target_mode = camera, target_mode
        self.takeoff_altitude = takeoff_altitude
        self.accelerometer = accelerometer  # (else no IMU stream: the model's wind filter
        # goes without it, and PX4 SITL's at 5x was 250 messages a second)
        self._t0 = time.monotonic()
        self.feed = camera.video if camera is not None else VideoFixes(None, self.now)
        self._encoder = Encoder(*source)
        self._tx = self._encoder.mav
        self._rx = mavlink_module().MAVLink(None, srcSystem=source[0], srcComponent=source[1])
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.vehicle: tuple[str, int] | None = None if self.kind == "udpin" else \
            (self.host, self.port)
        self.system = self.autopilot = None  # the vehicle's system id, "px4" / "ardupilot"
        self.limits = Limits()
        self._thrust = VerticalSpeedThrust()
        self._fault: str | None = None
        self.rejected: dict[str, int] = {}  # what the link dropped, by reason
        self.foreign: dict[tuple[str, int], int] = {}  # heartbeats from other hosts
        self.telemetry = Telemetry(velocity_tau)
        self.armed = False
        self.system_status = 0
        self.custom_mode = 0
        # commands
        self._acks: dict[int, int] = {}  # command -> MAV_RESULT
        self._pending: dict[int, list] = {}  # command -> [params, sent at, tries]
        self._params: dict[str, float] = {}
        self._pruner = StreamPruner()  # (the streams nobody here reads are turned off)
        self._param_types: dict[str, int] = {}  # MAV_PARAM_TYPE, as the autopilot reports
        self._setpoints = 0
        self._wanted_mode: str | None = None  # what the loop asked the autopilot for
        self._heading: float | None = None  # rad, target mode: the heading last turned to
        self.sent: deque[tuple[float, str]] = deque(maxlen=100000)
        self.safety: list[tuple[float, str]] = []  # the link's own stops
        self._safety_state: str | None = None

    def now(self) -> float:
        if self.clock == "autopilot":
            return self._boot
        return time.monotonic() - self._t0

    def wait_until(self, t: float, timeout: float) -> bool:
        """Wait until :meth:`now` reaches ``t``, at most ``timeout`` wall seconds."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while self.now() < t:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._changed.wait(left)
        return True

    def attach(self, camera) -> None:
        """Take ``camera`` (built on this link's clock, :meth:`now`) as the loop's camera."""
        self.camera, self.feed = camera, camera.video

    # --- life ----------------------------------------------------------------------------
    def connect(self, timeout: float = 5.0) -> "MavlinkVehicle":
        """Open the socket and wait for the autopilot's heartbeat."""
        try:
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.bind((self.host, self.port) if self.kind == "udpin" else
                            ("127.0.0.1" if self.host.startswith("127.") else "", 0))
            self._sock.settimeout(0.1)
        except OSError as exc:
            raise MavlinkError(f"cannot open {self.kind}:{self.host}:{self.port}: "
                               f"{exc.strerror or exc}") from None
        for target in (self._run_receive, self._run_monitor):
            th = threading.Thread(target=target, name=f"mavlink-{target.__name__}",
                                  daemon=True)
            th.start()
            self._threads.append(th)
        self._heartbeat()
        deadline = time.monotonic() + timeout
        with self._lock:
            tel = self.telemetry
            while self.autopilot is None or tel.nav is None or tel.velocity_ned is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._changed.wait(left)
            ready = tel.velocity_ned is not None and tel.nav is not None
        if not ready:
            self.close()  # (not under the lock: the threads it joins take it)
            raise MavlinkError(f"no PX4 or ArduPilot heartbeat, ATTITUDE and "
                               f"LOCAL_POSITION_NED on {self.kind}:{self.host}:{self.port} "
                               f"within {timeout:g} s")
        return self

    def close(self) -> None:
        self._stop.set()
        self._join_threads()
        if self.camera is not None:
            self.camera.close()
        s = getattr(self, "_sock", None)
        if s is not None:
            s.close()

    # --- out -----------------------------------------------------------------------------
    def _send(self, msg) -> None:
        buf = self._encoder.pack(msg)
        if self.vehicle is not None:
            try:
                self._sock.sendto(buf, self.vehicle)
            except OSError:
                pass

    def _heartbeat(self) -> None:
        self._send(self._tx.heartbeat_encode(MAV_TYPE_ONBOARD_CONTROLLER,
                                             MAV_AUTOPILOT_INVALID, 0, 0, 4))

    def command(self, cmd: int, *params: float, wait: float | None = 1.5) -> int | None:
        """``COMMAND_LONG`` ``cmd`` with up to 7 params, re-sent until acknowledged.  With
        ``wait`` (s), returns the MAV_RESULT or raises :class:`MavlinkError`; else None at
        once (the monitor keeps re-sending)."""
        p = (list(params) + [0.0] * 7)[:7]
        with self._lock:
            self._acks.pop(cmd, None)
            self._pending[cmd] = [p, self.now(), 0]
        self._send_command(cmd, p, 0)
        if wait is None:
            return None
        deadline = time.monotonic() + wait
        with self._lock:
            while cmd not in self._acks:
                left = deadline - time.monotonic()
                if left <= 0:
                    self._pending.pop(cmd, None)
                    raise MavlinkError(f"the autopilot did not acknowledge command {cmd} "
                                       f"within {wait:g} s")
                self._changed.wait(left)
            return self._acks[cmd]

    def _send_command(self, cmd: int, p: list, confirmation: int) -> None:
        self._send(self._tx.command_long_encode(self.system or 1, 1, cmd, confirmation, *p))

    def set_param(self, name: str, value: float, timeout: float = 1.0) -> float:
        """``PARAM_SET`` until the autopilot echoes it; returns the value it kept.  PX4 keeps
        integer parameters bytewise (the int's bytes in the float field, its type given):
        those are read first for their type, then sent so."""
        kind = 9  # MAV_PARAM_TYPE_REAL32
        if self.autopilot == "px4":
            with self._lock:
                kind = self._param_types.get(name)
            if kind is None:
                self.get_param(name, timeout)
                with self._lock:
                    kind = self._param_types.get(name, 9)
        wire = _encode_param(float(value), kind) if self.autopilot == "px4" else float(value)
        for _ in range(PARAM_TRIES):
            with self._lock:
                self._params.pop(name, None)
            self._send(self._tx.param_set_encode(self.system or 1, 1, name.encode(), wire,
                                                 kind))
            deadline = time.monotonic() + timeout
            with self._lock:
                while name not in self._params and time.monotonic() < deadline:
                    self._changed.wait(deadline - time.monotonic())
                if name in self._params:
                    return self._params[name]
        raise MavlinkError(f"the autopilot did not take parameter {name}={value:g}")

    def get_param(self, name: str, timeout: float = 1.0) -> float:
        """``PARAM_REQUEST_READ``, up to :data:`PARAM_TRIES` times ``timeout`` s (UDP: PX4
        SITL starting up under load left single requests unanswered)."""
        for _ in range(PARAM_TRIES):
            with self._lock:
                self._params.pop(name, None)
            self._send(self._tx.param_request_read_encode(self.system or 1, 1, name.encode(),
                                                          -1))
            deadline = time.monotonic() + timeout
            with self._lock:
                while name not in self._params and time.monotonic() < deadline:
                    self._changed.wait(deadline - time.monotonic())
                if name in self._params:
                    return self._params[name]
        raise MavlinkError(f"the autopilot has no parameter {name}")

    # --- set-up and flight ---------------------------------------------------------------
    def setup(self, limits: Limits, timeout: float = 1.0) -> None:
        """The limits and failsafes as autopilot parameters (:func:`autopilot_params`); the
        hover thrust for the thrust model."""
        for name, value in autopilot_params(self.autopilot, limits, self.target_mode).items():
            self.set_param(name, value, timeout)
        self.limits = limits
        if self.autopilot == "ardupilot" and not \
                int(self.get_param("GUID_OPTIONS", timeout)) & GUID_OPTIONS_THRUST:
            # ArduPilot's default: the thrust field is a climb rate (thrust.py)
            self._thrust = ClimbRateThrust(self.get_param("WPNAV_SPEED_UP", timeout) / 100.0,
                                           self.get_param("WPNAV_SPEED_DN", timeout) / 100.0)
            return
        name = "MPC_THR_HOVER" if self.autopilot == "px4" else "MOT_THST_HOVER"
        hover = self.get_param(name, timeout)
        if not HOVER_RANGE[0] <= hover <= HOVER_RANGE[1]:  # (NaN fails too)
            raise MavlinkError(f"the autopilot's {name} is {hover!r}, not a hover thrust in "
                               f"{HOVER_RANGE[0]:g}-{HOVER_RANGE[1]:g}: set it first (the "
                               f"attitude setpoints' thrust is scaled by it)")
        self._thrust = VerticalSpeedThrust(hover)

    def flat_trim(self) -> None:
        """Nothing: an autopilot calibrates its sensors itself (the AR.Drone needs FTRIM)."""

    def _mode_params(self, mode: str) -> tuple:
        if self.autopilot == "px4":
            main, sub = PX4_MODES[mode]
            return 176, 1.0, float(main), float(sub)
        return 176, 1.0, float(ARDUPILOT_MODES[mode])

    def _refuse(self, what: str, result: int) -> None:
        if result != 0:
            raise MavlinkError(f"the autopilot refused {what} (MAV_RESULT {result})")

    def takeoff(self) -> None:
        """Arm and take off to :attr:`takeoff_altitude` (ArduPilot: in GUIDED, the altitude
        relative; PX4: ``MIS_TAKEOFF_ALT``, the command's AMSL altitude NaN, as MAVSDK does)."""
        if self.autopilot == "ardupilot":
            self._refuse("GUIDED", self.command(*self._mode_params("guided")))
        if self.autopilot == "px4":  # (its NAV_TAKEOFF altitude is AMSL: NaN takes this)
            self.set_param("MIS_TAKEOFF_ALT", self.takeoff_altitude)
        self._refuse("arming", self.command(400, 1.0))
        if self.autopilot == "px4":  # (params 4-7 NaN: its own yaw, here, MIS_TAKEOFF_ALT;
            # latitude and longitude 0 would be a place: PX4 then does not climb)
            nan = math.nan
            self._refuse("take-off", self.command(22, 0.0, 0.0, 0.0, nan, nan, nan, nan))
        else:
            self._refuse("take-off", self.command(22, *[0.0] * 6, self.takeoff_altitude))
        with self._lock:
            self._wanted_mode = None
            self._setpoints = 0

    def _ask_mode(self, mode: str) -> None:
        with self._lock:
            if self._wanted_mode == mode:
                return
            self._wanted_mode = mode
        if mode == "land" and self.autopilot == "px4" and self.target_mode:
            # PX4's precision landing is its own mode, AUTO_PRECLAND (NAV_LAND with param2 = 2
            # lands where it is: seen on PX4 1.17 SITL, "Landing at current position")
            self.command(*self._mode_params("precland"), wait=None)
        elif mode == "land" and self.autopilot == "px4":
            # (NaN: the present heading and position, as MAVSDK's action.land() sends)
            nan = float("nan")
            self.command(21, 0.0, 0.0, 0.0, nan, nan, nan, nan, wait=None)
        else:
            self.command(*self._mode_params(mode), wait=None)

    def land(self) -> None:
        self._ask_mode("land")

    def yaw_to(self, heading: float) -> None:
        """Hold position and turn to ``heading`` (rad, ENU): PX4 ``MAV_CMD_DO_REPOSITION``
        (position NaN: where it is), ArduPilot GUIDED then ``MAV_CMD_CONDITION_YAW``
        (absolute).  Blocks until acknowledged."""
        deg = math.degrees(yaw_enu_to_ned(heading)) % 360.0
        with self._lock:
            self._wanted_mode = "hold"
        if self.autopilot == "px4":
            nan = float("nan")
            self._refuse("the heading", self.command(192, -1.0, 0.0, 0.0, deg, nan, nan, nan))
        else:
            self._refuse("GUIDED", self.command(*self._mode_params("guided")))
            self._refuse("the heading", self.command(115, deg, 0.0, 0.0, 0.0))

    def hover(self) -> None:
        self._ask_mode("hold")

    def emergency(self) -> None:
        """Stop the motors: PX4 flight termination, ArduPilot a forced disarm."""
        if self.autopilot == "px4":
            self.command(185, 1.0, wait=None)
        else:
            self.command(400, 0.0, 21196.0, wait=None)

    # --- the Vehicle protocol ------------------------------------------------------------
    def navdata(self) -> Navdata:
        with self._lock:
            if self.telemetry.nav is None:
                raise MavlinkError("no telemetry yet")
            return self.telemetry.nav

    def send(self, command: Command | TargetSetpoint) -> None:
        """Fly ``command`` (SI) from now on: one ``SET_ATTITUDE_TARGET`` at once; in target
        mode a :class:`~mpc_landing.messages.TargetSetpoint` (:meth:`_target`)."""
        nav = self.telemetry.nav
        if nav is None:
            return
        if isinstance(command, TargetSetpoint):
            self._target(command)
            return
        if not finite_command(command):  # (never a saturated setpoint: hold)
            self._reject("command: not finite")
            self.hover()
            return
        t = self.now()
        lim = self.limits
        pitch = max(-lim.tilt_max, min(lim.tilt_max, command.pitch))
        roll = max(-lim.tilt_max, min(lim.tilt_max, command.roll))
        vz_cmd = max(-lim.vz_max, min(lim.vz_max, command.vz))
        rate = max(-lim.yaw_rate_max, min(lim.yaw_rate_max, command.yaw_rate))
        thrust = self._thrust.thrust(t, vz_cmd, nav.vz, math.cos(nav.roll) * math.cos(nav.pitch))
        q = quaternion_from_euler_frd(*euler_flu_to_frd(roll, pitch, nav.yaw))
        self.feed.commanded()
        self._send(self._tx.set_attitude_target_encode(
            int(1000 * t) & 0xFFFFFFFF, self.system or 1, 1, ATTITUDE_MASK[self.autopilot], q,
            0.0, 0.0,
            -rate, thrust))
        sent = self.now()
        self.sent.append((sent, "setpoint"))
        self.feed.sent(sent)
        with self._lock:
            self._setpoints += 1
            ask = self._setpoints >= SETPOINTS_BEFORE_OFFBOARD and self._wanted_mode is None
        if ask:
            self._ask_mode("offboard")

    def _target(self, sp: TargetSetpoint) -> None:
        """Target mode: the autopilot's own landing, told where the pad is.  "land" asks for
        its (precision) LAND mode, "goto" flies over the pad (plus the setpoint's search
        offset, :meth:`_goto`), "turn" holds and turns to the setpoint's heading (once per
        heading; PX4: an offboard position setpoint with it), "hold" leaves it hovering; the pad
        goes out as ``LANDING_TARGET`` while the setpoint carries it and the vehicle's local
        position is known."""
        position = self.telemetry.position_ned
        if sp.action == "turn" and self.autopilot == "px4":
            # (PX4 1.17 refuses DO_REPOSITION in OFFBOARD, MAV_RESULT 3: it turns where it is
            # on an offboard position setpoint with the heading)
            self._heading = sp.heading
            if position is not None:
                self._goto(position, (0.0, 0.0), None, sp.heading)
        elif sp.action == "turn":
            if self._heading != sp.heading:
                self._heading = sp.heading
                self.yaw_to(sp.heading)
        else:
            self._heading = None
            if sp.action == "land":
                self.land()
            elif sp.action == "goto" and sp.rel is not None and position is not None:
                self._goto(position, (sp.rel[0] + sp.offset[0], sp.rel[1] + sp.offset[1]),
                           None if sp.height is None else sp.pad_height + sp.height)
        if sp.rel is None or position is None:
            return
        e, n, _ = ned_to_enu(*position)  # (the vehicle's local position, + rel)
        self.feed.commanded()
        self.landing_target(self.now(), (e + sp.rel[0], n + sp.rel[1]), sp.rel, sp.pad_height)
        sent = self.now()
        self.sent.append((sent, "target"))
        self.feed.sent(sent)

    def _goto(self, position_ned, rel_world, altitude: float | None,
              heading: float | None = None) -> None:
        """A ``SET_POSITION_TARGET_LOCAL_NED`` (position only) over the pad (the vehicle's
        local position + ``rel_world``, ENU) at ``altitude`` (m, local; None: the present
        one), flown by the autopilot's position control: ArduPilot in GUIDED, PX4 in OFFBOARD
        (asked once a few setpoints went out: PX4's precision landing would search for the
        target only from where it is, and sinks while it closes)."""
        if self.autopilot == "px4":
            with self._lock:
                self._setpoints += 1
                ask = self._setpoints >= SETPOINTS_BEFORE_OFFBOARD
            if ask:
                self._ask_mode("offboard")
        else:
            self._ask_mode("guided")
        n, e, d = position_ned
        if altitude is not None:
            d = -altitude
        mask, yaw = POSITION_ONLY, 0.0
        if heading is not None:  # (and the heading: ENU -> NED)
            mask, yaw = POSITION_ONLY & ~1024, yaw_enu_to_ned(heading)
        self._send(self._tx.set_position_target_local_ned_encode(
            int(1000 * self.now()) & 0xFFFFFFFF, self.system or 1, 1, 1, mask,
            n + rel_world[1], e + rel_world[0], d, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw, 0.0))

    def landing_target(self, t: float, pad_world, rel_world, pad_height: float) -> None:
        """One ``LANDING_TARGET`` (type 2, vision fiducial, position form) for the pad at
        ``pad_world`` (m, ENU, the vehicle's local frame) / ``rel_world`` (pad - vehicle):
        PX4 in local NED, ArduPilot in body FRD."""
        nav = self.telemetry.nav
        if nav is None:
            return
        if self.autopilot == "px4":
            # (the pad's height in the local frame: the vehicle's, less its measured height
            # above the pad; PX4 SIH's EKF height stood 0.6 m off the floor after its
            # take-off, and its final approach compares the target's height with its own)
            x, y, _ = enu_to_ned(pad_world[0], pad_world[1], 0.0)
            position = self.telemetry.position_ned
            z = -pad_height if position is None else \
                position[2] + max(nav.altitude - pad_height, 0.0)
            frame = 1
        else:
            roll, pitch, yaw = euler_flu_to_frd(nav.roll, nav.pitch, nav.yaw)
            n, e, d = enu_to_ned(rel_world[0], rel_world[1], pad_height - nav.altitude)
            x, y, z = ned_to_frd((n, e, d), roll, pitch, yaw)
            frame = 12
        dist = math.sqrt(x * x + y * y + z * z)
        self._send(self._tx.landing_target_encode(
            int(1e6 * t), 0, frame, 0.0, 0.0, dist, 0.0, 0.0, x, y, z, (1.0, 0.0, 0.0, 0.0),
            2, 1))

    # --- what the vehicle says -----------------------------------------------------------
    @property
    def control_state(self) -> ControlState | None:
        nav = self.telemetry.nav
        return None if nav is None else nav.control_state

    @property
    def hover_thrust(self) -> float:
        """The autopilot's hover thrust (fraction), read at :meth:`setup`."""
        return self._thrust.hover

    def own_altitude(self) -> float:
        """The autopilot's own height (m, its local position: what its take-off altitude
        is flown in; the navdata's prefers the rangefinder)."""
        with self._lock:
            p = self.telemetry.position_ned
        return self.navdata().altitude if p is None else -p[2]

    @property
    def navdata_times(self):
        """When the latest navdata samples came (s, :meth:`now`; the last 600)."""
        return self.telemetry.times

    @property
    def emergency_state(self) -> bool:
        return self.system_status in (MAV_STATE_EMERGENCY, MAV_STATE_FLIGHT_TERMINATION)

    # --- threads -------------------------------------------------------------------------
    def _run_receive(self) -> None:
        while not self._stop.is_set():
            try:
                data, source = self._sock.recvfrom(65536)
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                if self._stop.is_set():
                    return
                time.sleep(0.1)
                continue
            self.take_datagram(data, source, self.now())

    def take_datagram(self, data: bytes, source, t: float) -> None:
        """One datagram from ``source``: parsed on its own (a datagram holds whole frames:
        nothing carries over, so junk costs that datagram only), from the vehicle only."""
        try:
            messages = parse_datagram(self._rx, data)
        except ValueError:
            self._reject("datagram: malformed")
            return
        if self.vehicle is not None and source != self.vehicle:
            self._reject("datagram: from another host")
            if any(m.get_type() == "HEARTBEAT" for m in messages):  # (logged, not taken)
                self.foreign[source] = self.foreign.get(source, 0) + 1
            return
        with self._lock:
            for msg in messages:
                if self.clock == "autopilot" and self.system is not None and \
                        msg.get_srcSystem() == self.system:
                    boot = getattr(msg, "time_boot_ms", None)
                    if boot is not None and boot / 1000.0 > self._boot:
                        self._boot = boot / 1000.0
                    t = self._boot
                self._take(msg, t, source)
            self._changed.notify_all()

    def _take(self, msg, t: float, source) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        if kind == "HEARTBEAT":
            if msg.autopilot not in (MAV_AUTOPILOT_PX4, MAV_AUTOPILOT_ARDUPILOTMEGA):
                return
            if self.system is None:
                self.system = msg.get_srcSystem()
                self.autopilot = "px4" if msg.autopilot == MAV_AUTOPILOT_PX4 else "ardupilot"
                if self.vehicle is None:
                    self.vehicle = source
            self.armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
            self.system_status, self.custom_mode = msg.system_status, msg.custom_mode
            return
        if self.system is None or msg.get_srcSystem() != self.system:
            return
        if kind in TELEMETRY and (self.accelerometer or kind not in IMU_KINDS):
            if kind == "ATTITUDE":
                self._wall_telemetry = time.monotonic()
            self.telemetry.take(msg, t)
        elif kind == "COMMAND_ACK":
            if msg.result != 5:  # (5: in progress)
                self._acks[msg.command] = msg.result
                self._pending.pop(msg.command, None)
        elif kind == "PARAM_VALUE":
            name = msg.param_id.rstrip("\x00")
            self._param_types[name] = msg.param_type
            self._params[name] = _decode_param(msg.param_value, msg.param_type) \
                if self.autopilot == "px4" else float(msg.param_value)
        else:
            mid = self._pruner.unread(msg)
            if mid is not None:
                self._send_command(511, [float(mid), -1.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0)

    def _ask_streams(self) -> None:
        """Ask for the telemetry (``MAV_CMD_SET_MESSAGE_INTERVAL``; not waited for)."""
        imu = IMU_STREAM.get(self.autopilot) if self.accelerometer else None
        for mid, hz in (*STREAMS.items(), *([imu] if imu else [])):
            self._send_command(511, [float(mid), 1e6 / hz, 0.0, 0.0, 0.0, 0.0, 0.0], 0)

    def _run_monitor(self) -> None:
        beat = asked = -math.inf
        while not self._stop.wait(0.05):
            now = self.now()
            wall = time.monotonic()
            if wall - beat >= 1.0:
                beat = wall
                self._heartbeat()
            if self.autopilot is not None and wall - asked >= 1.0 and (
                    self.telemetry.nav is None or self.telemetry.velocity_ned is None):
                asked = wall
                self._ask_streams()
            with self._lock:
                resend = []
                for cmd, entry in list(self._pending.items()):
                    p, at, tries = entry
                    if now - at >= RETRY_EVERY:
                        if tries >= RETRIES:
                            del self._pending[cmd]
                            continue
                        entry[1], entry[2] = now, tries + 1
                        resend.append((cmd, p, tries + 1))
                age = (wall - self._wall_telemetry if self.clock == "autopilot" else
                       now - self.telemetry.t)
                stop = None
                if self.telemetry.nav is not None and age > TELEMETRY_LAND:
                    stop = "land"
                    self.fault = self.fault or (f"telemetry silent for {TELEMETRY_LAND:g} s: "
                                                f"landing")
                elif self.telemetry.nav is not None and age > TELEMETRY_HOLD:
                    stop = "hold"
                changed = stop != self._safety_state
                if changed and stop is None and self.fault is None:
                    # telemetry is back after a hold: the next setpoints ask for offboard
                    self._wanted_mode, self._setpoints = None, 0
                self._safety_state = stop
            for cmd, p, tries in resend:
                self._send_command(cmd, p, tries)
            if changed and stop is not None:
                self.safety.append((now, stop))
                self._ask_mode(stop)


# MAV_PARAM_TYPE 1-6 (u)int8/16/32: PX4 puts the integer's bytes in PARAM_SET / PARAM_VALUE's
# float field (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE); ArduPilot sends the value cast
_INT_FORMATS = {1: "<B3x", 2: "<b3x", 3: "<H2x", 4: "<h2x", 5: "<I", 6: "<i"}


def _encode_param(value: float, kind: int) -> float:
    fmt = _INT_FORMATS.get(kind)
    if fmt is None:
        return value
    return struct.unpack("<f", struct.pack(fmt, int(round(value))))[0]


def _decode_param(wire: float, kind: int) -> float:
    fmt = _INT_FORMATS.get(kind)
    if fmt is None:
        return float(wire)
    return float(struct.unpack(fmt, struct.pack("<f", wire))[0])
