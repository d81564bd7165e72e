"""One simulated landing: the world of a scenario (:mod:`mpc_landing.world`) around the lander,
flown through :func:`~.loop.fly`."""

from __future__ import annotations

import math

import numpy as np

from ..heliport.link import ModelHeliport
from ..heliport.workspace import PAD_HEIGHT
from ..model import AR_DRONE, VehicleModel
from ..onboard.lander import Lander, LanderSettings
from ..onboard.sequencer import SequencerSettings, State
from ..world.camera import SimCamera, scenario_fix_params
from ..world.odometry import SimRobotOdometry
from ..world.scenario import Scenario
from ..world.world import SimWorld
from .loop import fly
from .result import LandingResult


def run_landing(scenario: Scenario, controller: str = "mpc", seed: int = 0,
                heliport=None, mechanics: str = "physics",
                sequencer: SequencerSettings = SequencerSettings(),
                camera: str = "model", model: VehicleModel = AR_DRONE) -> LandingResult:
    """Fly one simulated landing.  ``heliport`` defaults to the in-process model; ``camera``
    is the calibrated measurement model ("model") or rendered frames through the fiducial
    detector ("render"); ``mechanics`` the centering physics or its surrogate; ``model`` the
    lander's vehicle model (the plant is the AR.Drone's)."""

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
                                   command_delay=sc.command_delay, sequencer=sequencer,
                                   model=model))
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
