"""What the vehicle emulators share: loopback-only addresses, the heliport's jam events, and
the camera served over TCP (frames rendered from the truth, H.264-encoded, sent a latency after
their capture; the AR.Drone and MAVLink emulators differ only in how a frame is framed on the
wire: PaVE, or a bare Annex-B stream).

The camera runs on its own clock: each frame is captured on schedule (:func:`~mpc_landing.world.
camera.render_view` of a snapshot of the world), encoded with libx264 (zero latency, an IDR each
second, an IDR first on each new connection) and queued for sending ``latency`` after its
capture; a frame the renderer cannot make in time is skipped, as a loaded drone drops frames.
"""

from __future__ import annotations

import ipaddress
import json
import queue
import socket
import threading
import time
from fractions import Fraction

import numpy as np

WIDTH, HEIGHT = 640, 360


class EmulatorError(RuntimeError):
    pass


def check_loopback(address: str) -> str:
    try:
        ip = ipaddress.ip_address(address)
    except ValueError:
        raise EmulatorError(f"address {address!r} is not an IPv4 address") from None
    if not ip.is_loopback:
        raise EmulatorError(f"address {address}: the emulator serves loopback addresses "
                            f"only (127.0.0.0/8)")
    return address


def datagrams(sock: socket.socket, stop: threading.Event, size: int):
    """The datagrams ``(data, address)`` that ``sock`` receives, until ``stop`` is set (checked
    at each of the socket's timeouts) or the socket is closed."""
    while not stop.is_set():
        try:
            yield sock.recvfrom(size)
        except (TimeoutError, socket.timeout):
            continue
        except OSError:
            return


def touchdown_event(t: float, td) -> dict:
    """The event of a touchdown (:class:`~mpc_landing.world.world.Touchdown`) at ``t`` (s)."""
    return {"event": "touchdown", "t": round(t, 3), **td._asdict()}


class EventHeliport:
    """The heliport hardware as the emulated world sees it: a not-centred touchdown's jam is
    reported as an event (a rehearsal passes it on to the simulated MCU's servos)."""

    def __init__(self, on_event):
        self.on_event = on_event

    def jam(self, flap: int) -> None:
        self.on_event({"event": "jam", "flap": int(flap)})


class EmulatorBase:
    """The life of an emulator: its threads, its sockets (named by ``SOCKETS``), its camera
    server; ``stop`` ends them all, and ``with`` starts and stops it."""

    SOCKETS: tuple[str, ...] = ()

    def __init__(self):
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._video: VideoServer | None = None
        self.failure: str | None = None  # a thread that ended on an error, and why

    def _run_threads(self, *targets) -> None:
        for target in targets:
            th = threading.Thread(target=self._guarded, args=(target,), daemon=True,
                                  name=f"{type(self).__name__}-{target.__name__}")
            th.start()
            self._threads.append(th)

    def _paced(self, period: float):
        """The world's step numbers ``k`` = 1, 2, ..., each ``period`` s of wall time after the
        one before, until :meth:`stop`; a machine so starved that a step is 0.5 s late
        starts the count again (k = 0) rather than run to catch up."""
        t0, k = time.monotonic(), 0
        while not self._stop.is_set():
            k += 1
            delay = t0 + k * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.5:
                t0, k = time.monotonic(), 0
            yield k

    def _guarded(self, target) -> None:
        """Run one of the emulator's threads; an error that ends it is kept in
        :attr:`failure` (the serving process then exits non-zero: never an emulator that
        looks alive and ignores its commands)."""
        try:
            target()
        except Exception as exc:  # noqa: BLE001 - reported, the process ends on it
            if self.failure is None:
                self.failure = f"{target.__name__.lstrip('_')} thread: {type(exc).__name__}: {exc}"

    def _close_sockets(self) -> None:
        for name in self.SOCKETS:
            s = getattr(self, name, None)
            if s is not None:
                s.close()

    def stop(self) -> None:
        self._stop.set()
        if self._video is not None:
            self._video.stop()
        for th in self._threads:
            th.join(timeout=2.0)
        self._close_sockets()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def frames_sent(self) -> int:
        return 0 if self._video is None else self._video.frames_sent


class H264Encoder:
    """BGR frames -> H.264 access units (libx264, zero latency, an IDR every ``gop``)."""

    def __init__(self, fps: float, gop: int = 15):
        import av

        self._av = av
        enc = av.CodecContext.create("libx264", "w")
        enc.width, enc.height, enc.pix_fmt = WIDTH, HEIGHT, "yuv420p"
        enc.time_base = Fraction(1, 1000)
        enc.framerate = Fraction(round(fps * 1000), 1000)
        enc.options = {"preset": "ultrafast", "tune": "zerolatency", "g": str(gop),
                       "bf": "0"}
        self.enc, self._pts = enc, 0

    def encode(self, image: np.ndarray, t_ms: int) -> list[tuple[bytes, bool]]:
        frame = self._av.VideoFrame.from_ndarray(image, format="bgr24").reformat(
            format="yuv420p")
        frame.pts = self._pts = max(self._pts + 1, t_ms)
        return [(bytes(p), bool(p.is_keyframe)) for p in self.enc.encode(frame)]


