"""The AR.Drone 2.0 protocol in front of an :class:`~.drone.EmulatedDrone`, on loopback.

UDP 5556 takes AT commands, UDP 5554 takes the navdata trigger and sends navdata back from
port 5554 to the port the trigger came from (15 Hz, every other plant step), TCP 5555 sends
the bottom camera: each frame rendered from the truth (:func:`~mpc_landing.sim.camera.
render_view`), encoded as H.264 with PyAV (libx264, an IDR each second) behind a 64-byte PaVE
header, sent ``camera_latency`` after its capture (the drone's video pipeline).  The world
runs in wall time on its own thread; faults are injected by :attr:`unplugged` (nothing in or
out: the Wi-Fi is gone) and :attr:`navdata_silent` (commands in, no navdata out).

Only loopback addresses are served (tests and rehearsals never reach a real drone's network).
"""

from __future__ import annotations

import ipaddress
import queue
import socket
import threading
import time
from fractions import Fraction

import numpy as np

from . import codec
from .drone import EmulatedDrone

NAVDATA_PORT, VIDEO_PORT, AT_PORT = 5554, 5555, 5556
NAVDATA_EVERY = 2  # plant steps per navdata packet (demo mode: ~15 Hz)
WIDTH, HEIGHT, ENCODED_HEIGHT = 640, 360, 368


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


class EventHeliport:
    """The heliport hardware as the emulated world sees it: a not-centred touchdown's jam is
    reported as an event (a rehearsal passes it on to the simulated MCU's servos)."""

    def __init__(self, on_event):
        self.on_event = on_event

    def jam(self, flap: int) -> None:
        self.on_event({"event": "jam", "flap": int(flap)})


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


