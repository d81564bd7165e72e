"""A trial rehearsed on one machine: the vehicle emulator (a child process, ``mpc-landing drone
emulate``: the AR.Drone 2.0, or with ``--mavlink`` a PX4 / ArduPilot autopilot) and the heliport
firmware on the simulated MCU, flown by :func:`~mpc_landing.trials.live.run_trial` (or, in MAVLink
target mode too) through the real links (UDP/TCP
on loopback, the serial driver on a pty).

The emulator prints its events as JSON lines: ``ready``, ``state``, ``report`` (asked on stdin:
the robot's report of where the pad is now, the prior), ``jam`` (a not-centred touchdown: passed
on to the MCU's servo model, whose potentiometer then reads the stalled flap), ``touchdown``
(the truth: the hull in the pad frame, the rehearsal's touchdown error) and, for MAVLink,
``targets`` (each ``LANDING_TARGET`` against the truth).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import NamedTuple


class RehearsalError(RuntimeError):
    pass


def file_name(stem: str, suffix: str) -> str:
    """A file name made from user strings (a scenario's name): letters, digits, ``.``, ``_``
    and ``-`` only, no leading dot: it stays in the folder it is joined to."""
    safe = "".join(ch if ch.isascii() and (ch.isalnum() or ch in "._-") else "_" for ch in stem)
    return safe.lstrip(".")[:200] + suffix


class EmulatorProcess:
    """``mpc-landing drone emulate`` as a child process; ``on_event`` sees its events."""

    def __init__(self, address: str, scenario: str, seed: int, on_event=None,
                 video: bool = True, extra: tuple = ()):
        self.args = [sys.executable, "-m", "mpc_landing.cli", "drone", "emulate", "--address",
                     address, "--scenario", str(scenario), "--seed", str(seed), "--console",
                     *extra]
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
        """A fault to inject (unplug, plug, silence, speak, battery F) or a question
        (report, targets)."""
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

    def ask(self, question: str, timeout: float = 3.0) -> dict:
        """Send ``question`` (report, targets) and wait for the event of that name."""
        n = len(self.events)
        self.command(question)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for e in self.events[n:]:
                if e.get("event") == question:
                    return e
            time.sleep(0.01)
        raise RehearsalError(f"the emulator did not answer {question!r} within {timeout:g} s")

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


class RehearsalResult(NamedTuple):
    trial: object  # the trial's LandingResult
    touchdown: dict | None  # the emulator's truth at contact
    error_m: float | None  # horizontal touchdown error (truth)
    log: str | None  # the flight log's path
    targets: dict | None = None  # MAVLink: the LANDING_TARGET errors against the truth


VEHICLES = ("ardrone", "px4", "ardupilot")


def rehearse(scenario_path, seed: int = 0, controller: str = "mpc",
             address: str = "127.0.0.2", log_dir=None, settings=None,
             install_signals: bool = False, vehicle: str = "ardrone", mode: str = "offboard",
             port: int = 14540, video_late: float = 0.0) -> RehearsalResult:
    """One rehearsed landing: emulator + simulated MCU, through the real links.  ``vehicle``
    is "ardrone" or a MAVLink autopilot ("px4", "ardupilot"; telemetry to 127.0.0.1:``port``,
    ``mode`` "offboard" or "target").  ``video_late`` (s): the emulator's camera is that much
    later than the scenario's latency, which the link still assumes (an unmodelled latency)."""
    from ..world.scenario import Scenario

    if vehicle not in VEHICLES:
        raise RehearsalError(f"vehicle: one of {', '.join(VEHICLES)}, got {vehicle!r}")
    if mode not in ("offboard", "target") or (mode == "target" and vehicle == "ardrone"):
        raise RehearsalError(f"mode {mode!r}: offboard, or target with a MAVLink vehicle")
    sc = Scenario.load(scenario_path)
    if not 0.0 <= video_late <= 1.0:
        raise RehearsalError(f"video_late must be in [0, 1] s, got {video_late!r}")
    with tempfile.TemporaryDirectory() as tmp:
        world_path = scenario_path if video_late == 0.0 else \
            _later_camera(scenario_path, sc.camera_latency + video_late, Path(tmp))
        return _rehearse(sc, world_path, seed, controller, address, log_dir, settings,
                         install_signals, vehicle, mode, port)


def _later_camera(path, latency: float, folder: Path) -> Path:
    """A copy of the scenario file at ``path`` with the camera's latency set to ``latency``."""
    import tomllib

    from ..world.scenario import EXPERIMENTS

    src = Path(path) if Path(path).suffix else EXPERIMENTS / f"{path}.toml"
    with open(src, "rb") as f:
        values = tomllib.load(f)
    values["camera_latency"] = latency

    def toml(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(toml(x) for x in v) + "]"
        return json.dumps(v)  # (numbers; strings as TOML basic strings)

    out = folder / src.name
    out.write_text("".join(f"{k} = {toml(v)}\n" for k, v in values.items()))
    return out


def _rehearse(sc, scenario_path, seed, controller, address, log_dir, settings,
              install_signals, vehicle, mode, port) -> RehearsalResult:
    from dataclasses import replace

    from .flightlog import FlightLog
    from ..heliport.client import HeliportClient
    from ..heliport.firmware import SimulatedHeliport
    from ..heliport.link import SerialHeliport
    from ..heliport.protocol import Status
    from ..heliport.workspace import PAD_HEIGHT
    from .live import TrialSettings, run_trial

    s = settings or TrialSettings()
    s = replace(s, controller=controller, pad_height=PAD_HEIGHT, command_delay=sc.command_delay,
                mode=mode)
    extra = () if vehicle == "ardrone" else ("--mavlink", f"udp:127.0.0.1:{port}",
                                             "--autopilot", vehicle)
    with SimulatedHeliport(speed=1.0) as sim, HeliportClient(sim.port, timeout=3.0) as hc:
        hc.wait_for(Status.CLOSED, 20.0)  # the power-up sequence

        def on_event(e):
            if e.get("event") == "jam":
                sim.jam(int(e["flap"]), 1800.0)

        with EmulatorProcess(address, scenario_path, seed, on_event, extra=extra) as em:
            def prior():  # (the robot's report when the landing starts)
                p = em.ask("report")
                return tuple(p["rel"]), tuple(p["velocity"]), p["std"]

            drone, robot = _connect(vehicle, address, port, sc, mode)
            log = path = None
            try:
                if log_dir is not None:
                    Path(log_dir).mkdir(parents=True, exist_ok=True)
                    path = Path(log_dir) / file_name(
                        f"rehearsal-{vehicle}-{sc.name}-seed{seed}-"
                        f"{time.strftime('%Y%m%d-%H%M%S')}", ".sqlite")
                    log = FlightLog(path)
                    log.put("trial", {"kind": "rehearsal", "vehicle": vehicle, "mode": mode,
                                      "scenario": sc.name, "seed": seed, "drone": address,
                                      "heliport": sim.port})
                link = SerialHeliport(hc, 1.0, sim)
                result = run_trial(drone, link, s, prior=prior, log=log,
                                   install_signals=install_signals, robot=robot)
            finally:
                if robot is not None:
                    robot.close()
                drone.close()
                if log is not None:
                    log.close()
            time.sleep(0.2)  # (the touchdown event is printed by then)
            targets = em.ask("targets") if vehicle != "ardrone" else None
            td = next((e for e in em.events if e.get("event") == "touchdown"), None)
    err = None if td is None else math.hypot(td["x"], td["y"])
    return RehearsalResult(result, td, err, None if path is None else str(path), targets)


def _connect(vehicle: str, address: str, port: int, sc, mode: str):
    """The vehicle's client, connected, and the robot's odometry link (or None)."""
    if vehicle == "ardrone":
        from ..links.ardrone import ARDroneClient

        return ARDroneClient(address, video_latency=sc.camera_latency).connect(), None
    from ..vision.camera import AR_DRONE2_BOTTOM
    from ..vision.detect import FiducialDetector
    from ..links.camera import H264StreamCamera
    from ..links.mavlink.client import MavlinkVehicle
    from ..links.robot import RobotLink

    drone = MavlinkVehicle(f"udpin:127.0.0.1:{port}", target_mode=mode == "target")
    drone.attach(H264StreamCamera(address, 5600, FiducialDetector(AR_DRONE2_BOTTOM), drone.now,
                                  sc.camera_latency).start())
    try:
        drone.connect()
    except Exception:
        drone.close()
        raise
    robot = RobotLink(address, 5601, drone.now).start() if sc.robot_odometry_rate > 0 else None
    return drone, robot