class VideoServer:
    """Serve the camera on the listening TCP socket ``sock`` (one client at a time).

    ``snapshot()`` returns ``(t, camera pose, pad xy, pad yaw, pad top)`` under the world's
    lock; ``wrap(payload, keyframe, t, number)`` frames one access unit for the wire;
    ``muted()`` is true while nothing may go out (an unplugged link)."""

    def __init__(self, sock: socket.socket, snapshot, wrap, fps: float, latency: float,
                 lighting, speed: float = 1.0, noise_std: float = 2.0, seed: int = 0,
                 muted=lambda: False):
        self.sock, self.snapshot, self.wrap, self.muted = sock, snapshot, wrap, muted
        self.period, self.latency, self.speed = 1.0 / fps, latency, speed
        self.lighting, self._noise = lighting, noise_std
        self._rng = np.random.default_rng(seed)
        self.frames_sent = 0
        self._stream = -1  # the connection's number (-1: none yet)
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    def start(self) -> "VideoServer":
        outbox: queue.Queue = queue.Queue()
        for target, args in ((self._capture, (outbox,)), (self._send, (outbox,))):
            th = threading.Thread(target=target, args=args, daemon=True,
                                  name=f"video-{target.__name__}")
            th.start()
            self._threads.append(th)
        return self

    def stop(self) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(timeout=2.0)

    def _capture(self, outbox) -> None:
        from ..camera import render_view

        blank = np.full((HEIGHT, WIDTH, 3), 90, np.uint8)  # (the floor beyond the renderer)
        encoder, stream = None, -1
        period = self.period / self.speed
        due = time.monotonic()
        while not self._stop.is_set():
            wait = due - time.monotonic()
            if wait > 0 and self._stop.wait(wait):
                break
            wall = time.monotonic()
            due = max(due + period, wall - period / 2)
            if self._stream != stream:  # a new connection: a new stream, an IDR first
                stream, encoder = self._stream, H264Encoder(1.0 / self.period)
            if stream < 0:
                continue
            t, pose, pad_xy, pad_yaw, pad_top = self.snapshot()
            img = render_view(pose, pad_xy, pad_yaw, pad_top, self.lighting, self._noise,
                              self._rng)
            units = encoder.encode(blank if img is None else img, int(1000 * t))
            outbox.put((wall + self.latency / self.speed, stream, t, units))
        outbox.put(None)

    def _send(self, outbox) -> None:
        """Accept the video client; send each queued frame at its time."""
        conn, number = None, 0
        while not self._stop.is_set():
            if conn is None:
                try:
                    conn, _ = self.sock.accept()
                except (TimeoutError, socket.timeout):
                    continue
                except OSError:
                    return
                conn.settimeout(1.0)
                self._stream += 1
                continue
            try:
                item = outbox.get(timeout=0.1)
            except queue.Empty:
                continue
            if item is None:
                break
            at, stream, t, units = item
            if stream != self._stream:
                continue  # encoded for a closed connection
            wait = at - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            try:
                for payload, key in units:
                    number += 1
                    if not self.muted():
                        conn.sendall(self.wrap(payload, key, t, number))
                        self.frames_sent += 1
            except OSError:
                conn.close()
                conn = None
        if conn is not None:
            conn.close()


ROBOT_PORT = 5601


class RobotOdometryServer:
    """The ground robot's odometry link, emulated: a client subscribes by sending any datagram
    to ``address:5601``; each message of ``odometry`` (a :class:`~mpc_landing.world.odometry.
    SimRobotOdometry`: its rate, latency and noise) then goes to it as a JSON datagram
    ``{"t": measured, "sent": now, "velocity": [vx, vy]}`` (world time, s; m/s, world ENU).
    :meth:`poll` is called from the emulator's world clock."""

    def __init__(self, sock: socket.socket, odometry, muted=lambda: False):
        self.sock, self.odometry, self.muted = sock, odometry, muted
        self.client: tuple[str, int] | None = None
        self.sent = 0

    def poll(self, t: float) -> None:
        try:
            while True:
                _, self.client = self.sock.recvfrom(64)
        except (BlockingIOError, OSError):
            pass
        for m in self.odometry.messages(t):
            if self.client is None or self.muted():
                continue
            data = json.dumps({"t": round(m.t, 4), "sent": round(t, 4),
                               "velocity": [m.velocity[0], m.velocity[1]]}).encode()
            try:
                self.sock.sendto(data, self.client)
                self.sent += 1
            except OSError:
                pass


def robot_report(world, rng: np.random.Generator):
    """The cooperative robot's report now (:class:`~mpc_landing.world.world.PadPrior`): where
    the pad is from the drone (pad - drone, world, with the prior's error: 0.3 m per axis) and
    its velocity.  A rehearsal asks for it when the landing starts (a live robot reports all
    along; the prior the world drew at t = 0 is stale once the pad moves)."""
    from ..world import PadPrior

    pad, p = world.pad, world.state.position
    e = rng.normal(0.0, 0.3, 2)
    return PadPrior((float(pad.position[0] - p[0] + e[0]), float(pad.position[1] - p[1] + e[1])),
                    (float(pad.velocity[0]), float(pad.velocity[1])))
