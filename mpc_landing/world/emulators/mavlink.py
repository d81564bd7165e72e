"""MAVLink in front of an :class:`~.autopilot.EmulatedAutopilot`, on loopback.

One UDP socket on ``address:port`` (PX4 SITL's vehicle side: 14580) sends to ``peer`` (the
companion's port, PX4's 14540) and to whoever sent to it last.  Telemetry (MAVLink 2, system 1,
component 1) follows the world's steps: ``ATTITUDE``, ``ATTITUDE_QUATERNION``,
``LOCAL_POSITION_NED``, ``DISTANCE_SENSOR`` and the IMU (PX4 ``HIGHRES_IMU``, ArduPilot
``SCALED_IMU``: the accelerometer) each step (30 Hz), ``EXTENDED_SYS_STATE`` and
``SYS_STATUS`` at 5 Hz, ``HEARTBEAT`` and ``BATTERY_STATUS`` at 1 Hz (PX4's onboard profile,
bar the attitude's 100 Hz: the plant steps at 30 Hz).  The attitude, velocity and
height come from the world's navdata (noisy, delayed like the AR.Drone's); the local position
is the truth (the autopilot's estimate taken as exact).  ``COMMAND_LONG`` / ``COMMAND_INT`` are
answered with ``COMMAND_ACK``; ``PARAM_SET`` / ``PARAM_REQUEST_READ`` / ``PARAM_REQUEST_LIST``
with ``PARAM_VALUE``; ``REQUEST_MESSAGE`` of ``AUTOPILOT_VERSION`` with it.  The camera (the
companion's downward camera) is a bare H.264 Annex-B stream on TCP ``address:video_port``; the
ground robot's odometry (when the scenario has it) goes to whoever sends a datagram to UDP
``address:5601`` (:class:`~mpc_landing.world.emulators.base.RobotOdometryServer`).

Faults: :attr:`unplugged` (nothing in or out), :attr:`telemetry_silent` (commands in, nothing
out).  Only loopback addresses are served.
"""

from __future__ import annotations

import socket
import threading

from ...units import (MS2_PER_MG, STANDARD_GRAVITY, body_to_world, enu_to_ned,
                      euler_flu_to_frd, flu_to_frd, quaternion_from_euler_frd)
from .base import (ROBOT_PORT, EmulatorBase, EmulatorError, RobotOdometryServer,
                         VideoServer, check_loopback, datagrams, touchdown_event)
from .autopilot import EmulatedAutopilot
from ...protocols.mavlink_flavours import MAV_STATE_ACTIVE, MAV_STATE_FLIGHT_TERMINATION, MAV_STATE_STANDBY, PX4
from ...protocols.mavlink import Encoder, mavlink_module, param_int, parse_datagram

MAV_TYPE_QUADROTOR, MAV_PARAM_TYPE_REAL32 = 2, 9
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_MODE_FLAG_SAFETY_ARMED = 1, 128
MAV_DISTANCE_SENSOR_ULTRASOUND, MAV_SENSOR_ROTATION_PITCH_270 = 1, 25
AUTOPILOT_VERSION_ID = 148
HIGHRES_ACCEL_FIELDS = 7  # HIGHRES_IMU.fields_updated: xacc, yacc, zacc
# MAV_PROTOCOL_CAPABILITY_*: what the emulator does: MAVLink 2 (8192), SET_ATTITUDE_TARGET
# (64), SET_POSITION_TARGET_LOCAL_NED (128: velocity setpoints, flown by its velocity loop),
# COMMAND_INT (8), PARAM_FLOAT (2).
CAPABILITIES = 8192 | 128 | 64 | 8 | 2
EXTENDED_EVERY, SLOW_EVERY = 6, 30  # world steps


