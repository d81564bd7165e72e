"""Safety drills: one trial against the in-process emulator with one fault injected while the
drone flies, and the drone's reaction timed from the injection (wall clock, the emulator's
own transitions).  Used by the tests (the reaction happens) and by
``benchmarks/safety_stops.py`` (how fast).

Drills: ``unplug`` (the Wi-Fi is gone: nothing in or out), ``silence`` (navdata stops,
commands still arrive), ``interrupt`` (Ctrl-C, then a second one), ``geofence`` (a height
limit below the lander's climb), ``battery`` (the charge drops below the landing threshold),
``abort`` (the heliport stops answering: the sequencer fails).
"""

from __future__ import annotations

import os
import signal
import threading
import time
from dataclasses import replace
from typing import NamedTuple

from ...heliport.link import ModelHeliport
from ...sim.scenario import Scenario
from ...trial import TrialSettings, run_trial
from ..base import ControlState
from .client import ARDroneClient
from .drone import EmulatedDrone
from .emulator import DroneEmulator

DRILLS = ("unplug", "silence", "interrupt", "geofence", "battery", "abort")


class DrillResult(NamedTuple):
    kind: str
    injected: float | None  # wall time of the injection (s, monotonic)
    transitions: list  # (wall time, state name or "EMERGENCY") of the emulated drone after it
    client_stops: list  # (wall time, what) of the link's own stops
    trial: object  # TrialResult
    clock0: float  # wall time of the trial clock's zero (the trial's stops are on it)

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
              seed: int = 0, fly_for: float = 1.0) -> DrillResult:
    """Take off, fly ``fly_for`` s in FLYING (the lander in control), inject ``kind``."""
    if kind not in DRILLS:
        raise ValueError(f"drill: one of {', '.join(DRILLS)}, got {kind!r}")
    sc = Scenario.load(scenario)
    transitions: list = []
    drone = EmulatedDrone(sc, seed)

    def on_event(e):
        if e.get("event") == "state":
            transitions.append((time.monotonic(), e["state"]))

    s = TrialSettings(min_frames=0, preflight_window=0.3, abort_hover=0.5, landed_timeout=8.0,
                      duration=30.0, command_delay=sc.command_delay)
    if kind == "geofence":
        s = replace(s, max_height=0.8)  # (the lander climbs to 1.0 m above the pad)
    heliport = ModelHeliport()
    injected = [None]
    stop = threading.Event()

    with DroneEmulator(drone, address, video=False, on_event=on_event) as em:
        client = ARDroneClient(address, video=False)

        def inject():
            # wait for the lander to fly the drone
            t0 = None
            while not stop.is_set():
                with em.lock:
                    flying = drone.state == ControlState.FLYING
                    height = drone.world.state.position[2] - 0.35
                if kind == "geofence":
                    if height > s.max_height:
                        injected[0] = time.monotonic()  # (the fence crossed, in truth)
                        return
                elif kind == "abort":  # before the lander's OPEN asks the heliport
                    if drone.state != ControlState.LANDED:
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
                em.navdata_silent = True
            elif kind == "battery":
                with em.lock:
                    drone.battery_offset = max(0.0, drone.battery - 0.15)
            elif kind == "abort":
                heliport.silent = True
            elif kind == "interrupt":
                os.kill(os.getpid(), signal.SIGINT)
                stop.wait(1.0)
                if not stop.is_set():
                    os.kill(os.getpid(), signal.SIGINT)

        def watch_emergency():
            seen = False
            while not stop.is_set():
                with em.lock:
                    e = drone.emergency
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
                while time.monotonic() < deadline and drone.state != ControlState.LANDED:
                    time.sleep(0.02)
        finally:
            stop.set()
            client.close()
            for th in threads:
                th.join(timeout=2.0)
    stops = [(client._t0 + t, what) for t, what in client.safety]
    return DrillResult(kind, injected[0], transitions, stops, result, client._t0)
