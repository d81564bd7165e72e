"""The ground robot's odometry link, live: JSON datagrams over UDP (the format of
:class:`~mpc_landing.world.emulators.base.RobotOdometryServer`; a robot's ROS bridge can send the
same).  Each datagram ``{"t": measured, "sent": sent, "velocity": [vx, vy]}`` (robot clock,
s; m/s, world ENU) becomes a :class:`~mpc_landing.onboard.lander.RobotOdometry` stamped on the
client's clock as ``arrival - (sent - t)`` (no clock synchronisation needed; the transit time
is the error).  A datagram that is not that, one from another host, or one with a speed over
:data:`ROBOT_SPEED_MAX` or a transit over :data:`TRANSIT_MAX` is counted and dropped."""

from __future__ import annotations

import json
import math
import socket
import threading
import time

from ..messages import RobotOdometry


ROBOT_SPEED_MAX = 10.0  # m/s per axis: a ground robot carrying a heliport drives far slower
TRANSIT_MAX = 10.0  # s between the measurement and its sending


class RobotLinkError(ValueError):
    pass


def decode(data: bytes) -> tuple[float, float, tuple[float, float]]:
    """``(t, sent, (vx, vy))`` of one datagram; :class:`RobotLinkError` naming the problem."""
    try:
        d = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        raise RobotLinkError("robot odometry: not a JSON datagram") from None
    if not isinstance(d, dict):
        raise RobotLinkError("robot odometry: not a JSON object")
    try:
        t, sent = float(d["t"]), float(d["sent"])
        vx, vy = (float(v) for v in d["velocity"])
    except (KeyError, TypeError, ValueError):
        raise RobotLinkError("robot odometry: want t, sent (s) and velocity [vx, vy] (m/s)") \
            from None
    if not all(math.isfinite(v) for v in (t, sent, vx, vy)) or sent < t:
        raise RobotLinkError("robot odometry: values must be finite, sent >= t")
    if sent - t > TRANSIT_MAX or max(abs(vx), abs(vy)) > ROBOT_SPEED_MAX:
        raise RobotLinkError(f"robot odometry: a transit over {TRANSIT_MAX:g} s or a speed "
                             f"over {ROBOT_SPEED_MAX:g} m/s")
    return t, sent, (vx, vy)


class RobotLink:
    """Subscribe at ``(host, port)`` and keep the messages until :meth:`messages`."""

    def __init__(self, host: str, port: int, now):
        self.host, self.port, self.now = host, port, now
        self.bad = 0
        self._lock = threading.Lock()
        self._inbox: list[RobotOdometry] = []
        self._stop = threading.Event()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1" if host.startswith("127.") else "", 0))
        self._sock.settimeout(0.1)
        self._thread = threading.Thread(target=self._run, daemon=True, name="robot-link")

    def start(self) -> "RobotLink":
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._sock.close()

    def messages(self, t: float) -> tuple[RobotOdometry, ...]:
        """The messages measured by ``t`` that arrived since the last call."""
        with self._lock:
            ready = tuple(m for m in self._inbox if m.t <= t)
            self._inbox = [m for m in self._inbox if m.t > t]
        return ready

    def _run(self) -> None:
        last_sub = -math.inf
        while not self._stop.is_set():
            if time.monotonic() - last_sub > 1.0:  # (re)subscribe each second
                last_sub = time.monotonic()
                try:
                    self._sock.sendto(b"subscribe", (self.host, self.port))
                except OSError:
                    pass
            try:
                data, addr = self._sock.recvfrom(4096)
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                return
            if addr[0] != self.host:  # (only the robot's own host is the robot)
                self.bad += 1
                continue
            arrival = self.now()
            try:
                t, sent, v = decode(data)
            except RobotLinkError:
                self.bad += 1
                continue
            with self._lock:
                self._inbox.append(RobotOdometry(arrival - (sent - t), v))
