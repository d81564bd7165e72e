"""The AR.Drone 2.0 protocol in front of an :class:`~.drone.EmulatedDrone`, on loopback.

UDP 5556 takes AT commands, UDP 5554 takes the navdata trigger and sends navdata back from
port 5554 to the port the trigger came from (15 Hz, every other plant step), TCP 5555 sends
the bottom camera: each frame rendered from the truth (:func:`~mpc_landing.world.camera.
render_view`), encoded as H.264 with PyAV (libx264, an IDR each second) behind a 64-byte PaVE
header, sent ``camera_latency`` after its capture (the drone's video pipeline).  The world
runs in wall time on its own thread; faults are injected by :attr:`unplugged` (nothing in or
out: the Wi-Fi is gone) and :attr:`navdata_silent` (commands in, no navdata out).

Only loopback addresses are served (tests and rehearsals never reach a real drone's network).
"""

from __future__ import annotations

import socket
import threading


from ...protocols import ardrone as codec
from ...protocols.ardrone import AT_PORT, NAVDATA_PORT, VIDEO_PORT
from .base import (HEIGHT, WIDTH, EmulatorBase, EmulatorError, VideoServer,
                         check_loopback, datagrams, touchdown_event)
from .drone import EmulatedDrone

NAVDATA_EVERY = 2  # plant steps per navdata packet (demo mode: ~15 Hz)
ENCODED_HEIGHT = 368  # (H.264 codes whole macroblocks: 360 rows in 368)


class DroneEmulator(EmulatorBase):
    """Serve ``drone`` on ``address`` (ports 5554-5556) in wall time x ``speed``."""

    SOCKETS = ("_nav", "_at", "_vid")

    def __init__(self, drone: EmulatedDrone, address: str = "127.0.0.2", video: bool = True,
                 speed: float = 1.0, on_event=None, noise_std: float = 2.0, seed: int = 0):
        super().__init__()
        self.drone, self.address = drone, check_loopback(address)
        self.video, self.speed = video, speed
        self.on_event = on_event or (lambda event: None)
        self.unplugged = False
        self.navdata_silent = False
        self.lock = threading.Lock()
        self._client: tuple[str, int] | None = None  # where navdata goes
        self._noise, self._seed = noise_std, seed
        sc = drone.scenario
        self.frame_period = 1.0 / sc.frame_rate
        self.video_latency = sc.camera_latency
        self.commands_received = 0
        self.bad_datagrams = 0
        self._touchdown_reported = False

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
        if self.video:
            from ...vision.render import Lighting

            light = self.drone.scenario.lighting
            self._video = VideoServer(self._vid, self._snapshot, self._pave,
                                      1.0 / self.frame_period, self.video_latency,
                                      Lighting(**light) if light else Lighting(), self.speed,
                                      self._noise, self._seed,
                                      muted=lambda: self.unplugged).start()
        self._run_threads(self._run_world, self._run_at, self._run_trigger)
        return self



    # --- the world's clock ---------------------------------------------------------------
    def _run_world(self) -> None:
        d = self.drone
        last_state = d.state
        for k in self._paced(d.dt / self.speed):
            with self.lock:
                d.step()
                packet = d.navdata_packet() if k % NAVDATA_EVERY == 0 else None
                state, td = d.state, d.world.touchdown
            if state != last_state:
                last_state = state
                self.on_event({"event": "state", "t": round(d.t, 3), "state": state.name})
            if td is not None and not self._touchdown_reported:
                self._touchdown_reported = True
                self.on_event(touchdown_event(d.t, td))
            if packet is not None and self._client is not None and not (
                    self.unplugged or self.navdata_silent):
                try:
                    self._nav.sendto(packet, self._client)
                except OSError:
                    pass

    # --- UDP -----------------------------------------------------------------------------
    def _run_at(self) -> None:
        for data, _ in datagrams(self._at, self._stop, 4096):
            if self.unplugged:
                continue
            try:
                commands = codec.decode_at(data)
            except codec.CodecError:
                self.bad_datagrams += 1
                continue
            with self.lock:
                self.drone.receive(commands, self.drone.t)  # (a bad command: ignored there)
                self.commands_received += len(commands)

    def _run_trigger(self) -> None:
        for _, addr in datagrams(self._nav, self._stop, 64):
            if not self.unplugged:
                self._client = addr

    # --- video ---------------------------------------------------------------------------
    def _snapshot(self):
        with self.lock:
            w = self.drone.world
            return (self.drone.t, w.camera_pose(), tuple(w.pad.position), w.pad.yaw,
                    w.pad_top)

    @staticmethod
    def _pave(payload: bytes, key: bool, t: float, number: int) -> bytes:
        head = codec.PaVE(2, 4, 64, len(payload), WIDTH, ENCODED_HEIGHT, WIDTH, HEIGHT,
                          number, int(1000 * t) & 0xFFFFFFFF, 1 if key else 3)
        return codec.encode_pave(head, payload)
