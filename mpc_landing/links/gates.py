"""What a link lets through to the lander: sequence numbers taken modulo their width
(:class:`~mpc_landing.protocols.sequence.SequenceGate`), and the plausibility of every navdata
field, bounded by what the vehicle itself can do.  Pure; each link counts what its gates drop
(``rejected``)."""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

from ..messages import Command, Navdata
from ..protocols.sequence import SequenceGate

__all__ = ["SequenceGate", "NavdataBounds", "MULTICOPTER", "finite_command", "LinkHealth"]


@dataclass(frozen=True)
class NavdataBounds:
    """Navdata beyond these is absurd for the vehicle and dropped (SI).  The AR.Drone 2.0's
    own limits set them: its firmware flies at most 30 deg of tilt (``euler_angle_max``
    0.52 rad), 2 m/s vertically (``control_vz_max``), 350 deg/s of yaw (``control_yaw``
    6.1 rad/s), about 5 m/s forward, and its ceiling is ``altitude_max`` <= 100 m; each bound
    leaves a margin for a gust or a bump above that."""

    tilt: float = math.pi / 2  # rad, |pitch|, |roll|: beyond, the vehicle is upside down
    yaw: float = math.pi + 1e-6  # rad, |yaw| (reported wrapped)
    speed: float = 15.0  # m/s, |body velocity| per axis (3x the AR.Drone's top speed)
    vz: float = 10.0  # m/s, |vertical speed| (5x its limit)
    altitude: tuple[float, float] = (-1.0, 100.0)  # m (its highest altitude_max)
    yaw_rate: float = 4.0 * math.pi  # rad/s, |yaw rate| (2x its 6.1 rad/s limit)
    accel: float = 50.0  # m/s^2, |horizontal specific force| per axis (5 g)

    def violation(self, nav: Navdata) -> str | None:
        """The first field of ``nav`` out of bounds (or not finite), named; None if none."""
        vx, vy = nav.velocity_body
        checks = (("pitch", nav.pitch, self.tilt), ("roll", nav.roll, self.tilt),
                  ("yaw", nav.yaw, self.yaw), ("velocity x", vx, self.speed),
                  ("velocity y", vy, self.speed), ("vertical speed", nav.vz, self.vz),
                  ("yaw rate", nav.yaw_rate, self.yaw_rate))
        for name, value, bound in checks:
            if not abs(value) <= bound:  # (NaN fails too)
                return name
        lo, hi = self.altitude
        if not lo <= nav.altitude <= hi:
            return "altitude"
        if not 0.0 <= nav.battery <= 1.0:
            return "battery"
        if nav.accel_body is not None and not all(abs(a) <= self.accel
                                                  for a in nav.accel_body):
            return "accelerometer"
        return None


# A PX4 / ArduPilot multicopter: PX4's MPC_XY_VEL_MAX tops at 20 m/s and MPC_Z_VEL_MAX_* at
# 8 m/s; the local frame's altitude is above home, and its origin may lie some way off.
MULTICOPTER = NavdataBounds(speed=30.0, vz=15.0, altitude=(-100.0, 1000.0))
LOCAL_POSITION_MAX = 10_000.0  # m, |x|, |y|, |z| of a local position


def finite_command(command: Command) -> bool:
    """Every field of ``command`` is a finite number."""
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in command)


class LinkHealth:
    """What each link keeps of its own health (a mixin; the link sets ``_fault``,
    ``rejected``, ``_threads`` and ``_stop``, and has ``connect`` and ``close``, which make it
    a context manager): what its gates dropped, by reason, and why the
    flight must end -- the link's own stop, or one of its threads that ended while it was not
    stopping (never a link that looks alive and ignores its commands)."""

    def _reject(self, why: str) -> None:
        self.rejected[why] = self.rejected.get(why, 0) + 1

    def _join_threads(self, timeout: float = 2.0) -> None:
        """Wait for the link's threads (after ``_stop`` is set), but not for the caller's."""
        for th in self._threads:
            if th is not threading.current_thread():
                th.join(timeout=timeout)

    def __enter__(self):
        return self.connect()

    def __exit__(self, *exc):
        self.close()

    @property
    def fault(self) -> str | None:
        if self._fault is None and self._threads and not self._stop.is_set():
            dead = [th.name for th in self._threads if not th.is_alive()]
            if dead:
                self._fault = f"the link's {', '.join(dead)} thread ended"
        return self._fault

    @fault.setter
    def fault(self, value: str | None) -> None:
        self._fault = value
