"""The world around a real autopilot in SITL: the truth read from the simulation, the pad on
SITL's ground, the bottom camera's fixes made from the truth, and the touchdown with its
centering.  SITL flies the vehicle with its own physics and EKF; this module supplies what
SITL does not have, as :class:`~.world.SimWorld` does for the project's own plant.

**Truth** (:class:`SitlTruth`, its own loopback link, never the lander's): ArduPilot's
``SIM_STATE`` (the simulation's attitude, position and NED velocity), PX4's
``HIL_STATE_QUATERNION`` (SIH's ground truth), each timed by the same link's
``ATTITUDE.time_boot_ms`` (SIM_STATE has no time; PX4 1.17 sends ``time_usec`` 0).
Latitude/longitude become metres east/north of the first sample (flat earth: the trial spans
metres), the height is above the ground the vehicle stood on at the start.

**Camera** (:class:`SitlWorld`): frames at the scenario's frame rate in the autopilot's time,
each through :class:`~mpc_landing.vision.fixmodel.CameraFixModel` (or rendered and read by the
fiducial detector, ``camera="render"``) from the true pose relative to the pad (latency, jitter, noise, outliers, drop-outs of the scenario), handed to the
lander's camera feed (``put(fix, arrival)``) when they arrive.  **Touchdown**: the first sample
at most 3 cm above the ground after the vehicle flew higher than 0.3 m, judged in the pad's
frame; the centering by the heliport's mechanics (MuJoCo), a not-centred hull jams a flap of
the simulated MCU, as in :class:`~.world.SimWorld`.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from dataclasses import replace
from types import SimpleNamespace
from typing import NamedTuple

import numpy as np

from ..protocols.mavlink import (Encoder, StreamPruner, mavlink_module, parse_datagram,
                                 parse_endpoint)
from ..units import euler_frd_from_quaternion, euler_frd_to_flu, world_to_body, wrap_angle
from ..vision.camera import AR_DRONE2_BOTTOM, Pose
from ..vision.fixmodel import CameraFixModel
from .camera import CAMERAS, RenderedFixes, scenario_fix_params
from .platform import PlatformState, started
from .sitl import SitlError
from .world import PAD_BASE, PadPrior, Touchdown, centred

EARTH_RADIUS = 6378137.0  # m, WGS-84 equatorial (the flat-earth step of a few metres)
TRUTH_RATE = 50.0  # Hz asked of the truth messages
MSG_ATTITUDE, MSG_SIM_STATE, MSG_HIL_STATE_QUATERNION = 30, 108, 115
MAV_SYS_STATUS_PREARM_CHECK = 0x10000000  # SYS_STATUS sensor bit 28: pre-arm checks pass
GROUND_CONTACT = 0.03  # m above the start's ground: contact
AIRBORNE = 0.3  # m: above this the vehicle has flown


class TruthSample(NamedTuple):
    """The vehicle's true state (REP-103: ENU position from the start, FLU attitude)."""

    t: float  # s, autopilot time (time since its boot)
    x: float  # m east of the first sample
    y: float  # m north
    z: float  # m above the ground at the first sample
    roll: float  # rad
    pitch: float
    yaw: float  # rad, ENU (0 = east, counter-clockwise)
    vx: float  # m/s east
    vy: float  # m/s north
    vz: float  # m/s up


class _Reader:
    """A socket read by a daemon thread (``_run``) until ``close``."""

    _sock: socket.socket
    _stop: threading.Event
    _thread: threading.Thread

    def start(self):
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        self._sock.close()


