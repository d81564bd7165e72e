"""The live trials' clock: control steps in wall time, phase-locked to the camera's frames."""

from __future__ import annotations

import time
from collections import deque

import numpy as np


class WallClock:
    """Steps of ``dt`` in wall time, phase-locked to the camera.

    ``camera.frame_times`` are (arrival, detection done) of the frames handed out by the last
    ``fixes()``.  A step should come just after a frame is ready: ``lead`` after its arrival,
    with ``lead`` the 97th percentile of the last 60 decode + detection times plus ``margin``
    (a frame whose processing takes longer waits a whole step).  A proportional-integral
    phase lock (the integral takes up the camera's rate against the steps': 15 Hz frames
    against 2 x 33 ms drift by 0.67 ms a frame) moves each step by at most ``max_shift``; the
    first frame sets the phase at once.  The step due to take the next frame (expected one
    frame interval after the last) waits for it up to ``frame_wait`` s when it is late in
    arriving or in decoding (it then costs a few ms of that step's period, not a whole step
    of latency), and the steps after it keep that phase (no short period follows)."""

    def __init__(self, dt: float, now, camera=None, margin: float = 0.0015, gain: float = 0.4,
                 integral: float = 0.1, max_shift: float = 0.0015,
                 frame_wait: float = 0.003):
        self.dt, self.now, self.camera = dt, now, camera
        self.frame_wait = frame_wait
        self.margin, self.gain, self.integral, self.max_shift = margin, gain, integral, max_shift
        self._rate = 0.0  # s per frame, the integral term
        self._due: float | None = None
        self._last = 0.0
        self._locked = False
        self._processing: deque[float] = deque(maxlen=60)
        self._intervals: deque[float] = deque(maxlen=15)  # between frames, s
        self._last_arrival: float | None = None
        self._expected: tuple[float, float] | None = None  # next frame: arrival, lead

    def _error(self, arrival: float, lead: float) -> float:
        """How much later than wanted (``lead`` after ``arrival``) the last step took a frame
        that arrived at ``arrival`` (s), wrapped into [-dt/2, dt/2)."""
        return (self._last - arrival - lead + self.dt / 2) % self.dt - self.dt / 2

    def tick(self, k: int) -> float:
        now = self.now()
        frames = getattr(self.camera, "frame_times", None)
        if self._due is None:
            self._due = now
        else:
            shift = 0.0
            if frames:
                self._processing.extend(d - a for a, d in frames)
                last = max(a for a, _ in frames)
                if self._last_arrival is not None and 0.5 * self.dt < last - \
                        self._last_arrival < 4 * self.dt:
                    self._intervals.append(last - self._last_arrival)
                self._last_arrival = last
                lead = float(np.percentile(self._processing, 97)) + self.margin
                if self._intervals:
                    self._expected = (last + float(np.median(self._intervals)), lead)
                e = self._error(last, lead)
                if self._locked:
                    self._rate = max(-self.max_shift, min(self.max_shift,
                                                          self._rate + self.integral * e))
                    shift = max(-self.max_shift, min(self.max_shift,
                                                     self.gain * e + self._rate))
                else:
                    shift, self._locked = e, True  # (the first frame: lock on at once)
            self._due += self.dt - shift
            if now > self._due + self.dt:  # late by a whole step (a stall): resynchronise
                self._due = now
        wait = self._due - now
        if wait > 0:
            time.sleep(wait)
        if self._expected is not None and hasattr(self.camera, "wait_frame"):
            # the step that should take the next frame waits a little for it when it is late
            # (its arrival or its decoding), and the schedule goes on from there (no short
            # period after the long one)
            arrival, lead = self._expected
            before = self.now()
            if abs(before - (arrival + lead)) < self.dt / 2:
                self.camera.wait_frame(arrival - self.dt, self.frame_wait)
                self._due += max(0.0, self.now() - max(before, self._due))
        self._last = self.now()
        return self._last


class AutopilotClock:
    """Steps of ``dt`` in the autopilot's time (a SITL at a speed-up, the link's clock
    ``"autopilot"``): step ``k`` waits until the vehicle's :meth:`now` reaches the first
    step's time plus ``k dt``, at most ``timeout`` wall seconds (a silent autopilot: the link's
    own stops then act).  A step computed late (the loop slower than the simulation) starts at
    once, at its late time; late by a whole step, the schedule starts again from it: no burst
    of steps to catch up (PX4 SITL at 5x: the loop, behind from its take-off, ran steps 16 ms
    of simulated time apart for seconds, each taken by the controllers as 33 ms)."""

    def __init__(self, dt: float, vehicle, timeout: float = 1.0):
        self.dt, self.vehicle, self.timeout = dt, vehicle, timeout
        self._t0: float | None = None

    def tick(self, k: int) -> float:
        v = self.vehicle
        now = v.now()
        if self._t0 is None or now > self._t0 + (k + 1) * self.dt:
            self._t0 = now - k * self.dt
            return now
        v.wait_until(self._t0 + k * self.dt, self.timeout)
        return v.now()


def loop_clock(dt: float, vehicle, camera=None):
    """The loop's clock for ``vehicle``: :class:`AutopilotClock` on a link whose clock is the
    autopilot's (SITL), else :class:`WallClock` phase-locked to ``camera``."""
    if getattr(vehicle, "clock", "wall") == "autopilot":
        return AutopilotClock(dt, vehicle)
    return WallClock(dt, vehicle.now, camera)
