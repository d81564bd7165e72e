"""The vehicle interface: what any vehicle (simulated or live) reports and accepts.

Pure types, SI and REP-103 (``docs/conventions.md``); the live links convert their protocol's
units at their own boundary (:mod:`mpc_landing.units`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple, Protocol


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