class SitlTruth(_Reader):
    """The truth link of one SITL autopilot (``autopilot``: "ardupilot" or "px4"), read by a
    thread; ``on_sample(sample)`` sees each sample (on that thread).  ``peer``: where to speak
    first (PX4's GCS link streams to its first loopback peer); else the first sender."""

    def __init__(self, endpoint: str, autopilot: str, on_sample=None, peer=None):
        self.kind, self.host, self.port = parse_endpoint(endpoint)
        self.autopilot = autopilot
        self.on_sample = on_sample or (lambda s: None)
        self.latest: TruthSample | None = None
        self.samples = 0
        self.statustext: list[str] = []
        self.prearm_ok = False  # SYS_STATUS: the pre-arm checks pass (its health bit 28)
        self._mav = mavlink_module().MAVLink(None, 255, 190)
        self._encoder = Encoder(255, 190)
        self._origin = None  # (lat, lon, alt) of the first sample, deg, deg, m
        self._boot_ms = None  # ArduPilot: the truth link's latest ATTITUDE time
        self._pruner = StreamPruner()  # (PX4's GCS link streams ~2000 messages/s at 5x)
        self._peer = peer  # (host, port) to speak to first (PX4's GCS link), else learnt
        self._system = 1  # the autopilot's system id (PX4 instance N: N + 1), from its heartbeat
        self._stop = threading.Event()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((self.host, self.port))
        self._sock.settimeout(0.1)
        self._thread = threading.Thread(target=self._run, name="sitl-truth", daemon=True)
        self.error: str | None = None

    def _send(self, msg) -> None:
        if self._peer is not None:
            try:
                self._sock.sendto(self._encoder.pack(msg), self._peer)
            except OSError:
                pass

    def _ask_streams(self) -> None:
        """The truth messages at :data:`TRUTH_RATE`.  (PX4 sees this link as its GCS: it
        gets a GCS's heartbeat, faster than PX4's data-link loss; ArduPilot gets none, as its
        own GCS failsafe would count this link.)"""
        tx = self._encoder.mav
        ids = (MSG_ATTITUDE, MSG_SIM_STATE if self.autopilot == "ardupilot" else
               MSG_HIL_STATE_QUATERNION, 1)
        for mid in ids:
            rate = 2.0 if mid == 1 else TRUTH_RATE
            self._send(tx.command_long_encode(self._system, 1, 511, 0, mid, 1e6 / rate, 0, 0,
                                              0, 0, 0))


    def _run(self) -> None:
        asked = beat = -math.inf
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if self._peer is not None and now - asked > (0.5 if self.samples == 0 else 2.0):
                    asked = now
                    self._ask_streams()
                if self._peer is not None and self.autopilot == "px4" and now - beat > 0.1:
                    beat = now  # (a GCS's heartbeat, 1 Hz of simulated time up to 10x)
                    self._send(self._encoder.mav.heartbeat_encode(6, 8, 0, 0, 4))
                try:
                    data, source = self._sock.recvfrom(65536)
                except (TimeoutError, socket.timeout):
                    continue
                self._peer = self._peer or source
                try:
                    messages = parse_datagram(self._mav, data)
                except ValueError:
                    continue
                for msg in messages:
                    self._take(msg)
        except Exception as exc:  # noqa: BLE001 - the world's thread reports, never dies silently
            self.error = f"{type(exc).__name__}: {exc}"

    def _take(self, msg) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.autopilot in (3, 12):
            self._system = msg.get_srcSystem()
        elif kind == "ATTITUDE":
            self._boot_ms = msg.time_boot_ms
        elif kind == "STATUSTEXT":
            self.statustext.append(msg.text.rstrip("\x00"))
        elif kind == "SYS_STATUS":
            self.prearm_ok = bool(msg.onboard_control_sensors_health & MAV_SYS_STATUS_PREARM_CHECK)
        elif kind == "SIM_STATE" and self._boot_ms is not None:
            roll, pitch, yaw = euler_frd_to_flu(msg.roll, msg.pitch, msg.yaw)
            self._sample(self._boot_ms / 1000.0, msg.lat_int * 1e-7, msg.lon_int * 1e-7,
                         msg.alt, roll, pitch, yaw, msg.vn, msg.ve, msg.vd)
        elif kind == "HIL_STATE_QUATERNION" and (msg.time_usec or self._boot_ms is not None):
            roll, pitch, yaw = euler_frd_to_flu(*euler_frd_from_quaternion(
                msg.attitude_quaternion))
            # (PX4 1.17 sends time_usec 0: the link's ATTITUDE time then)
            t = msg.time_usec * 1e-6 if msg.time_usec else self._boot_ms / 1000.0
            self._sample(t, msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3,
                         roll, pitch, yaw, msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0)
        elif kind not in ("HEARTBEAT", "SIM_STATE", "HIL_STATE_QUATERNION", "BAD_DATA"):
            mid = self._pruner.unread(msg)
            if mid is not None:
                self._send(self._encoder.mav.command_long_encode(self._system, 1, 511, 0, mid,
                                                                 -1, 0, 0, 0, 0, 0))

    def enu(self, lat: float, lon: float) -> tuple[float, float] | None:
        """Metres east, north of the first sample (deg in), or None before it."""
        if self._origin is None:
            return None
        lat0, lon0, _ = self._origin
        k = math.pi / 180.0 * EARTH_RADIUS
        return (lon - lon0) * k * math.cos(math.radians(lat0)), (lat - lat0) * k

    def _sample(self, t, lat, lon, alt, roll, pitch, yaw, vn, ve, vd) -> None:
        if not all(map(math.isfinite, (t, lat, lon, alt, roll, pitch, yaw, vn, ve, vd))):
            return
        if self._origin is None:
            self._origin = (lat, lon, alt)
        x, y = self.enu(lat, lon)
        s = TruthSample(t, x, y, alt - self._origin[2], roll, pitch, yaw, ve, vn, -vd)
        self.latest = s
        self.samples += 1
        self.on_sample(s)


