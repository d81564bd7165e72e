"""The drone's height: the navdata altitude filtered with the vertical speed command.

A Kalman filter on (height, vertical speed): the speed follows the lander's own vertical speed
command as the vehicle model's first-order response (``time_constant``, the command acting
``delay`` later), with a random walk of ``speed_walk`` m/s per sqrt(s) for what the model
misses (the battery's sag, the ground); the height integrates it and the altitude measures it
(``altitude_std``).  Its speed is the lander's vertical speed, for the controller and the
time to contact.  It does not read the navdata's vertical speed: the real AR.Drone 2.0's demo
navdata reports 0 there (ardrone_autonomy issues 136, 150, 230), where the simulation and the
emulator report the truth (S1 read as 0 by the lander: p95 104 -> 152 mm; the filter's speed,
106 mm either way, docs/results.md).  The AR.Drone's sonar altitude carries 1 cm of white
noise at 30 Hz, which the sequencer's cone floor and the MPC's height saw raw (S1's p95 112.9
-> 107.6 mm filtered).  An altitude that is already a fusion (an autopilot's EKF) is read as it
is, with the vertical speed beside it: ``altitude_std = 0``.

A sample more than :attr:`GATE` sigmas off the prediction (the surface under a sonar changed,
an EKF reset) restarts the height at it, the speed kept; one after a gap of more than
:attr:`MAX_GAP` restarts both.
"""

from __future__ import annotations

import math
from collections import deque


class HeightFilter:
    GATE = 5.0  # sigmas
    MAX_GAP = 0.5  # s
    SPEED_STD = 0.5  # m/s, the vertical speed on a restart

    def __init__(self, altitude_std: float, time_constant: float, delay: float,
                 speed_walk: float = 0.03):
        for name, v, low in (("altitude_std", altitude_std, ">= 0"),
                             ("time_constant", time_constant, "> 0"), ("delay", delay, ">= 0"),
                             ("speed_walk", speed_walk, ">= 0")):
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and 0 <= v < math.inf) \
                    or (low == "> 0" and v == 0):
                raise ValueError(f"{name} must be {low} and finite, got {v!r}")
        self._r = altitude_std ** 2
        self._q = speed_walk ** 2
        self._tau = time_constant
        self._delay = delay
        self._t: float | None = None
        self._x = (0.0, 0.0)  # m, m/s
        self._p = (0.0, 0.0, 0.0)  # p_hh, p_hv, p_vv
        self._commands: deque = deque()  # (t, vz command)
        self._u = 0.0  # m/s, the command in effect at the last sample
        self._dt, self._a = 0.0, 1.0  # s, and the response's decay over it

    @property
    def height(self) -> float:
        """The filtered altitude (m)."""
        return self._x[0]

    @property
    def speed(self) -> float:
        """The vertical speed (m/s, up > 0): the filter's, or the one given beside an
        altitude read as it is."""
        return self._x[1]

    def command(self, t: float, vz: float) -> None:
        """The vertical speed commanded at ``t`` (it acts ``delay`` later; not kept where the
        altitude is read as it is)."""
        if self._r:
            self._commands.append((t, vz))

    def update(self, t: float, altitude: float, vz: float = 0.0) -> float:
        """Fuse the sample of time ``t`` (s); the same sample again is no news.  ``vz`` (m/s)
        is read only where the altitude is read as it is.  Returns the filtered altitude."""
        last = self._t
        if last is not None and t == last:
            return self._x[0]
        self._t = t
        if self._r == 0.0:  # (read as it is)
            self._x = (altitude, vz)
            return altitude
        dt = math.inf if last is None else t - last
        c, due = self._commands, t - self._delay + 1e-9
        while c and c[0][0] <= due:  # (the command in effect at t)
            self._u = c.popleft()[1]
        u = self._u
        if not 0.0 < dt <= self.MAX_GAP:  # (a restart)
            self._x, self._p = (altitude, 0.0), (self._r, 0.0, self.SPEED_STD ** 2)
            return altitude
        (h, v), (phh, phv, pvv) = self._x, self._p
        # the first-order response to the command: v <- a v + (1 - a) u, h <- h + dt v
        if dt != self._dt:  # (the interval is nearly always the last one)
            self._dt, self._a = dt, math.exp(-dt / self._tau)
        a = self._a
        h += dt * v
        phh += dt * (2.0 * phv + dt * pvv)
        phv = a * (phv + dt * pvv)
        pvv = a * a * pvv + self._q * dt
        v = a * v + (1.0 - a) * u
        e = altitude - h
        s = phh + self._r
        if e * e > self.GATE ** 2 * s:  # (a new surface: the height restarts, the speed stays)
            self._x, self._p = (altitude, v), (self._r, 0.0, pvv)
            return altitude
        kh, kv = phh / s, phv / s
        self._x = (h + kh * e, v + kv * e)
        self._p = (phh - kh * phh, phv - kh * phv, pvv - kv * phv)
        return self._x[0]
