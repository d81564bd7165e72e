"""A trial rehearsed on a real autopilot in SITL: ArduCopter or PX4 (:mod:`..world.sitl`)
flies the vehicle with its own physics and EKF; the lander flies it through the MAVLink link
(:class:`~mpc_landing.links.mavlink.client.MavlinkVehicle`, on the autopilot's clock), the
heliport firmware runs on the simulated MCU behind the serial driver, and the world around
the autopilot (:mod:`..world.sitl_world`) supplies the pad, the camera's fixes from SITL's truth
and the touchdown.  The same :func:`~.live.run_trial` as a live trial.

The pad stands on SITL's ground (its top at 0 m: the trial's ``pad_height``), where the
scenario puts it relative to the vehicle's start.
"""

from __future__ import annotations

import sys
import time
from contextlib import closing, contextmanager, nullcontext
from dataclasses import replace
from pathlib import Path

from .rehearsal import RehearsalError, RehearsalResult, file_name

SITL_VEHICLES = ("ardupilot-sitl", "px4-sitl")
TARGET_TAKEOFF = 2.0  # m, target mode's take-off altitude
RENDER_SPEEDUP = 2.0  # the fastest SITL for rendered frames (15 Hz x 25 ms of the GIL each)
BOOT_TIMEOUT = 60.0  # wall s: heartbeat, attitude and local position
READY_TIMEOUT = 120.0  # wall s: the pre-arm checks pass (ArduPilot's EKF: ~50 s simulated)
ARDUPILOT_DEFAULTS = {  # precision landing from MAVLink LANDING_TARGET (PLND_TYPE 1), its
    # Kalman filter (PLND_EST_TYPE 1): at boot, both need a reboot otherwise; and SITL's own
    # downward rangefinder (RNGFND1_TYPE 100, 0.2-10 m), which precision landing needs (LAND
    # slows its descent by the horizontal error only on a rangefinder's height)
    "PLND_ENABLED": 1, "PLND_TYPE": 1, "PLND_EST_TYPE": 1,
    "RNGFND1_TYPE": 100, "RNGFND1_MIN": 0.2, "RNGFND1_MAX": 10.0, "RNGFND1_ORIENT": 25}


STRAIGHT_PATH = 10000.0  # m: the ship's circle for a straight drive (curvature 2e-4 / m)


def deck_params(scenario) -> dict:
    """ArduPilot's moving deck (``SIM_SHIP_*``) for the scenario's robot: its speed, the
    circle it drives (the ship turns clockwise only: ``turn`` with ``robot_yaw_rate`` < 0, or
    ``constant_velocity`` on a circle 10 km across), and the pad at the deck's centre, where
    the scenario puts it relative to the vehicle's start (``SIM_SHIP_OFS_X`` north,
    ``_Y`` east).  The ship's heading at the autopilot's boot is north, whatever the
    scenario's ``robot_heading``."""
    from ..world.sitl_world import SHIP_SYSID

    sc = scenario
    if sc.robot not in ("turn", "constant_velocity") or not sc.robot_speed > 0:
        raise RehearsalError(f"robot {sc.robot!r}: ArduPilot's deck drives a circle at a "
                             f"steady speed: robot = \"turn\" (robot_yaw_rate < 0, "
                             f"clockwise) or \"constant_velocity\", robot_speed > 0")
    if sc.robot == "turn" and not sc.robot_yaw_rate < 0:
        raise RehearsalError(f"robot_yaw_rate {sc.robot_yaw_rate!r} rad/s: ArduPilot's ship "
                             f"turns clockwise only (< 0)")
    path = STRAIGHT_PATH if sc.robot == "constant_velocity" else \
        2.0 * sc.robot_speed / -sc.robot_yaw_rate
    return {"SIM_SHIP_ENABLE": 1, "SIM_SHIP_SPEED": sc.robot_speed, "SIM_SHIP_PSIZE": path,
            "SIM_SHIP_OFS_X": -sc.start[1], "SIM_SHIP_OFS_Y": -sc.start[0],
            "SIM_SHIP_SYSID": SHIP_SYSID}