SHIP_PORT = 5762  # ArduPilot's ship simulator connects here (TCP), whatever the instance
SHIP_SYSID = 17  # SIM_SHIP_SYSID
SHIP_STALE = 2.0  # s of autopilot time without a deck report: the deck link is lost


class SitlDeck(_Reader):
    """ArduPilot SITL's moving deck (``SIM_SHIP_*``), read from the ship simulator itself.

    The ship (``SIM_Ship.cpp``) drives a circle of ``SIM_SHIP_PSIZE`` at ``SIM_SHIP_SPEED``
    from the autopilot's boot and carries whatever stands within ``SIM_SHIP_DSIZE`` of its
    centre.  It reports over MAVLink as system ``SIM_SHIP_SYSID``: ``GLOBAL_POSITION_INT``
    (its centre, its velocity in cm/s, its heading) and ``ATTITUDE`` (its yaw rate), every
    0.2 s of autopilot time, to a TCP server at 127.0.0.1:5762, whatever the instance.  This
    is that server: the autopilot's own serial ports stay on UDP clients (``--serial2 none``),
    so only one deck trial runs at a time on a host.  The pad is the deck's centre, its x axis
    along the ship's heading.  ``enu(lat, lon)``: the truth's frame (:meth:`SitlTruth.enu`)."""

    def __init__(self, enu, port: int = SHIP_PORT, sysid: int = SHIP_SYSID):
        self.enu, self.sysid = enu, sysid
        self.reports = 0
        self.error: str | None = None
        self._fix = None  # (t, lat, lon, v_east, v_north, yaw ENU) of the latest report
        self._yaw_rate = 0.0  # rad/s, ENU (counter-clockwise)
        self._mav = mavlink_module().MAVLink(None, 255, 190)
        self._mav.robust_parsing = True
        self._stop = threading.Event()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._sock.bind(("127.0.0.1", port))
        except OSError as exc:
            self._sock.close()
            raise SitlError(f"the deck link cannot listen on 127.0.0.1:{port} ({exc}): "
                          f"ArduPilot's ship simulator connects there, whatever the instance, "
                          f"so one deck trial runs at a time") from None
        self._sock.listen(1)
        self._sock.settimeout(0.1)
        self._thread = threading.Thread(target=self._run, name="sitl-deck", daemon=True)

    def _run(self) -> None:
        conn = None
        try:
            while not self._stop.is_set():
                if conn is None:
                    try:
                        conn, _ = self._sock.accept()
                    except (TimeoutError, socket.timeout):
                        continue
                    conn.settimeout(0.1)
                try:
                    data = conn.recv(4096)
                except (TimeoutError, socket.timeout):
                    continue
                if not data:  # (the ship reconnects after the autopilot's restart)
                    conn.close()
                    conn = None
                    continue
                self.take(data)
        except Exception as exc:  # noqa: BLE001 - reported by the trial, never dies silently
            self.error = f"{type(exc).__name__}: {exc}"
        finally:
            if conn is not None:
                conn.close()

    def take(self, data: bytes) -> None:
        """Bytes of the ship's stream (whole frames or not: the parser keeps a partial one)."""
        try:
            messages = self._mav.parse_buffer(bytes(data)) or []
        except Exception:  # noqa: BLE001 - pymavlink raises its own and struct errors
            self._mav.buf, self._mav.buf_index = bytearray(), 0
            return
        for m in messages:
            if m.get_type() == "BAD_DATA" or m.get_srcSystem() != self.sysid:
                continue
            if m.get_type() == "GLOBAL_POSITION_INT":
                self._fix = (m.time_boot_ms / 1000.0, m.lat * 1e-7, m.lon * 1e-7,
                             m.vy / 100.0, m.vx / 100.0, math.pi / 2 - math.radians(m.hdg / 100.0))
                self.reports += 1
            elif m.get_type() == "ATTITUDE" and math.isfinite(m.yawspeed):
                self._yaw_rate = -float(m.yawspeed)  # (the ship's is clockwise, NED)

    def state(self, t: float) -> PlatformState | None:
        """The deck's centre at autopilot time ``t`` (the latest report moved on by its
        velocity and yaw rate), or None before the first report and the truth's origin."""
        fix = self._fix
        if fix is None:
            return None
        t0, lat, lon, ve, vn, yaw = fix
        xy = self.enu(lat, lon)
        if xy is None:
            return None
        if t - t0 > SHIP_STALE and self.error is None:
            self.error = f"no deck report for {t - t0:.1f} s (ArduPilot's ship simulator)"
        dt = t - t0
        return PlatformState(t, (xy[0] + ve * dt, xy[1] + vn * dt),
                             wrap_angle(yaw + self._yaw_rate * dt), (ve, vn), self._yaw_rate)


