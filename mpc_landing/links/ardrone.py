"""The AR.Drone 2.0 link: a :class:`~mpc_landing.messages.Vehicle` and a camera.

Three threads, one socket each (facts in ``docs/ardrone.md``):

* **navdata** (UDP 5554): sends the trigger and re-sends it while nothing arrives for 100 ms;
  decodes each packet (:mod:`mpc_landing.protocols.ardrone`), drops one whose sequence number
  is not newer modulo 2^32 (:class:`~.gates.SequenceGate`: a restarted drone is followed, a
  stray number is no wall) and one with an absurd field (:class:`~.gates.NavdataBounds`), and
  keeps the latest sample in SI with its arrival time; :attr:`rejected` counts what was
  dropped, by reason.  The demo option has no yaw rate: it is the wrapped difference of
  successive yaws over their arrival times.
* **sender** (UDP 5556): the only writer of AT commands.  Every datagram carries the queued
  one-shot commands (CONFIG, CTRL, FTRIM), ``AT*REF`` (take off, land, emergency) and
  ``AT*PCMD``, and ``AT*COMWDG`` while the drone shows the com-watchdog bit.  It sends at
  once when :meth:`send` hands it a new command, and otherwise every ``period`` (30 ms) as a
  keep-alive.  Its own safety stops, whatever the caller does: a command older than 250 ms
  or navdata silent for 250 ms -> hover (PCMD flag 0); navdata silent for 2 s -> land
  (and :attr:`fault` says why).  A command that is not finite is not taken (hover, counted);
  an error in one round is counted and the next round goes on.  A thread that ends anyway
  sets :attr:`fault`, and the trial lands.
* **video** (TCP 5555): PaVE frames reassembled, H.264 decoded with PyAV from the first IDR
  frame into :attr:`feed` (:class:`~mpc_landing.links.camera.VideoFixes`, the camera
  interface): each frame stamped with its arrival time and run through the fiducial
  detector; the fix carries the frame's time, arrival minus the configured video latency.

The handshake (:meth:`connect`): trigger -> bootstrap navdata -> ``general:navdata_demo`` ->
the ACK bit -> ``AT*CTRL=5`` -> demo navdata -> ``general:navdata_options`` (demo and
phys_measures: the accelerometer, in each sample's ``accel_body``); then the limits
(``control:euler_angle_max``, ``control:control_vz_max``, ``control:control_yaw``,
``control:altitude_max``) and the bottom camera (``video:video_channel``), each CONFIG
acknowledged the same way.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections import deque

from .. import units
from ..units import wrap_angle
from ..vision.camera import AR_DRONE2_BOTTOM, CameraModel
from .camera import H264Decoder, VideoFixes
from .gates import LinkHealth, NavdataBounds, SequenceGate, finite_command
from ..messages import Command, ControlState, Limits, Navdata
from ..protocols import ardrone as codec
from ..protocols.ardrone import (ACK_BIT, AT_PORT, COM_WATCHDOG_BIT, DEMO_BIT, EMERGENCY_BIT,
                                NAVDATA_PORT, VIDEO_PORT)

TRIGGER = b"\x01\x00\x00\x00"
RETRIGGER_AFTER = 0.1  # s without navdata
STALE_COMMAND = 0.25  # s: an older command is not flown (hover)
NAVDATA_HOVER = 0.25  # s of silent navdata: hover
NAVDATA_LAND = 2.0  # s of silent navdata: land
# demo + phys_measures (the accelerometer, for the lander's wind estimate)
NAVDATA_OPTIONS = 1 << codec.TAG_DEMO | 1 << codec.TAG_PHYS_MEASURES
SESSION = ("4d4c4e44", "4d4c5052", "4d4c4150")  # CONFIG_IDS: session, profile, application


class ARDroneError(RuntimeError):
    """The drone did not answer as the protocol says."""


def limit_config(limits: Limits) -> list[tuple[str, str]]:
    """The AR.Drone configuration keys of ``limits`` (PCMD fractions are of these)."""
    return [("control:euler_angle_max", f"{limits.tilt_max:.4f}"),
            ("control:control_vz_max", f"{round(1000 * limits.vz_max)}"),
            ("control:control_yaw", f"{limits.yaw_rate_max:.4f}"),
            ("control:altitude_max", f"{round(1000 * limits.altitude_max)}")]


class ARDroneClient(LinkHealth):
    """The link to one drone at ``address``.  Times are seconds of :meth:`now` (monotonic,
    from the client's creation)."""

    def __init__(self, address: str = "192.168.1.1", *, period: float = 0.03,
                 video: bool = True, camera: CameraModel = AR_DRONE2_BOTTOM,
                 video_latency: float = 0.075, video_channel: int = 1, detector=None):
        self.address, self.period, self.video = address, period, video
        self.camera, self.video_latency, self.video_channel = camera, video_latency, video_channel
        self._t0 = time.monotonic()
        self.limits = Limits()
        self._fault: str | None = None
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        # navdata
        self._nav: Navdata | None = None
        self._nav_t = -math.inf  # arrival of the latest packet
        self._nav_gate = SequenceGate(32)
        self.bounds = NavdataBounds()
        self.rejected: dict[str, int] = {}  # what the gates dropped, by reason
        self._packets = 0  # navdata packets taken
        self._prev_yaw: tuple[float, float] | None = None  # (t, yaw) of the last demo sample
        self.state_bits = 0
        self._nav_event = threading.Condition(self._lock)
        self.navdata_times: deque[float] = deque(maxlen=600)  # arrivals, for the rate check
        # commands
        self._seq = 0
        self._oneshots: list[codec.ATCommand] = []
        self._command = Command()
        self._command_t = -math.inf
        self._hover = True
        self._takeoff = False
        self._emergency_pulses = 0
        self.sent: deque[tuple[float, str]] = deque(maxlen=100000)  # (time, "pcmd"/"hover")
        self.safety: list[tuple[float, str]] = []  # the sender's own stops
        self._safety_state: str | None = None
        # video: decoded frames -> fixes (the camera interface), and the latency bookkeeping
        self.feed = VideoFixes(detector, self.now, video_latency)

    def now(self) -> float:
        return time.monotonic() - self._t0

    # --- life ------------------------------------------------------------------------------
    def connect(self, timeout: float = 3.0) -> "ARDroneClient":
        """Open the sockets, run the navdata handshake and start the sender."""
        bind = "127.0.0.1" if self.address.startswith("127.") else ""
        try:
            self._nav_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._nav_sock.bind((bind, 0))
            self._nav_sock.settimeout(RETRIGGER_AFTER)
            self._at_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        except OSError as exc:
            raise ARDroneError(f"cannot open the sockets: {exc}") from None
        for target in (self._run_navdata, self._run_sender):
            th = threading.Thread(target=target, name=f"ardrone-{target.__name__}", daemon=True)
            th.start()
            self._threads.append(th)
        deadline = time.monotonic() + timeout
        with self._lock:
            while self._packets == 0:
                left = deadline - time.monotonic()
                if left <= 0:
                    self.close()
                    raise ARDroneError(f"no navdata from {self.address}:{NAVDATA_PORT} within "
                                       f"{timeout:g} s (is this the drone's Wi-Fi?)")
                self._nav_event.wait(left)
        if not self.state_bits & DEMO_BIT:
            self.configure("general:navdata_demo", "TRUE", ids=False)
        self.configure("general:navdata_options", str(NAVDATA_OPTIONS))
        with self._lock:
            while self._nav is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    self.close()
                    raise ARDroneError("the drone acknowledged navdata_demo but sends no demo "
                                       "navdata")
                self._nav_event.wait(left)
        return self

    def setup(self, limits: Limits, timeout: float = 1.0) -> None:
        """Set the limits and select the bottom camera, then start the video."""
        for key, value in limit_config(limits):
            self.configure(key, value, timeout=timeout)
        self.limits = limits
        if self.video:
            self.configure("video:video_channel", str(self.video_channel), timeout=timeout)
            th = threading.Thread(target=self._run_video, name="ardrone-video", daemon=True)
            th.start()
            self._threads.append(th)

    def close(self) -> None:
        self._stop.set()
        self._wake.set()
        self._join_threads()
        for name in ("_nav_sock", "_at_sock", "_vid_sock"):
            s = getattr(self, name, None)
            if s is not None:
                s.close()

    # --- configuration ---------------------------------------------------------------------
    def _queue(self, *commands) -> None:
        with self._lock:
            self._oneshots.extend(commands)
        self._wake.set()

    def _wait_bit(self, bit: int, on: bool, deadline: float) -> bool:
        with self._lock:
            while bool(self.state_bits & bit) != on:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._nav_event.wait(left)
        return True

    def configure(self, key: str, value: str, timeout: float = 0.5, ids: bool = True) -> None:
        """``AT*CONFIG`` (after ``AT*CONFIG_IDS``), wait for the ACK bit, ``AT*CTRL=5``,
        wait for it to clear."""
        deadline = time.monotonic() + timeout
        cmds = [codec.ATCommand("CONFIG_IDS", 0, SESSION)] if ids else []
        self._queue(*cmds, codec.ATCommand("CONFIG", 0, (key, value)))
        if not self._wait_bit(ACK_BIT, True, deadline):
            raise ARDroneError(f"the drone did not acknowledge {key}={value} within "
                               f"{timeout:g} s")
        self._queue(codec.ATCommand("CTRL", 0, (5, 0)))
        if not self._wait_bit(ACK_BIT, False, deadline + timeout):
            raise ARDroneError(f"the drone kept the ACK bit of {key} after CTRL 5")

    # --- flight ------------------------------------------------------------------------------
    def flat_trim(self) -> None:
        self._queue(codec.ATCommand("FTRIM", 0))

    def takeoff(self) -> None:
        with self._lock:
            self._takeoff, self._hover = True, True
        self._wake.set()

    def land(self) -> None:
        with self._lock:
            self._takeoff, self._hover = False, True
        self._wake.set()

    def hover(self) -> None:
        with self._lock:
            self._hover = True
        self._wake.set()

    def emergency(self) -> None:
        """Cut the motors (a few REF datagrams with the emergency bit: its rising edge)."""
        with self._lock:
            self._takeoff, self._emergency_pulses = False, 5
        self._wake.set()

    # --- the Vehicle protocol ----------------------------------------------------------------
    def navdata(self) -> Navdata:
        with self._lock:
            if self._nav is None:
                raise ARDroneError("no navdata yet")
            return self._nav

    @property
    def navdata_age(self) -> float:
        return self.now() - self._nav_t

    def send(self, command: Command) -> None:
        """Fly ``command`` (SI) from now on; the sender sends it at once.  A command that is
        not finite is not flown: the drone hovers (counted in :attr:`rejected`)."""
        if not finite_command(command):
            self._reject("command: not finite")
            self.hover()
            return
        with self._lock:
            self._command, self._command_t, self._hover = command, self.now(), False
        self.feed.commanded()
        self._wake.set()

    # --- threads -----------------------------------------------------------------------------
    def _run_navdata(self) -> None:
        target = (self.address, NAVDATA_PORT)
        sock = self._nav_sock
        while not self._stop.is_set():
            if self.now() - self._nav_t > RETRIGGER_AFTER:
                try:
                    sock.sendto(TRIGGER, target)
                except OSError:
                    pass
            try:
                data, addr = sock.recvfrom(4096)
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                if self._stop.is_set():
                    return
                time.sleep(RETRIGGER_AFTER)
                continue
            self.take_navdata(data, addr, self.now())

    def take_navdata(self, data: bytes, addr, t: float) -> bool:
        """One navdata datagram from ``addr`` at ``t`` through the gates: taken (True) or
        dropped and counted in :attr:`rejected`, by reason."""
        if addr[0] != self.address:
            self._reject("navdata: from another host")
            return False
        try:
            packet = codec.decode_navdata(data)
        except codec.CodecError:
            self._reject("navdata: malformed")
            return False
        with self._lock:
            d, nav, prev = packet.demo, None, self._prev_yaw
            if d is not None:
                rate = 0.0
                if prev is not None and t - prev[0] > 1e-3:
                    rate = wrap_angle(d.yaw - prev[1]) / (t - prev[0])
                nav = Navdata(t, d.pitch, d.roll, d.yaw, d.velocity_body, d.vz,
                              d.altitude, rate, d.control_state, d.battery, packet.accel)
                bad = self.bounds.violation(nav)
                if bad is not None:  # (before the sequence: an absurd packet moves nothing)
                    self._reject(f"navdata: {bad} out of bounds")
                    return False
            if not self._nav_gate.accept(packet.sequence):
                self._reject("navdata: late, repeated or a jump")
                return False
            if nav is not None:
                self._prev_yaw = (t, d.yaw)
                self._nav = nav
            self._packets += 1
            self.state_bits = packet.state
            self._nav_t = t
            self.navdata_times.append(t)
            self._nav_event.notify_all()
        return True

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq

    def _run_sender(self) -> None:
        target = (self.address, AT_PORT)
        last = -math.inf
        while not self._stop.is_set():
            # a keep-alive every period; while a loop sends commands, its own rhythm (a
            # keep-alive only when it misses a step by half a period)
            driven = self.now() - self._command_t < 2 * self.period
            interval = 1.5 * self.period if driven else self.period
            self._wake.wait(max(0.0, last + interval - self.now()))
            self._wake.clear()
            if self._stop.is_set():
                return
            now = self.now()
            fresh_cmd = now - self._command_t <= STALE_COMMAND
            with self._lock:
                age = now - self._nav_t
                stop = None
                if self._nav is not None and age > NAVDATA_LAND:
                    stop = "land"
                    self._takeoff, self._hover = False, True
                    self.fault = self.fault or f"navdata silent for {NAVDATA_LAND:g} s: landing"
                elif self._nav is not None and age > NAVDATA_HOVER:
                    stop = "hover"
                if stop != self._safety_state:
                    self._safety_state = stop
                    if stop is not None:
                        self.safety.append((now, stop))
                cmds = [c._replace(seq=self._next_seq()) for c in self._oneshots]
                self._oneshots = []
                emergency = self._emergency_pulses > 0
                if emergency:
                    self._emergency_pulses -= 1
                cmds.append(codec.ref(self._next_seq(), takeoff=self._takeoff,
                                      emergency=emergency))
                hover = self._hover or stop is not None or not fresh_cmd
                pcmd = None
                if not hover:
                    c, lim = self._command, self.limits
                    try:
                        fr = units.command_to_pcmd(c.pitch, c.roll, c.vz, c.yaw_rate,
                                                   tilt_max=lim.tilt_max, vz_max=lim.vz_max,
                                                   yaw_rate_max=lim.yaw_rate_max)
                        pcmd = codec.pcmd(self._next_seq(), *(float(v) for v in fr))
                    except (codec.CodecError, ValueError) as exc:  # (hover this round)
                        self._reject(f"command: {exc}")
                        hover = True
                cmds.append(pcmd if pcmd is not None else codec.pcmd(
                    self._next_seq(), 0.0, 0.0, 0.0, 0.0, progressive=False))
                if self.state_bits & COM_WATCHDOG_BIT:
                    cmds.append(codec.comwdg(self._next_seq()))
            try:
                for datagram in codec.pack_datagrams(cmds):
                    self._at_sock.sendto(datagram, target)
            except OSError:
                pass
            except codec.CodecError as exc:  # (a value the protocol cannot carry: next round)
                self._reject(f"AT: {exc}")
            sent = self.now()
            last = sent
            self.sent.append((sent, "hover" if hover else "pcmd"))
            self.feed.sent(None if hover else sent)

    def _run_video(self) -> None:
        from ..vision.detect import FiducialDetector

        if self.feed.detector is None:
            self.feed.detector = FiducialDetector(self.camera)
        decoder = None
        while not self._stop.is_set():
            if decoder is None:
                try:
                    self._vid_sock = socket.create_connection((self.address, VIDEO_PORT), 1.0)
                    self._vid_sock.settimeout(0.2)
                except OSError:
                    self._stop.wait(0.5)
                    continue
                decoder, stream = H264Decoder(), codec.PaVEStream()
            try:
                data = self._vid_sock.recv(65536)
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                data = b""
            arrival = self.now()
            try:
                frames = stream.feed(data) if data else None
            except codec.CodecError:
                frames = None
            if frames is None:  # closed or out of sync: reconnect
                self._vid_sock.close()
                decoder = None
                continue
            for head, payload in frames:
                for img in decoder.decode(payload, keyframe=head.frame_type == 1):
                    self.feed.frame(img[:head.display_height or img.shape[0]], arrival)

    # --- what the drone says -----------------------------------------------------------------
    @property
    def emergency_state(self) -> bool:
        return bool(self.state_bits & EMERGENCY_BIT)

    @property
    def control_state(self) -> ControlState | None:
        return None if self._nav is None else self._nav.control_state