def sitl_params(kind: str, scenario) -> dict:
    """The boot-time parameters of a SITL rehearsal: precision landing (ArduPilot), the
    scenario's steady wind as SITL's own (``SIM_WIND_SPD`` m/s, ``SIM_WIND_DIR`` deg, where the
    wind comes from) and a moving pad as ArduPilot's deck (:func:`deck_params`; PX4's SIH has
    no moving platform)."""
    import math

    if scenario.robot != "standing" and kind != "ardupilot-sitl":
        raise RehearsalError(f"robot {scenario.robot!r}: a moving pad needs ardupilot-sitl "
                             f"(its SIM_SHIP_* deck); {kind}'s simulation has no moving "
                             f"platform")
    p = dict(ARDUPILOT_DEFAULTS) if kind == "ardupilot-sitl" else {}
    if scenario.robot != "standing":
        p.update(deck_params(scenario))
    wx, wy = scenario.wind_mean
    speed = math.hypot(wx, wy)
    if kind == "ardupilot-sitl" and speed > 0:
        # the wind blows toward (wx, wy) (ENU); SIM_WIND_DIR is the bearing it comes from
        p.update(SIM_WIND_SPD=speed, SIM_WIND_DIR=(math.degrees(math.atan2(-wx, -wy))) % 360)
    return p


@contextmanager
def booted(proc, drone, truth):
    """Start ``truth`` (a :class:`~..world.sitl_world.SitlTruth`) and ``proc`` (its
    :class:`~..world.sitl.SitlProcess`), connect ``drone`` (the lander's MAVLink link) and wait
    for the autopilot's pre-arm checks; on leaving, close all three (on an error first saying
    the autopilot's last words on stderr)."""
    from ..world.sitl import wait_for

    try:
        truth.start()
        proc.start()
        drone.connect(BOOT_TIMEOUT)
        wait_for(lambda: truth.prearm_ok, READY_TIMEOUT, "pre-arm checks passing", proc)
        yield
    except Exception:
        said = " | ".join(truth.statustext[-8:])
        if said:
            print(f"{proc.kind.name} said: {said}", file=sys.stderr, flush=True)
        raise
    finally:
        drone.close()
        truth.close()
        proc.stop()


