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

from collections import Counter

import numpy as np

from .heliport.link import HeliportReplies, ModelHeliport, serve
from .onboard.lander import Lander, LanderSettings, Sensors
from .onboard.sequencer import SequencerSettings, State
from .result import LandingResult
from .sim.camera import SimCamera, scenario_fix_params
from .sim.odometry import SimRobotOdometry
from .sim.scenario import Scenario
from .sim.world import PAD_HEIGHT, SimWorld
from .stats import wilson_interval


def fly(lander: Lander, vehicle, camera, heliport, dt: float, steps: int, log=None,
        robot=None) -> None:
    """Fly ``lander`` for at most ``steps`` periods of ``dt`` s, or until it is done or the
    vehicle reports a fault; ``log(t, decision)`` sees every step; ``robot.messages(t)``, if
    given, is the ground robot's odometry link."""
    replies = HeliportReplies()
    for k in range(steps):
        t = k * dt
        odometry = robot.messages(t) if robot is not None else ()
        decision = lander.step(t, Sensors(t, vehicle.navdata(), camera.fixes(t), odometry,
                                          replies))
        heliport.advance(dt)
        replies = serve(heliport, decision.heliport, replies)
        if log is not None:
            log(t, decision)
        if lander.done:
            break
        vehicle.send(decision.command)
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

    def log(t, d):
        world.record(t)
        rows.append((d.rel, (d.command.pitch, d.command.roll)))

    fly(lander, world, cam, link, world.dt, int(round(sc.duration / world.dt)), log, robot)
    seq = lander.sequencer
    success = seq.state == State.DONE
    err, yaw = world.touchdown_error()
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
        tilt_max=world.config.tilt_max)


def seed_study(scenario: Scenario, controller: str, seeds: int, **kw) -> dict:
    """``seeds`` landings (seeds 0..N-1): success and centering counts (with the Wilson 95 %
    interval of the success rate), touchdown errors, failures counted by reason."""

    rs = [run_landing(scenario, controller, seed, **kw) for seed in range(seeds)]
    errs = [r.touchdown_error_m for r in rs if r.touchdown_error_m is not None]
    ok = sum(r.success for r in rs)
    return {"scenario": scenario.name, "controller": controller, "seeds": seeds,
            "success": ok, "success_wilson95": list(wilson_interval(ok, seeds)),
            "centered": sum(r.centered for r in rs),
            "touchdowns": len(errs),
            "touchdown_error_median_m": float(np.median(errs)) if errs else None,
            "touchdown_error_worst_m": float(np.max(errs)) if errs else None,
            "failures": dict(Counter(r.failure for r in rs if r.failure).most_common())}
