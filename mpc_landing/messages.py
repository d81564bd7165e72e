"""The records that pass between the lander and the world or a link, and the vehicle
interface: one layer below both sides (as PX4 keeps its messages in ``msg/``).

Pure types, SI and REP-103 (``docs/conventions.md``); the live links convert their protocol's
units at their own boundary (:mod:`mpc_landing.units`).  Nothing of the project is imported
here (the annotations naming ``FramedStatus`` and ``Event`` are strings).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import TYPE_CHECKING, NamedTuple, Protocol

if TYPE_CHECKING:  # (names for the annotations only: nothing is imported at run time)
    import numpy as np


class ControlState(IntEnum):
    """The drone's own flight state (the AR.Drone navdata's major control states)."""

    DEFAULT = 0
    INIT = 1
    LANDED = 2
    FLYING = 3
    HOVERING = 4
    TEST = 5
    TAKING_OFF = 6
    GOTO_FIX = 7
    LANDING = 8
    LOOPING = 9


ON_GROUND = (ControlState.LANDED, ControlState.DEFAULT)  # the states of a vehicle at rest


class Command(NamedTuple):
    """Command to the drone, REP-103, SI: the AR.Drone's four pilot inputs."""

    pitch: float = 0.0  # rad, nose down > 0 (forward)
    roll: float = 0.0  # rad, right side down > 0 (to the right)
    vz: float = 0.0  # m/s, up > 0
    yaw_rate: float = 0.0  # rad/s, counter-clockwise > 0


class Navdata(NamedTuple):
    """What the drone reports (delayed and noisy), in SI/REP-103."""

    t: float  # s, time the sample was taken on the drone
    pitch: float  # rad
    roll: float  # rad
    yaw: float  # rad
    velocity_body: tuple[float, float]  # m/s, body x (forward), y (left)
    vz: float  # m/s, up > 0
    altitude: float  # m, above the surface below the drone
    yaw_rate: float = 0.0  # rad/s, counter-clockwise > 0
    control_state: ControlState = ControlState.FLYING
    battery: float = 1.0  # fraction of a full charge, [0, 1]
    # m/s^2, the accelerometer's horizontal specific force, body x (forward), y (left); None
    # where the link does not report it.  On a multirotor it reads the rotor drag, c1 (w - v).
    accel_body: tuple[float, float] | None = None


@dataclass(frozen=True)
class Limits:
    """A vehicle's configured limits for a trial (SI): set on the vehicle before the flight
    (AR.Drone: its CONFIG keys; MAVLink: the autopilot's parameters)."""

    tilt_max: float = math.radians(12.0)  # rad
    vz_max: float = 0.7  # m/s
    yaw_rate_max: float = math.radians(100.0)  # rad/s
    altitude_max: float = 3.0  # m


class Vehicle(Protocol):
    """Navdata out, commands in (frames out through a :class:`~mpc_landing.vision.Camera`).
    ``fault`` is None while the vehicle flies, else why the flight ended (it came down off
    the pad, the link was lost)."""

    fault: str | None

    def navdata(self) -> Navdata:
        """The latest navdata sample received."""

    def send(self, command: Command) -> None:
        """Apply ``command`` until the next one (one control period)."""


class TargetSetpoint(NamedTuple):
    """Target mode's command (the autopilot flies its own precision landing): what to do and
    where the pad is, for the link to stream (MAVLink ``LANDING_TARGET``)."""

    action: str  # "hold" (its own hover), "turn" (hold and turn to ``heading``), "goto" (fly
    # over the pad at the present height, its own position control), "land" (precision landing)
    rel: tuple[float, float] | None  # m, pad - drone (world); None: too uncertain to send
    heading: float = 0.0  # rad, REP-103 yaw to turn to ("turn")
    pad_height: float = 0.0  # m, the pad's top above the floor (the target's height)
    height: float | None = None  # m above the pad to "goto" at (None: the present height)
    offset: tuple[float, float] = (0.0, 0.0)  # m, "goto" this far from the pad (a search)


class PadFix(NamedTuple):
    """One detection of the pad (a camera's output, :mod:`mpc_landing.vision`)."""

    t: float  # s, time the frame was taken
    center_px: np.ndarray  # (2,) pixel of the pad centre (distorted image; or a float pair)
    yaw: float | None  # rad, pad yaw relative to the drone
    cov_px: np.ndarray  # (2, 2) px^2, covariance of center_px (or nested float pairs)
    yaw_var: float | None  # rad^2
    markers: tuple[str, ...]  # which markers were used
    detector: str

    def to_dict(self) -> dict:
        return {"found": True, "t": self.t, "center_px": [float(v) for v in self.center_px],
                "yaw_rad": self.yaw, "cov_px": [[float(v) for v in row] for row in self.cov_px],
                "yaw_var": self.yaw_var, "markers": list(self.markers),
                "detector": self.detector}


class RobotOdometry(NamedTuple):
    """A message of the ground robot's own odometry."""

    t: float  # s, time of the measurement
    velocity: tuple[float, float]  # m/s, the pad's world velocity


class HeliportReplies(NamedTuple):
    """The heliport's last answers, as the lander sees them."""

    status: str | None = None  # last S reply (C, O, I, B), None if none since the last change
    positions: tuple[int, ...] | None = None  # last P reply
    error: str | None = None  # the driver's error, if the heliport failed to answer
    framed: FramedStatus | None = None  # last F reply (heliport.protocol: measured, a jam)
    framed_unsupported: bool = False  # the heliport does not answer F (the thesis firmware)


class Sensors(NamedTuple):
    """What the lander is given at one control period: only what a real drone has."""

    t: float  # s, now
    navdata: Navdata  # the latest sample received
    fixes: tuple[PadFix, ...] = ()  # arrived since the last step (stamped with frame time)
    robot_odometry: tuple[RobotOdometry, ...] = ()  # messages that arrived since the last step
    heliport: HeliportReplies = HeliportReplies()


class Decision(NamedTuple):
    """What the lander decides at one control period."""

    command: Command | TargetSetpoint  # (a TargetSetpoint in target mode)
    heliport: str | None  # request: "open", "close", "status", "positions", or None
    events: tuple[Event, ...]  # the sequencer's transitions in this step
    rel: tuple[float, float]  # m, estimated drone - pad (world), for logs
    mode: str  # the sequencer's mode: climb, track, land; target (the autopilot flies)