class SitlWorld:
    """The pad, the camera and the touchdown around a SITL autopilot.

    ``scenario``: the pad's motion (its robot, relative to the vehicle's start: the start is
    the scenario's ``start``), the camera's latency, jitter, outliers and drop-outs;
    ``feed``: the lander's camera (``put(fix, arrival)``); ``heliport``: the simulated MCU
    (``jam(flap, us)``) or None; ``mechanics``: "physics" (MuJoCo) or "surrogate"."""

    def __init__(self, scenario, seed: int, feed, heliport=None, mechanics: str = "physics",
                 camera: str = "model"):
        if camera not in CAMERAS:
            raise ValueError(f"camera: one of {', '.join(CAMERAS)}, got {camera!r}")
        self.scenario, self.feed, self.heliport = scenario, feed, heliport
        self.mechanics = mechanics
        rng = np.random.default_rng([seed, 32])
        self._prior_rng = np.random.default_rng([seed, 33])
        self._odometry_rng = np.random.default_rng([seed, 34])
        self.odometry = None  # the robot's odometry link (from the landing's start), or None
        self.robot = scenario.robot_profile()
        self.offset = -np.asarray(scenario.start[:2], dtype=float)  # pad world -> SITL's
        params = scenario_fix_params(scenario)
        # the fix model, or frames rendered from the truth through the fiducial detector
        # (its own errors: not the model's outliers), as the simulated loop's camera
        self.source = CameraFixModel(params, AR_DRONE2_BOTTOM, rng) if camera == "model" else \
            RenderedFixes(replace(params, outlier_rate=0.0), AR_DRONE2_BOTTOM, rng,
                          lighting=scenario.lighting)
        self._period = 1.0 / params.frame_rate
        self._lock = threading.Lock()
        self._t0: float | None = None  # autopilot time the pad's motion starts
        self._next = -math.inf
        self._pending: list = []  # (arrival, PadFix)
        self.flown = False
        self.touchdown: Touchdown | None = None
        self.touchdown_t: float | None = None
        self.fixes = 0
        self.truth: TruthSample | None = None
        self.deck: SitlDeck | None = None  # the pad rides ArduPilot's deck, else the ground

    def pad(self, t: float):
        """The pad's state at autopilot time ``t`` (position in SITL's ENU frame): the
        deck's (:class:`SitlDeck`, None before its first report) or the robot's on the
        ground."""
        if self.deck is not None:
            return self.deck.state(t)
        s = started(self.robot, self._t0, t)
        return s._replace(position=tuple(np.asarray(s.position) + self.offset))

    def start_motion(self, t: float) -> None:
        """The robot starts driving at autopilot time ``t`` (the lander's start), and its
        odometry link (the scenario's rate, latency and noise) reports from then."""
        from .odometry import SimRobotOdometry

        with self._lock:
            self._t0 = t
        sc = self.scenario
        if sc.robot_odometry_rate > 0:
            # (the robot's motion in autopilot time: the pad's state, as SimRobotOdometry asks)
            self.odometry = SimRobotOdometry(SimpleNamespace(state=self.pad),
                                             sc.robot_odometry_rate,
                                             sc.robot_odometry_latency,
                                             sc.robot_odometry_noise, self._odometry_rng, t)

    def messages(self, t: float) -> tuple:
        """The robot's odometry messages that arrived by ``t`` (the loop's ``robot``)."""
        return () if self.odometry is None else self.odometry.messages(t)

    def prior(self, std: float = 0.3) -> PadPrior:
        """The robot's report when the landing starts: pad - vehicle (m, truth plus noise of
        ``std``), the pad's velocity."""
        s = self.truth
        p = self.pad(s.t)
        rel = np.asarray(p.position) - (s.x, s.y) + self._prior_rng.normal(0.0, std, 2)
        return PadPrior((float(rel[0]), float(rel[1])),
                        (float(p.velocity[0]), float(p.velocity[1])), std)

    def on_sample(self, s: TruthSample) -> None:
        """One truth sample (the truth thread): camera frames, arrivals, contact."""
        self.truth = s
        pad = self.pad(s.t)
        if pad is None:  # (the deck has not reported yet: the vehicle stands on it)
            return
        with self._lock:
            if s.z > AIRBORNE:
                self.flown = True
            if self.touchdown is None and self.flown and s.z <= GROUND_CONTACT:
                self._contact(s, pad)
            if self.touchdown is None and s.t >= self._next:
                self._next = (math.floor(s.t / self._period) + 1) * self._period
                fx = self.source.fix(s.t, Pose(s.x, s.y, s.z, s.roll, s.pitch, s.yaw),
                                     pad.position, pad.yaw, 0.0)
                if fx is not None:
                    self._pending.append(fx)
            due = [p for p in self._pending if p[0] <= s.t]
            if due:
                self._pending = [p for p in self._pending if p[0] > s.t]
        for arrival, fix in due:
            self.fixes += 1
            self.feed.put(fix, arrival)

    def _contact(self, s: TruthSample, pad) -> None:
        rx, ry = world_to_body(pad.yaw, s.x - pad.position[0], s.y - pad.position[1])
        yaw = wrap_angle(s.yaw - pad.yaw)
        # (down beside the pad: not centred)
        ok = max(abs(rx), abs(ry)) < PAD_BASE / 2 and centred(rx, ry, yaw, self.mechanics)
        speed = math.hypot(s.vx - pad.velocity[0], s.vy - pad.velocity[1])
        self.touchdown = Touchdown(rx, ry, yaw, bool(ok), speed, -s.vz,
                                   max(abs(s.roll), abs(s.pitch)))
        self.touchdown_t = s.t
        if not ok and self.heliport is not None:
            self.heliport.jam(0, 1800.0)  # a jammed hull holds a flap short of closed

    def error(self) -> float | None:
        td = self.touchdown
        return None if td is None else math.hypot(td.x, td.y)
