"""The drone's height, the navdata altitude filtered with its vertical speed.

A scalar Kalman filter: between samples the height moves by the vertical speed (the two
samples' mean over the interval), a random walk of ``vz_std^2 dt`` per step; each sample's
altitude measures it with ``altitude_std``.  The AR.Drone's sonar altitude carries 1 cm of
white noise at 30 Hz, which the sequencer's cone floor and the MPC's height saw raw (S1's p95
109 -> 103 mm filtered, docs/results.md).  An altitude that is already a fusion (an
autopilot's EKF) is read as it is: ``altitude_std = 0``.

A sample whose altitude lies more than :attr:`GATE` sigmas off the prediction (the surface
under a sonar changed, an EKF reset), or one after a gap of more than :attr:`MAX_GAP`, restarts
the filter at it.
"""

from __future__ import annotations

import math


class HeightFilter:
    GATE = 5.0  # sigmas
    MAX_GAP = 0.5  # s

    def __init__(self, altitude_std: float, vz_std: float):
        for name, v in (("altitude_std", altitude_std), ("vz_std", vz_std)):
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and 0 <= v < math.inf):
                raise ValueError(f"{name} must be >= 0 and finite, got {v!r}")
        self._r = altitude_std ** 2
        self._q = vz_std ** 2
        self._t: float | None = None
        self._h = 0.0  # m
        self._p = 0.0  # m^2
        self._vz = 0.0  # m/s, the last sample's

    @property
    def height(self) -> float:
        """The filtered altitude (m; the last sample's own before any filtering)."""
        return self._h

    def update(self, t: float, altitude: float, vz: float) -> float:
        """Fuse the sample of time ``t`` (s); the same sample again is no news.  Returns the
        filtered altitude."""
        last = self._t
        if last is not None and t == last:
            return self._h
        dt = math.inf if last is None else t - last
        self._t = t
        if self._r == 0.0 or not 0.0 < dt <= self.MAX_GAP:
            self._h, self._p, self._vz = altitude, self._r, vz
            return altitude
        h = self._h + 0.5 * (self._vz + vz) * dt
        p = self._p + self._q * dt * dt
        self._vz = vz
        e = altitude - h
        s = p + self._r
        if e * e > self.GATE ** 2 * s:
            self._h, self._p = altitude, self._r
            return altitude
        k = p / s
        self._h = h + k * e
        self._p = (1.0 - k) * p
        return self._h
