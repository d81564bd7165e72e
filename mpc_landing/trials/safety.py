"""The live trials' safety stops (``docs/trials.md``): the guard the loop calls every step
(battery, geofence, the operator), and the operator's Ctrl-C and Enter."""

from __future__ import annotations

import math
import signal
import sys
import threading

from ..messages import ON_GROUND, Command


# --- the guard -------------------------------------------------------------------------------

class SafetyGuard:
    """The loop's safety stops; ``interrupt()`` is the operator (Ctrl-C)."""

    def __init__(self, drone, settings, record):
        self.drone, self.s, self.record = drone, settings, record
        self.interrupts = 0
        # "land", "emergency" or "hold" (a climb in the land mode: held), once fired
        self.stop: str | None = None
        self._low: float | None = None  # m, the lowest altitude since the land request

    def climbing(self, altitude: float) -> bool:
        """Whether the vehicle, asked to land, has risen ``land_rise`` above its lowest
        altitude since (PX4 1.17 SIH's AUTO.LAND asked for at the impact climbed to 12 m)."""
        self._low = altitude if self._low is None else min(self._low, altitude)
        return altitude - self._low > self.s.land_rise

    def hold(self, t: float, altitude: float) -> None:
        """Stop a climb in the land mode: the vehicle's hold."""
        self.drone.hover()
        self.record(t, "hover", f"climbing in its land mode: {altitude - self._low:.2f} m "
                                "above its lowest since the land request")
        self.stop, self._low = "hold", None

    def land_afresh(self, t: float) -> None:
        self.drone.land()
        self.record(t, "land", "afresh, after the hold")
        self.stop, self._low = "land", None

    def interrupt(self) -> None:
        self.interrupts += 1
        if self.interrupts >= 2:  # at once, from the signal handler: motors off
            self.drone.emergency()
            self.record(self.drone.now(), "emergency", "second interrupt")
            self.stop = "emergency"

    def _land(self, t: float, why: str) -> None:
        self.drone.land()
        self.record(t, "land", why)
        self.stop, self._low = "land", None

    def __call__(self, t: float, sensors, decision) -> Command | None:
        s, nav = self.s, sensors.navdata
        if self.stop is not None:
            return None
        if self.interrupts >= 1:
            self._land(t, "operator interrupt")
            return None
        airborne = nav.control_state not in ON_GROUND
        if airborne and nav.battery < s.land_battery:
            self._land(t, f"battery {100 * nav.battery:.0f} % below {100 * s.land_battery:.0f} %")
            return None
        height = nav.altitude - s.pad_height
        if airborne and height > s.max_height:
            self._land(t, f"geofence: {height:.2f} m above the pad (limit {s.max_height:g} m)")
            return None
        dist = math.hypot(*decision.rel)
        if airborne and dist > s.max_distance:
            self._land(t, f"geofence: {dist:.2f} m from the pad's estimate "
                          f"(limit {s.max_distance:g} m)")
            return None
        if decision.mode == "land":
            self.drone.land()  # motors off on the pad (the drone's own landing)
            if self.climbing(nav.altitude):
                self.hold(t, nav.altitude)
                return None
        return decision.command


def install(guard: SafetyGuard):
    """SIGINT -> the guard (first: land, second: emergency); Enter on a terminal ->
    emergency.  Returns the function that restores the previous handler."""
    if threading.current_thread() is not threading.main_thread():
        return None
    previous = signal.signal(signal.SIGINT, lambda *_: guard.interrupt())
    done = threading.Event()
    if sys.stdin is not None and sys.stdin.isatty():
        def key():
            import select

            while not done.is_set():
                r, _, _ = select.select([sys.stdin], [], [], 0.2)
                if r and sys.stdin.readline() is not None:
                    guard.interrupts = max(guard.interrupts, 1)
                    guard.interrupt()
                    return
        threading.Thread(target=key, daemon=True).start()

    def restore():
        done.set()
        signal.signal(signal.SIGINT, previous)
    return restore
