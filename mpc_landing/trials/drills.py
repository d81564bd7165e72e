"""Safety drills: one trial against the in-process emulator (the AR.Drone, or a PX4 /
ArduPilot autopilot) with one fault injected while the drone flies, and the drone's reaction
timed from the injection (wall clock, the emulator's own transitions, named as the AR.Drone's
control states: an autopilot's hold is HOVERING, its land LANDING, its flight termination
EMERGENCY).  Used by the tests (the reaction happens) and by ``benchmarks/safety_stops.py``
(how fast).

Drills: ``unplug`` (the Wi-Fi is gone: nothing in or out), ``silence`` (navdata stops,
commands still arrive), ``interrupt`` (Ctrl-C, then a second one), ``geofence`` (a height
limit below the lander's climb), ``battery`` (the charge drops below the landing threshold),
``abort`` (the heliport stops answering: the sequencer fails), ``climb`` (an autopilot only:
its land mode, asked for at the touchdown, climbs, as PX4 1.17 SIH's did).
"""

from __future__ import annotations

import os
import signal
import threading
import time
from dataclasses import replace
from typing import NamedTuple

from ..heliport.link import ModelHeliport
from ..heliport.workspace import PAD_HEIGHT
from ..world.scenario import Scenario
from .live import TrialSettings, run_trial
from ..messages import ControlState

DRILLS = ("unplug", "silence", "interrupt", "geofence", "battery", "abort", "climb")
CLIMB_RATE = 1.5  # m/s, the climb drill's (PX4 SIH climbed at 3-5 m/s)


class _ARDrone:
    """The AR.Drone emulator and client, as a drill sees them."""

    def __init__(self, sc, seed, address, on_event):
        from ..links.ardrone import ARDroneClient
        from ..world.emulators.drone import EmulatedDrone
        from ..world.emulators.ardrone import DroneEmulator

        self.drone = EmulatedDrone(sc, seed)
        self.em = DroneEmulator(self.drone, address, video=False, on_event=self._event)
        self.client = ARDroneClient(address, video=False)
        self.on_event = on_event

    def _event(self, e):
        if e.get("event") == "state":
            self.on_event(e["state"])

    flying = property(lambda self: self.drone.state == ControlState.FLYING)
    landed = property(lambda self: self.drone.state == ControlState.LANDED)
    height = property(lambda self: self.drone.world.state.position[2] - PAD_HEIGHT)
    emergency = property(lambda self: self.drone.emergency)

    def silence(self):
        self.em.navdata_silent = True

    def drain(self, fraction):
        self.drone.battery_offset = max(0.0, self.drone.battery - fraction)


class _Autopilot:
    """The MAVLink emulator and client (``flavour`` px4 or ardupilot), as a drill sees them;
    the emulator on ``address``:14640, the client on 127.0.0.1:14641."""

    def __init__(self, sc, seed, address, on_event, flavour):
        from ..world.emulators.autopilot import EmulatedAutopilot
        from ..protocols.mavlink_flavours import LANDED_IN_AIR
        from ..links.mavlink.client import MavlinkVehicle
        from ..world.emulators.mavlink import MavlinkEmulator

        self.ap = EmulatedAutopilot(sc, seed, flavour)
        self.em = MavlinkEmulator(self.ap, address, 14640, ("127.0.0.1", 14641), video=False,
                                  on_event=self._event)
        self.client = MavlinkVehicle("udpin:127.0.0.1:14641")
        self.on_event, self._in_air, self._last = on_event, LANDED_IN_AIR, None

    def _event(self, e):
        if e.get("event") != "state":
            return
        name = "LANDED" if e["landed"] == "LANDED" else {
            "hold": "HOVERING", "land": "LANDING", "precland": "LANDING",
            "offboard": "FLYING", "takeoff": "TAKING_OFF"}.get(e["mode"], e["mode"].upper())
        if name != self._last:
            self._last = name
            self.on_event(name)

    flying = property(lambda self: self.ap.mode == "offboard"
                      and self.ap.landed_state == self._in_air)
    landed = property(lambda self: self.ap.control_state == ControlState.LANDED)
    height = property(lambda self: self.ap.world.state.position[2] - PAD_HEIGHT)
    emergency = property(lambda self: self.ap.terminated)

    def silence(self):
        self.em.telemetry_silent = True

    def drain(self, fraction):
        self.ap.battery_offset = max(0.0, self.ap.battery - fraction)

    def climb(self):
        self.ap.land_climb = CLIMB_RATE


