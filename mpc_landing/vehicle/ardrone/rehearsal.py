"""A trial rehearsed on one machine: the drone emulator (a child process, ``mpc-landing drone
emulate``) and the heliport firmware on the simulated MCU, flown by :func:`~mpc_landing.trial.
run_trial` through both real links (UDP/TCP on loopback, the serial driver on a pty).

The emulator prints its events as JSON lines: ``ready`` (with the robot's report of where the
pad is: the prior), ``state``, ``jam`` (a not-centred touchdown: passed on to the MCU's servo
model, whose potentiometer then reads the stalled flap) and ``touchdown`` (the truth: the hull
in the pad frame), which gives the rehearsal's touchdown error.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import NamedTuple


class RehearsalError(RuntimeError):
    pass


class EmulatorProcess:
    """``mpc-landing drone emulate`` as a child process; ``on_event`` sees its events."""

    def __init__(self, address: str, scenario: str, seed: int, on_event=None,
                 video: bool = True, extra: tuple = ()):
        self.args = [sys.executable, "-m", "mpc_landing.cli", "drone", "emulate", "--address",
                     address, "--scenario", str(scenario), "--seed", str(seed), *extra]
        if not video:
            self.args.append("--no-video")
        self.on_event = on_event or (lambda e: None)
        self.events: list[dict] = []
        self.ready: dict | None = None
        self._ready = threading.Event()
        self.proc = None

    def start(self, timeout: float = 60.0) -> "EmulatorProcess":
        self.proc = subprocess.Popen(self.args, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, bufsize=1)
        threading.Thread(target=self._read, daemon=True).start()
        if not self._ready.wait(timeout):
            err = self.stop()
            raise RehearsalError(f"the drone emulator did not start within {timeout:g} s"
                                 f"{': ' + err if err else ''}")
        if self.ready is None:
            err = self.stop()
            raise RehearsalError(f"the drone emulator exited: {err or 'no message'}")
        return self

    def _read(self) -> None:
        for line in self.proc.stdout:
            try:
                e = json.loads(line)
            except json.JSONDecodeError:
                continue
            self.events.append(e)
            if e.get("event") == "ready":
                self.ready = e
                self._ready.set()
            self.on_event(e)
        self._ready.set()  # (exited)

    def command(self, line: str) -> None:
        """A fault to inject: unplug, plug, silence, speak, battery F."""
        try:
            self.proc.stdin.write(line + "\n")
            self.proc.stdin.flush()
        except (OSError, ValueError):
            pass

    def stop(self) -> str:
        """Stop the child; returns the last line of its stderr, if any."""
        if self.proc is None:
            return ""
        if self.proc.poll() is None:
            self.command("quit")
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        err = self.proc.stderr.read().strip().splitlines() if self.proc.stderr else []
        return err[-1] if err else ""

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


class RehearsalResult(NamedTuple):
    trial: object  # TrialResult
    touchdown: dict | None  # the emulator's truth at contact
    error_m: float | None  # horizontal touchdown error (truth)
    log: str | None  # the flight log's path


def rehearse(scenario_path, seed: int = 0, controller: str = "mpc",
             address: str = "127.0.0.2", log_dir=None, settings=None,
             install_signals: bool = False) -> RehearsalResult:
    """One rehearsed landing: emulator + simulated MCU, through the real links."""
    from dataclasses import replace

    from ...flightlog import FlightLog
    from ...heliport.client import HeliportClient
    from ...heliport.firmware import SimulatedHeliport
    from ...heliport.link import SerialHeliport
    from ...heliport.protocol import Status
    from ...sim.scenario import Scenario
    from ...sim.world import PAD_HEIGHT
    from ...trial import TrialSettings, run_trial
    from .client import ARDroneClient

    sc = Scenario.load(scenario_path)
    s = settings or TrialSettings()
    s = replace(s, controller=controller, pad_height=PAD_HEIGHT, command_delay=sc.command_delay)
    with SimulatedHeliport(speed=1.0) as sim, HeliportClient(sim.port, timeout=3.0) as hc:
        hc.wait_for(Status.CLOSED, 20.0)  # the power-up sequence

        def on_event(e):
            if e.get("event") == "jam":
                sim.jam(int(e["flap"]), 1800.0)

        with EmulatorProcess(address, scenario_path, seed, on_event) as em:
            p = em.ready["prior"]
            prior = (tuple(p["rel"]), tuple(p["velocity"]), p["std"])
            drone = ARDroneClient(address, video_latency=sc.camera_latency)
            log = path = None
            try:
                drone.connect()
                if log_dir is not None:
                    Path(log_dir).mkdir(parents=True, exist_ok=True)
                    path = Path(log_dir) / f"rehearsal-{sc.name}-seed{seed}-{time.strftime('%Y%m%d-%H%M%S')}.sqlite"
                    log = FlightLog(path)
                    log.put("trial", {"kind": "rehearsal", "scenario": sc.name, "seed": seed,
                                      "drone": address, "heliport": sim.port})
                result = run_trial(drone, SerialHeliport(hc, 1.0, sim), s, prior=prior, log=log,
                                   install_signals=install_signals)
            finally:
                drone.close()
                if log is not None:
                    log.close()
            time.sleep(0.2)  # (the touchdown event is printed by then)
            td = next((e for e in em.events if e.get("event") == "touchdown"), None)
    err = None if td is None else math.hypot(td["x"], td["y"])
    return RehearsalResult(result, td, err, None if path is None else str(path))