class MavlinkEmulator(EmulatorBase):
    """Serve ``autopilot`` on ``address:port``, telemetry to ``peer``, in wall time."""

    SOCKETS = ("_sock", "_vid", "_robot_sock")

    def __init__(self, autopilot: EmulatedAutopilot, address: str = "127.0.0.3",
                 port: int = 14580, peer: tuple[str, int] = ("127.0.0.1", 14540),
                 video: bool = True, video_port: int = 5600, speed: float = 1.0,
                 on_event=None, seed: int = 0):
        super().__init__()
        self.ap, self.address, self.port = autopilot, check_loopback(address), port
        self.peer = (check_loopback(peer[0]), int(peer[1]))
        self.video, self.video_port, self.speed = video, video_port, speed
        self.on_event = on_event or (lambda event: None)
        self._seed = seed
        self.unplugged = False
        self.telemetry_silent = False
        self.lock = threading.Lock()
        self._last_source: tuple[str, int] | None = None
        self._robot = None
        self.messages_received = 0
        self.bad_datagrams = 0
        self._encoder = Encoder(1, 1)
        self._tx = self._encoder.mav
        self._rx = mavlink_module().MAVLink(None, srcSystem=1, srcComponent=1)
        self._reported: dict = {}

    # --- life ----------------------------------------------------------------------------
    def start(self) -> "MavlinkEmulator":
        try:
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.bind((self.address, self.port))
            self._sock.settimeout(0.1)
            self._robot_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._robot_sock.bind((self.address, ROBOT_PORT))
            self._robot_sock.setblocking(False)
            if self.video:
                self._vid = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                self._vid.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self._vid.bind((self.address, self.video_port))
                self._vid.listen(1)
                self._vid.settimeout(0.1)
        except OSError as exc:
            self._close_sockets()
            raise EmulatorError(f"cannot serve on {self.address}: {exc.strerror or exc}") \
                from None
        sc = self.ap.scenario
        if sc.robot_odometry_rate > 0:
            import numpy as np

            from ..odometry import SimRobotOdometry

            from types import SimpleNamespace

            self._robot = RobotOdometryServer(self._robot_sock, SimRobotOdometry(
                SimpleNamespace(state=self.ap.world.pad_at), sc.robot_odometry_rate, sc.robot_odometry_latency,
                sc.robot_odometry_noise, np.random.default_rng(self.ap.world.odometry_seed)),
                muted=lambda: self.unplugged)
        if self.video:
            from ...vision.render import Lighting

            sc = self.ap.scenario
            self._video = VideoServer(self._vid, self._snapshot, lambda p, k, t, n: p,
                                      sc.frame_rate, sc.camera_latency,
                                      Lighting(**sc.lighting) if sc.lighting else Lighting(),
                                      self.speed, seed=self._seed,
                                      muted=lambda: self.unplugged).start()
        self._run_threads(self._run_world, self._run_receive)
        return self



    def _snapshot(self):
        with self.lock:
            w = self.ap.world
            return (self.ap.t, w.camera_pose(), tuple(w.pad.position), w.pad.yaw, w.pad_top)

    # --- out -----------------------------------------------------------------------------
    def _send(self, messages) -> None:
        if self.unplugged:
            return
        bufs = [self._encoder.pack(msg) for msg in messages]
        targets = {self.peer}
        if self._last_source is not None:
            targets.add(self._last_source)
        for buf in bufs:
            for target in targets:
                try:
                    self._sock.sendto(buf, target)
                except OSError:
                    pass

    def _telemetry(self, k: int) -> list:
        """The messages due at world step ``k`` (under the lock)."""
        ap, tx = self.ap, self._tx
        w = ap.world
        nav = w.navdata()
        ms = int(1000 * ap.t) & 0xFFFFFFFF
        roll, pitch, yaw = euler_flu_to_frd(nav.roll, nav.pitch, nav.yaw)
        s = w.state
        out = [tx.attitude_encode(ms, roll, pitch, yaw, 0.0, 0.0, -nav.yaw_rate),
               tx.attitude_quaternion_encode(ms, *quaternion_from_euler_frd(roll, pitch, yaw),
                                             0.0, 0.0, -nav.yaw_rate)]
        n, e, d = enu_to_ned(*s.position)
        vn, ve, vd = enu_to_ned(*body_to_world(nav.yaw, *nav.velocity_body), nav.vz)
        out.append(tx.local_position_ned_encode(ms, n, e, d, vn, ve, vd))
        out.append(tx.distance_sensor_encode(ms, 2, 700, max(0, round(100 * nav.altitude)),
                                             MAV_DISTANCE_SENSOR_ULTRASOUND, 0,
                                             MAV_SENSOR_ROTATION_PITCH_270, 0))
        if nav.accel_body is not None:  # the IMU, body FRD; z reads gravity
            ax, ay, az = flu_to_frd(*nav.accel_body, STANDARD_GRAVITY)
            if ap.flavour is PX4:
                out.append(tx.highres_imu_encode(1000 * ms, ax, ay, az, *[0.0] * 10,
                                                 HIGHRES_ACCEL_FIELDS))
            else:
                mg = [round(a / MS2_PER_MG) for a in (ax, ay, az)]
                out.append(tx.scaled_imu_encode(ms, *mg, 0, 0, 0, 0, 0, 0))
        pct = round(100 * ap.battery)
        mv = round(1000 * (10.5 + 2.1 * ap.battery))
        if k % EXTENDED_EVERY == 0:
            out.append(tx.extended_sys_state_encode(0, ap.landed_state))
            out.append(tx.sys_status_encode(0, 0, 0, 200, mv, 800, pct, 0, 0, 0, 0, 0, 0))
        if k % SLOW_EVERY == 0:
            out.append(self._heartbeat())
            out.append(tx.battery_status_encode(0, 0, 1, 2500, [mv] + [65535] * 9, 800, -1,
                                                -1, pct))
        return out

    def _heartbeat(self):
        ap = self.ap
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if ap.armed
                                                    else 0)
        status = MAV_STATE_FLIGHT_TERMINATION if ap.terminated else (
            MAV_STATE_ACTIVE if ap.armed else MAV_STATE_STANDBY)
        return self._tx.heartbeat_encode(MAV_TYPE_QUADROTOR, ap.flavour.autopilot, base,
                                         ap.custom_mode, status)

    # --- the world's clock ---------------------------------------------------------------
    def _run_world(self) -> None:
        ap = self.ap
        with self.lock:
            first = [self._heartbeat()]
        self._send(first)
        for k in self._paced(ap.dt / self.speed):
            with self.lock:
                ap.step()
                out = self._telemetry(k)
                self._report()
                if self._robot is not None:
                    self._robot.poll(ap.t)
            if not self.telemetry_silent:
                self._send(out)

    def _report(self) -> None:
        """Events for the state changes, the failsafes and the touchdown (under the lock)."""
        ap = self.ap
        state = {"mode": ap.mode, "armed": ap.armed, "landed": ap.control_state.name}
        if state != self._reported.get("state"):
            self._reported["state"] = state
            self.on_event({"event": "state", "t": round(ap.t, 3), **state})
        n = self._reported.get("failsafes", 0)
        for t, why in ap.failsafes[n:]:
            self.on_event({"event": "failsafe", "t": round(t, 3), "reason": why})
        self._reported["failsafes"] = len(ap.failsafes)
        td = ap.world.touchdown
        if td is not None and "touchdown" not in self._reported:
            self._reported["touchdown"] = True
            self.on_event(touchdown_event(ap.t, td))

    # --- in ------------------------------------------------------------------------------
    def _run_receive(self) -> None:
        for data, source in datagrams(self._sock, self._stop, 65536):
            if self.unplugged:
                continue
            try:
                messages = parse_datagram(self._rx, data)  # (one datagram, no carry-over)
            except ValueError:
                self.bad_datagrams += 1
                continue
            self._last_source = source
            replies = []
            with self.lock:
                t = self.ap.t
                for msg in messages:
                    self.messages_received += 1
                    replies.extend(self._handle(msg, t))
            if replies:
                self._send(replies)

    def _handle(self, msg, t: float) -> list:
        ap, tx = self.ap, self._tx
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.bad_datagrams += 1
            return []
        if kind == "HEARTBEAT":
            if msg.get_srcSystem() != 1 or msg.get_srcComponent() != 1:
                ap.heartbeat(t)
            return []
        target = getattr(msg, "target_system", 1)
        if target not in (0, 1):
            return []
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if kind == "COMMAND_LONG":
                p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                     msg.param7)
            else:
                p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
            # AUTOPILOT_VERSION, asked by REQUEST_MESSAGE or the older capabilities request
            version = msg.command == 520 or (msg.command == 512 and
                                             param_int(p[0], 0) == AUTOPILOT_VERSION_ID)
            result = 0 if version else ap.command(msg.command, p, t)
            out = [tx.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(),
                                         msg.get_srcComponent())]
            if version:
                out.append(tx.autopilot_version_encode(CAPABILITIES, 0x010E0000, 0, 0, 0,
                                                       [0] * 8, [0] * 8, [0] * 8, 0, 0, 1))
            return out
        if kind == "PARAM_SET":
            name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else ""
            value = ap.param_set(name, msg.param_value)
            return [] if value is None else [self._param(name)]
        if kind == "PARAM_REQUEST_READ":
            names = list(ap.params)
            name = msg.param_id.rstrip("\x00")
            if msg.param_index >= 0 and msg.param_index < len(names):
                name = names[msg.param_index]
            return [self._param(name)] if name in ap.params else []
        if kind == "PARAM_REQUEST_LIST":
            return [self._param(name) for name in ap.params]
        if kind == "SET_ATTITUDE_TARGET":
            ap.attitude_target(t, msg.type_mask, tuple(msg.q), msg.body_yaw_rate, msg.thrust)
            return []
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            ap.position_target(t, msg.coordinate_frame, msg.type_mask,
                               (msg.vx, msg.vy, msg.vz), msg.yaw, msg.yaw_rate,
                               (msg.x, msg.y, msg.z))
            return []
        if kind == "LANDING_TARGET":
            ap.landing_target(t, msg.frame, msg.x, msg.y, msg.z, bool(msg.position_valid))
            return []
        return []

    def _param(self, name: str):
        names = list(self.ap.params)
        return self._tx.param_value_encode(name.encode(), self.ap.params[name],
                                           MAV_PARAM_TYPE_REAL32, len(names),
                                           names.index(name))
