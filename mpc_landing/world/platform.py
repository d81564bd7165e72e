"""Motion of the ground robot that carries the heliport.

Each profile is a pure function of time, ``state(t) -> PlatformState``, in closed form (no
integration error, no hidden state), so the pad can be predicted exactly by a test and sampled
at any rate by the closed loop.  World frame REP-103, SI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


class PlatformState(NamedTuple):
    """Pose and velocity of the heliport (world frame)."""

    t: float  # s
    position: tuple[float, float]  # m, world x, y of the pad centre
    yaw: float  # rad, heading of the pad's x axis
    velocity: tuple[float, float]  # m/s, world frame
    yaw_rate: float  # rad/s


def started(profile, start: float | None, t: float) -> PlatformState:
    """``profile``'s state at time ``t`` when it starts at ``start`` (None: not yet):
    standing where it begins until then."""
    if start is None or t < start:
        return profile.state(0.0)._replace(t=t, velocity=(0.0, 0.0), yaw_rate=0.0)
    return profile.state(t - start)._replace(t=t)


@dataclass(frozen=True)
class SpeedProfile:
    """Straight-line motion along ``yaw`` with a piecewise-linear speed ``v(t)``.

    ``times`` (s, strictly increasing, first 0) and ``speeds`` (m/s) are the breakpoints; the
    speed is held at its last value after the last breakpoint.  Distance is the exact integral
    (trapezoids), so a piecewise-linear speed gives an exact position.
    """

    start: tuple[float, float] = (0.0, 0.0)  # m
    yaw: float = 0.0  # rad
    times: tuple[float, ...] = (0.0,)  # s
    speeds: tuple[float, ...] = (0.0,)  # m/s

    def __post_init__(self):
        t = np.asarray(self.times, dtype=float)
        if len(self.times) != len(self.speeds) or len(t) == 0:
            raise ValueError("times and speeds must be non-empty and of equal length")
        if t[0] != 0.0 or np.any(np.diff(t) <= 0):
            raise ValueError("times must start at 0 s and increase strictly")
        # the heading's direction, and the speed when it is constant (the fast path)
        object.__setattr__(self, "_dir", (math.cos(self.yaw), math.sin(self.yaw)))
        object.__setattr__(self, "_constant",
                           float(self.speeds[0]) if len(self.times) == 1 else None)

    def speed(self, t: float) -> float:
        if self._constant is not None:
            return self._constant
        return float(np.interp(t, self.times, self.speeds))

    def distance(self, t: float) -> float:
        if self._constant is not None:
            return self._constant * t
        times = np.asarray(self.times, dtype=float)
        speeds = np.asarray(self.speeds, dtype=float)
        k = int(np.searchsorted(times, t, side="right"))  # breakpoints <= t
        tt = np.append(times[:k], t)
        vv = np.append(speeds[:k], self.speed(t))
        return float(np.sum(0.5 * (vv[1:] + vv[:-1]) * np.diff(tt)))

    def state(self, t: float) -> PlatformState:
        c, s = self._dir
        d, v = self.distance(t), self.speed(t)
        return PlatformState(t, (self.start[0] + d * c, self.start[1] + d * s), self.yaw,
                             (v * c, v * s), 0.0)


def standing(start=(0.0, 0.0), yaw: float = 0.0) -> SpeedProfile:
    """The robot stands still."""
    return SpeedProfile(tuple(start), yaw)


def constant_velocity(speed: float, start=(0.0, 0.0), yaw: float = 0.0) -> SpeedProfile:
    """Constant speed (m/s) along ``yaw`` from t = 0."""
    return SpeedProfile(tuple(start), yaw, (0.0,), (float(speed),))


def accelerate_brake(cruise: float, accel: float, t_brake: float, decel: float | None = None,
                     start=(0.0, 0.0), yaw: float = 0.0) -> SpeedProfile:
    """Accelerate at ``accel`` (m/s^2) to ``cruise`` (m/s), brake at ``t_brake`` (s) to a stop."""
    if not (accel > 0 and cruise > 0):
        raise ValueError("accelerate_brake: cruise and accel must be > 0")
    decel = accel if decel is None else decel
    t_up = cruise / accel
    if t_brake < t_up:
        raise ValueError(f"accelerate_brake: t_brake must be >= {t_up:.3f} s (end of ramp)")
    times, speeds = [0.0, t_up], [0.0, cruise]
    if t_brake > t_up:
        times.append(t_brake)
        speeds.append(cruise)
    times.append(t_brake + cruise / decel)
    speeds.append(0.0)
    return SpeedProfile(tuple(start), yaw, tuple(times), tuple(speeds))


def stop_and_go(speed: float, go: float, stop: float, accel: float = 0.5,
                duration: float = 600.0, start=(0.0, 0.0), yaw: float = 0.0) -> SpeedProfile:
    """Repeated cycles: ramp up at ``accel``, drive ``go`` s, ramp down, stand ``stop`` s."""
    if not (speed > 0 and go > 0 and stop > 0 and accel > 0):
        raise ValueError("stop_and_go: speed, go, stop and accel must be > 0")
    ramp = speed / accel
    times, speeds, t = [0.0], [0.0], 0.0
    while t < duration:
        for dt_, v in ((ramp, speed), (go, speed), (ramp, 0.0), (stop, 0.0)):
            t += dt_
            times.append(t)
            speeds.append(v)
    return SpeedProfile(tuple(start), yaw, tuple(times), tuple(speeds))


@dataclass(frozen=True)
class ConstantTurn:
    """Constant speed (m/s) and constant yaw rate (rad/s): an arc in closed form."""

    speed: float
    yaw_rate: float
    start: tuple[float, float] = (0.0, 0.0)  # m
    yaw: float = 0.0  # rad, initial heading

    def state(self, t: float) -> PlatformState:
        v, w, psi0 = self.speed, self.yaw_rate, self.yaw
        psi = psi0 + w * t
        if abs(w) < 1e-12:
            ox, oy = v * t * math.cos(psi0), v * t * math.sin(psi0)
        else:
            ox = (v / w) * (math.sin(psi) - math.sin(psi0))
            oy = (v / w) * (math.cos(psi0) - math.cos(psi))
        return PlatformState(t, (self.start[0] + ox, self.start[1] + oy), psi,
                             (v * math.cos(psi), v * math.sin(psi)), w)


@dataclass(frozen=True)
class Waypoints:
    """Along a polyline of ``points`` (m, world) at ``speed`` (m/s), heading along each leg
    (turning on the spot at a corner); it stops at the last point."""

    points: tuple[tuple[float, float], ...]
    speed: float

    def __post_init__(self):
        if len(self.points) < 2 or not self.speed > 0:
            raise ValueError("waypoints: at least two points and a speed > 0")
        legs = [math.dist(a, b) for a, b in zip(self.points, self.points[1:])]
        if min(legs) <= 0:
            raise ValueError("waypoints: consecutive points must differ")
        object.__setattr__(self, "_ends", tuple(np.cumsum(legs)))

    def state(self, t: float) -> PlatformState:
        d = self.speed * max(t, 0.0)
        ends = self._ends
        i = min(int(np.searchsorted(ends, d, side="right")), len(ends) - 1)
        (ax, ay), (bx, by) = self.points[i], self.points[i + 1]
        leg = math.dist((ax, ay), (bx, by))
        psi = math.atan2(by - ay, bx - ax)
        if d >= ends[-1]:  # arrived: stands at the last point
            return PlatformState(t, (bx, by), psi, (0.0, 0.0), 0.0)
        s = (d - (ends[i] - leg)) / leg
        v = self.speed
        return PlatformState(t, (ax + s * (bx - ax), ay + s * (by - ay)), psi,
                             (v * math.cos(psi), v * math.sin(psi)), 0.0)
