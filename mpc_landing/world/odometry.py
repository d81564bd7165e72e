"""The ground robot's odometry link: its velocity reported at ``rate`` Hz, ``latency`` s late,
with Gaussian noise (m/s per axis), from ``start`` (s) on; ``messages(t)`` returns those that
arrived by ``t``."""

from __future__ import annotations

import math

import numpy as np

from ..messages import RobotOdometry


class SimRobotOdometry:
    def __init__(self, robot, rate: float, latency: float, noise: float,
                 rng: np.random.Generator, start: float = 0.0):
        if not (rate >= 0 and latency >= 0 and noise >= 0):
            raise ValueError("robot odometry: rate, latency and noise must be >= 0")
        self.robot, self.latency, self.noise, self.rng = robot, latency, noise, rng
        self._period = 1.0 / rate if rate > 0 else math.inf
        self._next = start
        self._pending: list[tuple[float, RobotOdometry]] = []

    def messages(self, t: float) -> tuple[RobotOdometry, ...]:
        while self._next <= t + 1e-9:
            v = self.robot.state(self._next).velocity
            n = self.rng.standard_normal(2) * self.noise
            self._pending.append((self._next + self.latency, RobotOdometry(
                self._next, (float(v[0] + n[0]), float(v[1] + n[1])))))
            self._next += self._period
        if not self._pending or self._pending[0][0] > t + 1e-9:
            return ()
        ready = tuple(m for a, m in self._pending if a <= t + 1e-9)
        self._pending = [p for p in self._pending if p[0] > t + 1e-9]
        return ready
