"""The landing loop: the lander, a vehicle, a camera and a heliport link, joined the same way
whether they are simulated or live (DESIGN.md, data flow).

Per control period ``dt`` (33 ms)::

    sensors  = navdata, the camera fixes that arrived, the heliport's last replies
    decision = lander.step(t, sensors)        (estimator, sequencer, controller)
    replies  = the heliport's answer to decision.heliport
    vehicle.send(decision.command)

:func:`run_landing` builds the simulated world (:mod:`mpc_landing.sim`) for a scenario and flies
it through :func:`fly`.
"""

from __future__ import annotations

import math

import numpy as np

from .heliport.link import HeliportReplies, ModelHeliport, serve
from .onboard.lander import Lander, LanderSettings, Sensors
from .onboard.sequencer import SequencerSettings, State
from .result import LandingResult
from .sim.camera import SimCamera, scenario_fix_params
from .sim.odometry import SimRobotOdometry
from .sim.scenario import Scenario
from .sim.world import PAD_HEIGHT, SimWorld
from .stats import count_failures, wilson_interval


def fly(lander: Lander, vehicle, camera, heliport, dt: float, steps: int, log=None,
        robot=None, clock=None, guard=None) -> None:
    """Fly ``lander`` for at most ``steps`` periods of ``dt`` s, or until it is done or the
    vehicle reports a fault.  ``log(t, sensors, decision)`` sees every step;
    ``robot.messages(t)``, if given, is the ground robot's odometry link.  Live, ``clock.tick(k)``
    waits for step ``k`` and returns its time (else ``t = k dt``), and ``guard(t, sensors,
    decision)`` returns the command to send or None to end the flight (the safety stops)."""
    replies = HeliportReplies()
    for k in range(steps):
        t = k * dt if clock is None else clock.tick(k)
        odometry = robot.messages(t) if robot is not None else ()
        sensors = Sensors(t, vehicle.navdata(), camera.fixes(t), odometry, replies)
        decision = lander.step(t, sensors)
        command = decision.command
        done = lander.done  # (only step and abort change it)
        if not done:
            if guard is not None:
                command = guard(t, sensors, decision)
                if command is None:
                    if log is not None:
                        log(t, sensors, decision)
                    break
            vehicle.send(command)  # (first: the heliport's serial I/O must not delay it)
        heliport.advance(dt)
        replies = serve(heliport, decision.heliport, replies)
        if log is not None:
            log(t, sensors, decision)
        if done:
            break
        if vehicle.fault is not None:
            lander.abort(t, vehicle.fault)
            break


def run_landing(scenario: Scenario, controller: str = "mpc", seed: int = 0,
                heliport=None, mechanics: str = "physics",
                sequencer: SequencerSettings = SequencerSettings(),
                camera: str = "model") -> LandingResult:
    """Fly one simulated landing.  ``heliport`` defaults to the in-process model; ``camera``
    is the calibrated measurement model ("model") or rendered frames through the fiducial
    detector ("render"); ``mechanics`` the centering physics or its surrogate."""

    sc = scenario
    link = heliport if heliport is not None else ModelHeliport()
    world = SimWorld(sc, seed, link, mechanics)
    cam = SimCamera(world, camera, scenario_fix_params(sc),
                    np.random.default_rng(world.camera_seed), sc.blackout, sc.lighting)
    robot = SimRobotOdometry(world.robot, sc.robot_odometry_rate, sc.robot_odometry_latency,
                             sc.robot_odometry_noise, np.random.default_rng(world.odometry_seed)) \
        if sc.robot_odometry_rate > 0 else None
    lander = Lander(LanderSettings(controller=controller, pad_height=PAD_HEIGHT,
                                   tilt_max=world.config.tilt_max,
                                   command_delay=sc.command_delay, sequencer=sequencer))
    lander.start(0.0, world.prior.rel, world.prior.velocity, world.prior.std)
    rows: list = []

    def log(t, _, d):
        world.record(t)
        rows.append((d.rel, (d.command.pitch, d.command.roll)))

    fly(lander, world, cam, link, world.dt, int(round(sc.duration / world.dt)), log, robot)
    seq = lander.sequencer
    success = seq.state == State.DONE
    err, yaw = world.touchdown_error()
    td = world.touchdown
    t, drone, pad, height = zip(*world.log)
    return LandingResult(
        scenario=sc.name, scenario_values=sc.values(), controller=controller, seed=seed,
        t=np.array(t), drone=np.array(drone), pad=np.array(pad),
        rel_est=np.array([r[0] for r in rows]), tilt=np.array([r[1] for r in rows]),
        height=np.array(height), states=[(e.t, e.state.value, e.reason) for e in seq.events],
        success=success,
        centered=bool(success and world.touchdown is not None and world.touchdown.centred),
        touchdown_error_m=err, yaw_offset_deg=yaw, duration_s=float(t[-1]),
        failure=None if success else (seq.failure or "did not finish"),
        tilt_max=world.config.tilt_max,
        touchdown_speed_m_s=None if td is None else td.speed,
        touchdown_sink_m_s=None if td is None else td.sink,
        touchdown_tilt_deg=None if td is None else math.degrees(td.tilt),
        centering=seq.centering,
        touchdown_xy_m=None if td is None else (float(td.x), float(td.y)))


def _landing_row(args) -> tuple:
    scenario, controller, seed, kw = args
    r = run_landing(scenario, controller, seed, **kw)
    return (r.success, r.centered, r.touchdown_error_m, r.yaw_offset_deg, r.duration_s,
            r.failure, r.touchdown_speed_m_s, r.touchdown_sink_m_s)


def seed_study(scenario: Scenario, controller: str, seeds: int, workers: int = 1,
               **kw) -> dict:
    """``seeds`` landings (seeds 0..N-1, on ``workers`` processes): success and centering
    counts (with the Wilson 95 % interval of the success rate), the touchdown error and yaw
    offset of the successful landings (median, p95, worst), their time to land, and the
    failures counted by reason (:func:`~.stats.failure_kind`)."""
    jobs = [(scenario, controller, seed, kw) for seed in range(seeds)]
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as pool:
            rows = list(pool.map(_landing_row, jobs, chunksize=4))
    else:
        rows = [_landing_row(j) for j in jobs]
    ok = sum(r[0] for r in rows)
    landed = [r for r in rows if r[0]]

    def pct(values, q):
        return float(np.percentile(values, q)) if values else None

    errs = [r[2] for r in landed]
    yaws = [abs(r[3]) for r in landed]
    times = [r[4] for r in landed]
    return {"scenario": scenario.name, "controller": controller, "seeds": seeds,
            "success": ok, "success_wilson95": list(wilson_interval(ok, seeds)),
            "centered": sum(r[1] for r in rows),
            "touchdown_error_median_m": pct(errs, 50), "touchdown_error_p95_m": pct(errs, 95),
            "touchdown_error_worst_m": max(errs) if errs else None,
            "yaw_offset_p95_deg": pct(yaws, 95), "time_to_land_median_s": pct(times, 50),
            "touchdown_speed_p95_m_s": pct([r[6] for r in landed], 95),
            "touchdown_sink_p95_m_s": pct([r[7] for r in landed], 95),
            "failures": count_failures(r[5] for r in rows)}
