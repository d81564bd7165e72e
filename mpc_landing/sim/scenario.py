"""Landing scenarios (``experiments/*.toml``): the simulated world of one landing.

Every field is SI with its range (checked on construction: a bad value is a
:class:`ScenarioError` naming the field, its unit and its range).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

from .platform import ConstantTurn, constant_velocity, standing

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"
ROBOTS = ("standing", "constant_velocity", "turn")


class ScenarioError(ValueError):
    """A scenario that cannot be used."""


# name -> (unit, low, high, low inclusive): the range of each scalar field
_RANGES = {
    "duration": ("s", 0.0, 3600.0, False),
    "robot_speed": ("m/s", 0.0, 5.0, True),
    "robot_yaw_rate": ("rad/s", -2.0, 2.0, True),
    "robot_heading": ("rad", -2 * math.pi, 2 * math.pi, True),
    "start_yaw": ("rad", -2 * math.pi, 2 * math.pi, True),
    "pad_yaw": ("rad", -2 * math.pi, 2 * math.pi, True),
    "command_delay": ("s", 0.0, 1.0, True),
    "measurement_delay": ("s", 0.0, 1.0, True),
    "attitude_noise": ("rad", 0.0, 0.1, True),
    "velocity_noise": ("m/s", 0.0, 1.0, True),
    "altitude_noise": ("m", 0.0, 0.5, True),
    "yaw_rate_noise": ("rad/s", 0.0, 0.5, True),
    "turbulence": ("m/s^2", 0.0, 5.0, True),
    "camera_latency": ("s", 0.0, 2.0, True),
    "camera_outliers": ("probability", 0.0, 1.0, True),
}


def _number(name: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(f"{name}: must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ScenarioError(f"{name}: must be finite, got {v}")
    return v


def _vector(name: str, v, n: int, unit: str) -> tuple[float, ...]:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise ScenarioError(f"{name}: must be {n} numbers ({unit}), got {v!r}")
    return tuple(_number(f"{name}[{i}]", x) for i, x in enumerate(v))


@dataclass(frozen=True)
class Scenario:
    """A landing scenario."""

    name: str = "static"
    duration: float = 90.0  # s, hard limit of the simulation, (0, 3600]
    robot: str = "standing"  # one of ROBOTS
    robot_speed: float = 0.0  # m/s, [0, 5]
    robot_yaw_rate: float = 0.0  # rad/s (turn), [-2, 2]
    robot_heading: float = 0.0  # rad
    start: tuple[float, float, float] = (-1.0, 0.6, 0.4)  # m, drone world position, z >= 0
    start_yaw: float = 0.4  # rad
    pad_yaw: float = 0.0  # rad, the standing robot's heading of the pad's x axis
    command_delay: float = 0.1  # s, [0, 1]
    measurement_delay: float = 0.033  # s (navdata), [0, 1]
    attitude_noise: float = 0.002  # rad, std, [0, 0.1]
    velocity_noise: float = 0.03  # m/s, std, [0, 1]
    altitude_noise: float = 0.01  # m, std, [0, 0.5]
    yaw_rate_noise: float = 0.02  # rad/s, std, [0, 0.5]
    turbulence: float = 0.05  # m/s^2, std, [0, 5]
    camera_latency: float = 0.075  # s, [0, 2]
    camera_outliers: float = 0.01  # probability per fix, [0, 1]
    blackout: tuple[float, float] | None = None  # m, (from, to) heights with no fixes

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ScenarioError(f"name: must be a non-empty string, got {self.name!r}")
        if self.robot not in ROBOTS:
            raise ScenarioError(f"robot: must be one of {', '.join(ROBOTS)}, got "
                                f"{self.robot!r}")
        for name, (unit, lo, hi, closed) in _RANGES.items():
            v = _number(name, getattr(self, name))
            if not ((lo <= v) if closed else (lo < v)) or v > hi:
                raise ScenarioError(f"{name}: must be in {'[' if closed else '('}{lo:g}, "
                                    f"{hi:g}] {unit}, got {v:g}")
            object.__setattr__(self, name, v)
        start = _vector("start", self.start, 3, "m: x, y, z")
        if start[2] < 0:
            raise ScenarioError(f"start: z must be >= 0 m (above the floor), got {start[2]:g}")
        object.__setattr__(self, "start", start)
        if self.blackout is not None:
            b = _vector("blackout", self.blackout, 2, "m: from, to heights")
            if not b[0] >= b[1]:
                raise ScenarioError(f"blackout: needs from >= to (m above the pad), got "
                                    f"{list(b)}")
            object.__setattr__(self, "blackout", b)

    @classmethod
    def load(cls, name_or_path: str) -> "Scenario":
        """A scenario by name (``experiments/NAME.toml``) or from a TOML file."""
        path = Path(name_or_path)
        if not path.suffix:
            path = EXPERIMENTS / f"{name_or_path}.toml"
        if not path.is_file():
            known = ", ".join(sorted(p.stem for p in EXPERIMENTS.glob("*.toml")))
            raise ScenarioError(f"scenario {name_or_path!r} not found (known: {known})")
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(f"{path}: cannot read as UTF-8 text: {exc}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
        names = {f.name for f in fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ScenarioError(f"{path}: unknown field(s) {', '.join(sorted(unknown))}")
        try:
            return cls(**data)
        except ScenarioError as exc:
            raise ScenarioError(f"{path}: {exc}") from None

    def values(self) -> dict:
        """The scenario's fields as plain JSON values."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in fields(self)}

    def robot_profile(self):
        """The ground robot's motion (:mod:`.platform`), starting at the origin."""
        if self.robot == "standing":
            return standing((0.0, 0.0), self.pad_yaw)
        if self.robot == "constant_velocity":
            return constant_velocity(self.robot_speed, (0.0, 0.0), self.robot_heading)
        return ConstantTurn(self.robot_speed, self.robot_yaw_rate, (0.0, 0.0),
                            self.robot_heading)