class DrillResult(NamedTuple):
    kind: str
    injected: float | None  # wall time of the injection (s, monotonic)
    transitions: list  # (wall time, state name or "EMERGENCY") of the emulated drone after it
    client_stops: list  # (wall time, what) of the link's own stops
    trial: object  # the trial's LandingResult
    clock0: float  # wall time of the trial clock's zero (the trial's stops are on it)
    rise: float | None  # m (truth): the most the vehicle rose above its lowest since its first
    # land mode after the injection

    def reaction(self, state: str, since: float | None = None) -> float | None:
        """Seconds from ``since`` (wall; default the injection) to the drone's first
        ``state`` after it."""
        since = self.injected if since is None else since
        for t, s in self.transitions:
            if s == state and since is not None and t >= since:
                return t - since
        return None

    def stop_time(self, kind: str) -> float | None:
        """Wall time of the trial's first stop of ``kind``."""
        return next((self.clock0 + t for t, k, _ in self.trial.stops if k == kind), None)


def run_drill(kind: str, address: str = "127.0.0.7", scenario: str = "s0_calm",
              seed: int = 0, fly_for: float = 1.0, vehicle: str = "ardrone") -> DrillResult:
    """Take off, fly ``fly_for`` s with the lander in control, inject ``kind``.  ``vehicle``:
    "ardrone", "px4" or "ardupilot"."""
    if kind not in DRILLS:
        raise ValueError(f"drill: one of {', '.join(DRILLS)}, got {kind!r}")
    if kind == "climb" and vehicle == "ardrone":
        raise ValueError("drill climb: an autopilot's land mode (px4 or ardupilot)")
    sc = Scenario.load(scenario)
    transitions: list = []

    def on_state(name):
        transitions.append((time.monotonic(), name))

    kit = _ARDrone(sc, seed, address, on_state) if vehicle == "ardrone" else \
        _Autopilot(sc, seed, address, on_state, vehicle)
    em, client = kit.em, kit.client
    s = TrialSettings(min_frames=0, preflight_window=0.3, abort_hover=0.5, landed_timeout=8.0,
                      duration=30.0, command_delay=sc.command_delay)
    if kind == "geofence":
        s = replace(s, max_height=0.8)  # (the lander climbs to 1.0 m above the pad)
    if kind == "climb":  # (the drill has no video: the flight ends in the air, in ACQUIRE)
        s = replace(s, duration=fly_for + 5.0)
    heliport = ModelHeliport()
    injected = [None]
    stop = threading.Event()

    with em:
        def inject():
            # wait for the lander to fly the drone
            t0 = None
            while not stop.is_set():
                with em.lock:
                    flying, landed, height = kit.flying, kit.landed, kit.height
                if kind == "geofence":
                    if height > s.max_height:
                        injected[0] = time.monotonic()  # (the fence crossed, in truth)
                        return
                elif kind == "abort":  # before the lander's OPEN asks the heliport
                    if not landed:
                        break
                elif flying:
                    t0 = t0 or time.monotonic()
                    if time.monotonic() - t0 >= fly_for:
                        break
                time.sleep(0.005)
            if stop.is_set():
                return
            injected[0] = time.monotonic()
            if kind == "unplug":
                em.unplugged = True
            elif kind == "silence":
                kit.silence()
            elif kind == "battery":
                with em.lock:
                    kit.drain(0.15)
            elif kind == "abort":
                heliport.silent = True
            elif kind == "climb":
                with em.lock:
                    kit.climb()
            elif kind == "interrupt":
                os.kill(os.getpid(), signal.SIGINT)
                stop.wait(1.0)
                if not stop.is_set():
                    os.kill(os.getpid(), signal.SIGINT)

        low, rise = [None], [None]

        def watch_emergency():  # (and the rise from the first land mode after the injection)
            seen = False
            while not stop.is_set():
                with em.lock:
                    e, height = kit.emergency, kit.height
                if low[0] is not None or injected[0] is not None and any(
                        s == "LANDING" and t >= injected[0] for t, s in transitions):
                    low[0] = height if low[0] is None else min(low[0], height)
                    rise[0] = max(rise[0] or 0.0, height - low[0])
                if e and not seen:
                    transitions.append((time.monotonic(), "EMERGENCY"))
                    seen = True
                time.sleep(0.002)

        threads = [threading.Thread(target=inject, daemon=True),
                   threading.Thread(target=watch_emergency, daemon=True)]
        try:
            client.connect()
            for th in threads:
                th.start()
            result = run_trial(client, heliport, s, prior=None,
                               install_signals=kind == "interrupt")
            if kind == "unplug":  # (the drone lands by itself: wait for it)
                deadline = time.monotonic() + 6.0
                while time.monotonic() < deadline and not kit.landed:
                    time.sleep(0.02)
        finally:
            stop.set()
            client.close()
            for th in threads:
                th.join(timeout=2.0)
    stops = [(client._t0 + t, what) for t, what in client.safety]
    return DrillResult(kind, injected[0], transitions, stops, result, client._t0, rise[0])