class DroneEmulator:
    """Serve ``drone`` on ``address`` (ports 5554-5556) in wall time x ``speed``."""

    def __init__(self, drone: EmulatedDrone, address: str = "127.0.0.2", video: bool = True,
                 speed: float = 1.0, on_event=None, noise_std: float = 2.0, seed: int = 0):
        self.drone, self.address = drone, check_loopback(address)
        self.video, self.speed = video, speed
        self.on_event = on_event or (lambda event: None)
        self.unplugged = False
        self.navdata_silent = False
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._client: tuple[str, int] | None = None  # where navdata goes
        self._noise, self._rng = noise_std, np.random.default_rng(seed)
        sc = drone.scenario
        self.frame_period = 1.0 / sc.frame_rate
        self.video_latency = sc.camera_latency
        self.commands_received = 0
        self.bad_datagrams = 0
        self.frames_sent = 0
        self._touchdown_reported = False
        self._video_stream = -1  # the video connection's number (-1: none yet)

    # --- life ----------------------------------------------------------------------------
    def start(self) -> "DroneEmulator":
        a = self.address
        try:
            self._nav = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._nav.bind((a, NAVDATA_PORT))
            self._at = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._at.bind((a, AT_PORT))
            if self.video:
                self._vid = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                self._vid.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self._vid.bind((a, VIDEO_PORT))
                self._vid.listen(1)
        except OSError as exc:
            self._close_sockets()
            raise EmulatorError(f"cannot serve on {a}: {exc.strerror or exc}") from None
        for s in (self._nav, self._at, getattr(self, "_vid", None)):
            if s is not None:
                s.settimeout(0.1)
        targets = [self._run_world, self._run_at, self._run_trigger]
        if self.video:
            targets.append(self._run_video)
        for target in targets:
            th = threading.Thread(target=target, name=f"emulator-{target.__name__}",
                                  daemon=True)
            th.start()
            self._threads.append(th)
        return self

    def _close_sockets(self) -> None:
        for name in ("_nav", "_at", "_vid"):
            s = getattr(self, name, None)
            if s is not None:
                s.close()

    def stop(self) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(timeout=2.0)
        self._close_sockets()

    def __enter__(self) -> "DroneEmulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # --- the world's clock ---------------------------------------------------------------
    def _run_world(self) -> None:
        d = self.drone
        period = d.dt / self.speed
        t0, k = time.monotonic(), 0
        last_state = d.state
        while not self._stop.is_set():
            k += 1
            delay = t0 + k * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.5:  # starved (a loaded machine): do not run to catch up
                t0, k = time.monotonic(), 0
            with self.lock:
                d.step()
                packet = d.navdata_packet() if k % NAVDATA_EVERY == 0 else None
                state, td = d.state, d.world.touchdown
            if state != last_state:
                last_state = state
                self.on_event({"event": "state", "t": round(d.t, 3), "state": state.name})
            if td is not None and not self._touchdown_reported:
                self._touchdown_reported = True
                self.on_event({"event": "touchdown", "t": round(d.t, 3), "x": td.x, "y": td.y,
                               "yaw": td.yaw, "centred": td.centred, "speed": td.speed,
                               "sink": td.sink, "tilt": td.tilt})
            if packet is not None and self._client is not None and not (
                    self.unplugged or self.navdata_silent):
                try:
                    self._nav.sendto(packet, self._client)
                except OSError:
                    pass

    # --- UDP -----------------------------------------------------------------------------
    def _run_at(self) -> None:
        while not self._stop.is_set():
            try:
                data, _ = self._at.recvfrom(4096)
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                return
            if self.unplugged:
                continue
            try:
                commands = codec.decode_at(data)
            except codec.CodecError:
                self.bad_datagrams += 1
                continue
            with self.lock:
                self.drone.receive(commands, self.drone.t)
                self.commands_received += len(commands)

    def _run_trigger(self) -> None:
        while not self._stop.is_set():
            try:
                _, addr = self._nav.recvfrom(64)
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                return
            if not self.unplugged:
                self._client = addr

    # --- video ---------------------------------------------------------------------------
    def _run_video(self) -> None:
        """The camera's own clock: capture on schedule, render, encode, and queue each frame
        for sending ``camera_latency`` after its capture (a frame the renderer cannot make in
        time is skipped, as a loaded drone drops frames)."""
        from ...sim.camera import render_view
        from ...vision.render import Lighting

        light = self.drone.scenario.lighting
        lighting = Lighting(**light) if light else Lighting()
        blank = np.full((HEIGHT, WIDTH, 3), 90, np.uint8)  # (the floor beyond the renderer)
        outbox: queue.Queue = queue.Queue()
        sender = threading.Thread(target=self._send_video, args=(outbox,), daemon=True,
                                  name="emulator-video-send")
        sender.start()
        encoder, stream = None, -1
        period = self.frame_period / self.speed
        due = time.monotonic()
        while not self._stop.is_set():
            wait = due - time.monotonic()
            if wait > 0 and self._stop.wait(wait):
                break
            wall = time.monotonic()
            due = max(due + period, wall - period / 2)
            if self._video_stream != stream:  # a new connection: a new stream, an IDR first
                stream, encoder = self._video_stream, H264Encoder(1.0 / self.frame_period)
            if stream < 0:
                continue
            with self.lock:
                w = self.drone.world
                t, pose = self.drone.t, w.camera_pose()
                pad_xy, pad_yaw, pad_top = tuple(w.pad.position), w.pad.yaw, w.pad_top
            img = render_view(pose, pad_xy, pad_yaw, pad_top, lighting, self._noise,
                              self._rng)
            units = encoder.encode(blank if img is None else img, int(1000 * t))
            outbox.put((wall + self.video_latency / self.speed, stream, t, units))
        outbox.put(None)
        sender.join(timeout=2.0)

    def _send_video(self, outbox) -> None:
        """Accept the video client; send each queued frame at its time."""
        conn, number = None, 0
        while not self._stop.is_set():
            if conn is None:
                try:
                    conn, _ = self._vid.accept()
                except (TimeoutError, socket.timeout):
                    continue
                except OSError:
                    return
                conn.settimeout(1.0)
                self._video_stream += 1
                continue
            try:
                item = outbox.get(timeout=0.1)
            except queue.Empty:
                continue
            if item is None:
                break
            at, stream, t, units = item
            if stream != self._video_stream:
                continue  # encoded for a closed connection
            wait = at - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            try:
                for payload, key in units:
                    number += 1
                    head = codec.PaVE(2, 4, 64, len(payload), WIDTH, ENCODED_HEIGHT, WIDTH,
                                      HEIGHT, number, int(1000 * t) & 0xFFFFFFFF,
                                      1 if key else 3)
                    if not self.unplugged:
                        conn.sendall(codec.encode_pave(head, payload))
                        self.frames_sent += 1
            except OSError:
                conn.close()
                conn = None
        if conn is not None:
            conn.close()