def rehearse_sitl(vehicle: str, scenario_path, seed: int = 0, controller: str = "mpc",
                  mode: str = "offboard", sitl=None, speedup: float = 5.0, instance: int = 0,
                  log_dir=None, settings=None, install_signals: bool = False,
                  mechanics: str = "physics", model=None, observe=None,
                  velocity_tau: float | None = None, camera: str = "model") -> RehearsalResult:
    """One landing on a SITL autopilot (``vehicle``: "ardupilot-sitl" or "px4-sitl"; ``sitl``:
    its binary, else ``ARDUPILOT_SITL`` / ``PX4_SITL``) at ``speedup``; ``model``: the
    vehicle's identified :class:`~mpc_landing.model.VehicleModel` (its delay is the command
    delay the controllers model), else the AR.Drone's with the scenario's delay.
    ``observe(sample)`` sees every truth sample (on the truth link's thread);
    ``velocity_tau``: the link's velocity aid (s; None: its default, :mod:`..links.mavlink.telemetry`);
    ``camera``: "model" (the fix model) or "render" (frames rendered from SITL's truth, read by
    the fiducial detector)."""
    from ..heliport.client import HeliportClient
    from ..heliport.firmware import SimulatedHeliport
    from ..heliport.link import SerialHeliport
    from ..heliport.protocol import Status
    from ..links.mavlink.client import MavlinkVehicle
    from ..links.mavlink.telemetry import VELOCITY_TAU
    from ..world.scenario import Scenario
    from ..world.sitl import SitlProcess, kind_of, wait_for
    from ..world.sitl_world import SitlDeck, SitlTruth, SitlWorld
    from .flightlog import FlightLog
    from .live import TrialSettings, run_trial

    if vehicle not in SITL_VEHICLES:
        raise RehearsalError(f"vehicle: one of {', '.join(SITL_VEHICLES)}, got {vehicle!r}")
    if mode not in ("offboard", "target"):
        raise RehearsalError(f"mode {mode!r}: offboard or target")
    if camera not in ("model", "render"):
        raise RehearsalError(f"camera {camera!r}: model or render")
    if camera == "render" and speedup > RENDER_SPEEDUP:
        raise RehearsalError(f"--camera render at --speedup {speedup:g}: at most "
                             f"{RENDER_SPEEDUP:g} (each frame is rendered in the lander's "
                             f"process, ~25 ms: at 5 the lander's loop starved and lost the pad)")
    sc = Scenario.load(scenario_path)
    k = kind_of(vehicle)
    s = settings or TrialSettings()
    # (the pad lies on SITL's ground; the take-off and landing wait in the autopilot's time,
    # the take-off up to 20 s: PX4 SIH spun its motors up for 6 s before it left the ground)
    s = replace(s, controller=controller, pad_height=0.0, mode=mode, min_frames=0,
                takeoff_timeout=max(s.takeoff_timeout, 20.0),
                command_delay=sc.command_delay if model is None else model.delay,
                **({} if model is None else {"model": model}))
    proc = SitlProcess(vehicle, sitl, speedup, instance, sitl_params(vehicle, sc))
    # (the MCU at the autopilot's speed-up: the loop's heliport steps never wait for the wall)
    with SimulatedHeliport(speed=speedup) as sim, HeliportClient(sim.port, timeout=3.0) as hc:
        hc.wait_for(Status.CLOSED, 20.0)  # the power-up sequence
        # (target mode: the autopilot's take-off to the approach height, where its precision
        # landing has room to close on the target before it touches down)
        drone = MavlinkVehicle(proc.lander_endpoint, target_mode=mode == "target",
                               clock="autopilot", accelerometer=s.model.accelerometer,
                               takeoff_altitude=TARGET_TAKEOFF if mode == "target" else 1.0,
                               velocity_tau=VELOCITY_TAU if velocity_tau is None else
                               velocity_tau)
        world = SitlWorld(sc, seed, drone.feed, sim, mechanics, camera)
        on_sample = world.on_sample if observe is None else \
            (lambda sample: (observe(sample), world.on_sample(sample)))
        truth = SitlTruth(proc.truth_endpoint, k.autopilot, on_sample, proc.truth_peer)
        log = path = None
        # (a moving pad rides ArduPilot's deck: its ship simulator reports to this server)
        world.deck = None if sc.robot == "standing" else SitlDeck(truth.enu).start()
        with (nullcontext() if world.deck is None else closing(world.deck)), \
                booted(proc, drone, truth):
            wait_for(lambda: truth.latest is not None, 10.0, "truth from the simulation", proc)
            if world.deck is not None:
                wait_for(lambda: world.pad(truth.latest.t) is not None, 20.0,
                         "deck reports (ArduPilot's ship simulator, SIM_SHIP_ENABLE)", proc)

            def prior():  # (the robot's report when the landing starts: it drives from then)
                world.start_motion(drone.now())
                p = world.prior()
                return p.rel, p.velocity, p.std

            if log_dir is not None:
                Path(log_dir).mkdir(parents=True, exist_ok=True)
                path = Path(log_dir) / file_name(
                    f"rehearsal-{vehicle}-{sc.name}-seed{seed}-{time.strftime('%Y%m%d-%H%M%S')}",
                    ".sqlite")
                log = FlightLog(path)
                log.put("trial", {"kind": "rehearsal", "vehicle": vehicle, "mode": mode,
                                  "scenario": sc.name, "seed": seed, "speedup": speedup,
                                  "camera": camera, "heliport": sim.port})
            link = SerialHeliport(hc, speedup, sim)
            try:
                result = run_trial(drone, link, s, prior=prior, log=log,
                                   install_signals=install_signals,
                                   robot=world if sc.robot_odometry_rate > 0 else None)
            finally:
                if log is not None:
                    log.close()
            if truth.error is not None:
                raise RehearsalError(f"the SITL truth link failed: {truth.error}")
            if world.deck is not None and world.deck.error is not None:
                raise RehearsalError(f"the SITL deck link failed: {world.deck.error}")
    td = world.touchdown
    touchdown = None if td is None else {**{k: float(v) if k != "centred" else bool(v)
                                            for k, v in td._asdict().items()},
                                         "t": world.touchdown_t, "fixes": world.fixes}
    if result.success and (td is None or not td.centred):
        # (the flaps close fully on an empty pad too: the truth says whether the vehicle
        # came down on it; the lander's verdict stands in the log, the rehearsal's is this)
        result = replace(result, success=False, failure="the vehicle did not come down on "
                         "the pad (SITL's truth)" if td is None else
                         "the hull was not centred (SITL's truth)")
    return RehearsalResult(result, touchdown, world.error(), None if path is None else str(path))
