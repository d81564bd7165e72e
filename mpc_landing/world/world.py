"""The simulated world of one landing: the truth plant, the ground robot, contact and
touchdown, and the centering mechanics.  A :class:`~mpc_landing.messages.Vehicle`:
navdata out, commands in.  Truth is used here only for contact, the camera
(:mod:`.camera`), the touchdown error and the log.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..heliport.mechanics import MechanicsParams, centre
from ..heliport.workspace import PAD_HEIGHT, workspace_half_side
from ..units import body_to_world, fold_quarter, world_to_body, wrap_angle
from ..messages import Command, ControlState
from ..vision.camera import Pose
from .plant import PlantConfig, TruthPlant
from .platform import started
from .scenario import Scenario

PAD_BASE = MechanicsParams().base  # m, side of the heliport's base
MECHANICS = ("physics", "surrogate")


class PadPrior(NamedTuple):
    """What the cooperative robot reports before the landing: where the pad is relative to
    the drone (m, world) and how fast it moves (m/s), to ``std`` (m)."""

    rel: tuple[float, float]
    velocity: tuple[float, float]
    std: float = 0.3


# A touchdown that would tip or bounce the drone (it fails the landing):
#  * tip: the hull (530 mm square, centre of mass ~5 cm up) stopped by a flap's hinge or the
#    pad's edge rolls over it when 1/2 v^2 > g (sqrt(b^2 + h^2) - h), b = 0.265 m, h = 0.05 m:
#    2.1 m/s; halved for the hull's give and the flaps' backlash;
#  * bounce: the foam hull's rebound from plywood beyond about 1 m/s of sink (the AR.Drone's
#    own landing sinks at ~0.5 m/s; the lander's "land" at 0.7 m/s);
#  * tilt: beyond 15 deg one foot lands first and the hull skids.
SIDE_STRIKE = 0.05  # m: over the pad this far below its top is a collision, not a landing
TOUCHDOWN_LIMITS = {"speed": 1.0, "sink": 1.0, "tilt": math.radians(15.0)}  # m/s, m/s, rad


class Touchdown(NamedTuple):
    x: float  # m, hull centre in the pad frame
    y: float  # m
    yaw: float  # rad, drone yaw - pad yaw, wrapped to [-pi, pi)
    centred: bool  # the centering mechanics centred the hull
    speed: float = 0.0  # m/s, horizontal speed over the pad at contact
    sink: float = 0.0  # m/s, vertical speed at contact (down > 0)
    tilt: float = 0.0  # rad, the larger of |pitch|, |roll| at contact


def centred(rx: float, ry: float, yaw: float, mechanics: str) -> bool:
    """Whether the flaps centre a hull that came down at ``(rx, ry)`` (m, pad frame) and
    ``yaw`` (rad, drone - pad): the centering physics ("physics", MuJoCo) or the working
    space of Table 2 ("surrogate")."""
    if mechanics == "physics":
        return bool(centre(rx, ry, yaw).success)
    return max(abs(rx), abs(ry)) <= workspace_half_side(yaw)


class SimWorld:
    """One landing's world.  ``heliport`` is the heliport hardware the mechanics act on (its
    ``jam(flap)`` when the hull is not centred); ``mechanics`` is "physics" (MuJoCo) or
    "surrogate" (the working space of Table 2).  With ``floor`` the drone may rest on the
    floor off the pad (an emulated drone's take-off and landing there) instead of that
    ending the flight; :meth:`lift_off` leaves the floor or the pad.  ``limits`` overrides
    the plant's command limits (``tilt_max``, ``vz_max``, ``yaw_rate_max``: another vehicle's
    inner loops)."""

    def __init__(self, scenario: Scenario, seed: int, heliport, mechanics: str = "physics",
                 floor: bool = False, limits: dict | None = None):
        if mechanics not in MECHANICS:
            raise ValueError(f"mechanics: one of {', '.join(MECHANICS)}, got {mechanics!r}")
        sc = scenario
        rng = np.random.default_rng(seed)
        plant_seed = int(rng.integers(1 << 31))
        self.camera_seed = int(rng.integers(1 << 31))
        self.robot = sc.robot_profile()
        pad0 = self.robot.state(0.0)
        rel = pad0.position - np.asarray(sc.start[:2]) + rng.normal(0, 0.3, 2)
        self.prior = PadPrior((float(rel[0]), float(rel[1])),
                              (float(pad0.velocity[0]), float(pad0.velocity[1])))
        gain = 1.0 + sc.gain_mismatch * (2.0 * rng.random() - 1.0)
        self.odometry_seed = int(rng.integers(1 << 31))
        bias = rng.normal(0.0, sc.accel_bias, 2)
        drag = 1.0 + sc.drag_mismatch * (2.0 * rng.random() - 1.0)
        self.config = PlantConfig(command_delay=sc.command_delay,
                                  measurement_delay=sc.measurement_delay,
                                  attitude_noise=sc.attitude_noise,
                                  velocity_noise=sc.velocity_noise,
                                  altitude_noise=sc.altitude_noise,
                                  yaw_rate_noise=sc.yaw_rate_noise,
                                  accelerometer=sc.accelerometer,
                                  accel_noise=sc.accel_noise,
                                  accel_bias=(float(bias[0]), float(bias[1])),
                                  wind_mean=sc.wind_mean, gust_std=sc.gust_std,
                                  gust_tau=sc.gust_tau, gain_mismatch=gain,
                                  drag_mismatch=drag,
                                  battery_drift=sc.battery_drift / 60.0, seed=plant_seed,
                                  **{"tilt_max": sc.tilt_max, **(limits or {})})
        self.plant = TruthPlant(self.config, position=sc.start, yaw=sc.start_yaw)
        self.dt = self.config.dt
        self.heliport, self.mechanics = heliport, mechanics
        self.pad_top = PAD_HEIGHT
        self.t, self._k = 0.0, 0
        self.pad = pad0
        self._nav = self.plant.measure()
        self.on_pad = False
        self.floor = floor
        self.on_floor = floor and sc.start[2] <= 0.0
        # the robot drives from the landing's start: at t = 0, or, for a drone resting on the
        # floor (an emulator's), from its take-off (a pre-flight of seconds would otherwise
        # leave the moving pad metres away before the drone left the ground)
        self.robot_start: float | None = None if self.on_floor else 0.0
        self.touchdown: Touchdown | None = None
        self.fault: str | None = None  # the world ended the flight (came down off the pad)
        self.log: list = []  # (t, drone position, pad position, height above the pad)

    # --- the vehicle ------------------------------------------------------------------------
    def navdata(self):
        nav = self._nav
        return nav._replace(control_state=ControlState.LANDED) if self.on_pad else nav

    def send(self, command: Command) -> None:
        """Apply ``command`` for one step (on the pad the motors are off), then contact."""
        resting = self.on_pad or self.on_floor
        if not resting:
            self._nav = self.plant.step(command)
        self._k += 1
        self.t = self._k * self.dt
        self.pad = self.pad_at(self.t)
        if not resting:
            self._contact()

    def lift_off(self) -> None:
        """The motors start: the drone leaves the pad or the floor it rests on (at rest);
        the first time, the robot starts driving."""
        self.plant.rest()
        self.on_pad = self.on_floor = False
        if self.robot_start is None:
            self.robot_start = self.t

    def pad_at(self, t: float):
        """The pad's state at world time ``t`` (held where it stands until the robot
        starts)."""
        return started(self.robot, self.robot_start, t)

    # --- truth ------------------------------------------------------------------------------
    @property
    def state(self):
        """The drone's true state now (:class:`~.plant.VehicleState`)."""
        return self.plant.state

    def camera_pose(self) -> Pose:
        s = self.state
        return Pose(*s.position, s.roll, s.pitch, s.yaw)

    def record(self, t: float) -> None:
        z = self.plant.position
        self.log.append((t, z, self.pad.position, z[2] - PAD_HEIGHT))

    def _contact(self) -> None:
        x, y, z = self.plant.position
        if z > PAD_HEIGHT:
            return
        s, pad = self.plant.state, self.pad
        rx, ry = world_to_body(pad.yaw, x - pad.position[0], y - pad.position[1])
        over = max(abs(rx), abs(ry)) < PAD_BASE / 2
        if over and z < PAD_HEIGHT - SIDE_STRIKE and self.fault is None:
            # below the top when the pad came under it: the pad drove into the drone's side
            self.fault = f"struck the pad's side {PAD_HEIGHT - z:.2f} m below its top"
        if over and z >= PAD_HEIGHT - SIDE_STRIKE:
            self.on_pad = True
            yaw = wrap_angle(s.yaw - pad.yaw)
            ok = centred(rx, ry, yaw, self.mechanics)
            vx, vy = body_to_world(s.yaw, *s.velocity_body)
            speed = math.hypot(vx - pad.velocity[0], vy - pad.velocity[1])
            tilt = max(abs(s.pitch), abs(s.roll))
            self.touchdown = Touchdown(rx, ry, yaw, bool(ok), speed, -s.vz, tilt)
            lim = TOUCHDOWN_LIMITS
            if speed > lim["speed"]:
                self.fault = f"touchdown would tip: {speed:.2f} m/s over the pad"
            elif -s.vz > lim["sink"]:
                self.fault = f"touchdown would bounce: sinking at {-s.vz:.2f} m/s"
            elif tilt > lim["tilt"]:
                self.fault = f"touchdown tilted {math.degrees(tilt):.1f} deg"
            if not ok:
                self.heliport.jam(0)  # a jammed hull holds a flap short of closed
        elif z <= 0.0 and self.floor:
            if s.vz < 0.0:  # (lifting off, the drone is still at z = 0 with vz >= 0)
                self.on_floor = True
        elif z <= 0.0:
            self.fault = self.fault or "touched down off the pad"

    def touchdown_error(self) -> tuple[float | None, float | None]:
        """Horizontal touchdown error (m) and yaw offset (deg, folded), or (None, None)."""
        td = self.touchdown
        if td is None:
            return None, None
        return float(math.hypot(td.x, td.y)), float(math.degrees(fold_quarter(td.yaw)))
