"""Live video -> pad fixes, for the landing loop: the camera side of a live link.

:class:`VideoFixes` is what a video thread fills and the loop reads (the camera interface):
each decoded frame is stamped with its arrival, run through the fiducial detector, and kept
with the time its detection was done (the wall clock phase-locks on those, ``trial.WallClock``).
It also counts the latency from a frame's arrival to the first command sent after its fix
was handed out.  :class:`H264Decoder` turns H.264 access units into BGR images from the first
IDR frame on.  :class:`H264StreamCamera` is a bare Annex-B H.264 stream over TCP (a companion
computer's camera, the MAVLink emulator's); :class:`CaptureCamera` anything OpenCV opens (a
video device, a file, an RTSP/UDP URL).
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections import deque


class VideoFixes:
    """Frames in (:meth:`frame`, from a video thread), fixes out (:meth:`fixes`, the loop).
    Times are seconds of ``now``; a fix's time is its frame's arrival minus ``latency`` (the
    camera's capture-to-arrival delay)."""

    def __init__(self, detector, now, latency: float = 0.0):
        self.detector, self.now, self.latency = detector, now, latency
        self._lock = threading.Lock()
        self._ready = threading.Condition(self._lock)
        self._fixes: deque = deque(maxlen=64)
        self._done: deque[tuple[float, float]] = deque(maxlen=16)
        self._last_done_arrival = -math.inf
        self.frames_decoded = 0
        # (arrival, detection done) of the frames before the last fixes() call
        self.frame_times: list[tuple[float, float]] = []
        self.last_arrivals: list[float] = []  # arrivals of the frames of the last fixes()
        self._consumed: list[float] = []  # ... handed out, not yet commanded
        self._pending: list[float] = []  # ... commanded, not yet sent
        self.latencies: list[float] = []  # frame arrival -> the first command sent after it

    def frame(self, image, arrival: float) -> None:
        """A decoded frame that arrived at ``arrival``: detect, keep the fix if any."""
        self.frames_decoded += 1
        fix = self.detector.detect(image, arrival - self.latency)
        with self._lock:
            done = self.now()
            self._done.append((arrival, done))
            self._last_done_arrival = arrival
            if fix is not None:
                self._fixes.append((fix, arrival))
            self._ready.notify_all()

    def put(self, fix, arrival: float) -> None:
        """A fix detected elsewhere (a companion's own detector, a simulated camera) whose
        frame arrived at ``arrival``."""
        with self._lock:
            self.frames_decoded += 1
            self._done.append((arrival, arrival))
            self._last_done_arrival = arrival
            self._fixes.append((fix, arrival))
            self._ready.notify_all()

    # --- the camera interface --------------------------------------------------------------
    def fixes(self, t: float) -> tuple:
        """The fixes detected since the last call."""
        with self._lock:
            out = list(self._fixes)
            self._fixes.clear()
            self.frame_times = list(self._done)
            self._done.clear()
            self.last_arrivals = [a for _, a in out]
            self._consumed.extend(self.last_arrivals)
        return tuple(f for f, _ in out)

    def wait_frame(self, arrived_after: float, timeout: float) -> None:
        """Wait at most ``timeout`` s until a frame that arrived after ``arrived_after`` has
        been decoded and detected (at once if one has)."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while self._last_done_arrival <= arrived_after:
                left = deadline - time.monotonic()
                if left <= 0:
                    return
                self._ready.wait(left)

    # --- latency bookkeeping (the vehicle link calls these) --------------------------------
    def commanded(self) -> None:
        """A command was computed from the fixes handed out so far."""
        with self._lock:
            if self._consumed:
                self._pending, self._consumed = self._consumed, []

    def sent(self, t: float | None) -> None:
        """That command left at ``t`` (None: a hover went instead; those fixes were not
        flown)."""
        with self._lock:
            pending, self._pending = self._pending, []
        if t is not None:
            self.latencies.extend(t - a for a in pending)


class H264Decoder:
    """H.264 access units (or any cut of an Annex-B stream) -> BGR images, from the first
    IDR frame on (a decoder cannot start elsewhere); a decoding error waits for the next."""

    def __init__(self):
        import av

        self._av = av
        self._ctx = av.CodecContext.create("h264", "r")
        self.started = False

    def decode(self, data: bytes, keyframe: bool | None = None) -> list:
        """Images decoded from ``data``.  ``keyframe`` given: ``data`` is one whole access
        unit (the framing knows it, as PaVE does) and goes to the decoder as one packet, so its
        image comes out now, not when the next frame's bytes arrive (the parser can end an
        access unit only at the next start code: a frame period late).  Else ``data`` is any
        cut of an Annex-B stream and the parser finds the access units."""
        av = self._av
        if keyframe is not None:
            if not self.started:
                if not keyframe:
                    return []
                self.started = True
            try:
                return [f.to_ndarray(format="bgr24")
                        for f in self._ctx.decode(av.Packet(bytes(data)))]
            except av.error.FFmpegError:
                self.started = False
                return []
        try:
            images = []
            for packet in self._ctx.parse(data):
                if not self.started:
                    if not packet.is_keyframe:
                        continue
                    self.started = True
                images.extend(f.to_ndarray(format="bgr24") for f in self._ctx.decode(packet))
            return images
        except av.error.FFmpegError:
            self.started = False
            return []


class _ThreadedCamera:
    """A camera whose frames a thread reads; the camera interface is its :class:`VideoFixes`."""

    def __init__(self, detector, now, latency: float):
        self.video = VideoFixes(detector, now, latency)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self):
        self._thread = threading.Thread(target=self._run, daemon=True,
                                        name=type(self).__name__)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        raise NotImplementedError


class H264StreamCamera(_ThreadedCamera):
    """A bare Annex-B H.264 stream from ``(host, port)`` over TCP; reconnects when it drops."""

    def __init__(self, host: str, port: int, detector, now, latency: float = 0.0):
        super().__init__(detector, now, latency)
        self.host, self.port = host, port

    def _run(self) -> None:
        sock, decoder = None, None
        while not self._stop.is_set():
            if sock is None:
                try:
                    sock = socket.create_connection((self.host, self.port), 1.0)
                    sock.settimeout(0.2)
                except OSError:
                    self._stop.wait(0.5)
                    continue
                decoder = H264Decoder()
            try:
                data = sock.recv(65536)
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                data = b""
            if not data:  # closed: reconnect
                sock.close()
                sock = None
                continue
            arrival = self.video.now()
            for img in decoder.decode(data):
                self.video.frame(img, arrival)
        if sock is not None:
            sock.close()


class CaptureCamera(_ThreadedCamera):
    """Frames from whatever ``cv2.VideoCapture(source)`` opens: a device number, a file, an
    RTSP/UDP/HTTP URL.  Raises ``ValueError`` naming the source if it cannot be opened."""

    def __init__(self, source, detector, now, latency: float = 0.0):
        import cv2

        super().__init__(detector, now, latency)
        src = int(source) if isinstance(source, str) and source.isdigit() else source
        self._cap = cv2.VideoCapture(src)
        if not self._cap.isOpened():
            raise ValueError(f"camera {source!r}: OpenCV cannot open it")

    def _run(self) -> None:
        while not self._stop.is_set():
            ok, img = self._cap.read()
            if not ok:
                break
            self.video.frame(img, self.video.now())
        self._cap.release()
