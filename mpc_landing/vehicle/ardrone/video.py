"""The AR.Drone 2.0 video link in its own process: TCP 5555 -> PaVE frames -> H.264 (PyAV)
-> the fiducial detector.

Decoding and detection hold the interpreter lock for milliseconds at a time; in the control
process they would delay the loop's steps and the sender (measured: up to 4 ms of a step's
wake-up).  Here they run beside it, and the loop's process only receives small messages on a
pipe: ``("arrived", t)`` when a frame's last byte arrives (before decoding), then
``("frame", arrival, done, fix or None)``.  Times are ``time.monotonic() - t0`` (the monotonic
clock is the same in both processes).
"""

from __future__ import annotations

import socket
import time

from . import codec


def run(address: str, port: int, camera, detector: str, video_latency: float, t0: float,
        conn, stop) -> None:
    """The process's body: connect (retrying every 0.5 s), decode, detect, report."""
    import av

    from ...vision.detect import DETECTORS

    det = DETECTORS[detector](camera)

    def now():
        return time.monotonic() - t0

    sock = None
    while not stop.is_set():
        if sock is None:
            try:
                sock = socket.create_connection((address, port), 1.0)
                sock.settimeout(0.2)
            except OSError:
                stop.wait(0.5)
                continue
            decoder = av.CodecContext.create("h264", "r")
            stream, started = codec.PaVEStream(), False
        try:
            data = sock.recv(65536)
        except (TimeoutError, socket.timeout):
            continue
        except OSError:
            data = b""
        arrival = now()
        try:
            frames = stream.feed(data) if data else None
        except codec.CodecError:
            frames = None
        if frames is None:  # closed or out of sync: reconnect
            sock.close()
            sock = None
            continue
        if frames:
            conn.send(("arrived", arrival))
        for head, payload in frames:
            if not started and head.frame_type != 1:
                continue  # a decoder starts at an IDR frame
            started = True
            try:
                images = [f.to_ndarray(format="bgr24")
                          for p in decoder.parse(payload) for f in decoder.decode(p)]
            except av.error.FFmpegError:
                started = False
                continue
            for img in images:
                img = img[:head.display_height or img.shape[0]]
                fix = det.detect(img, arrival - video_latency)
                conn.send(("frame", arrival, now(), fix))
        if frames:
            conn.send(("idle", now()))
    if sock is not None:
        sock.close()
    conn.close()
