"""Landing scenarios (``experiments/*.toml``): the simulated world of one landing.

Every field is SI with its range (checked on construction: a bad value is a
:class:`ScenarioError` naming the field, its unit and its range).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

from ..tomlfile import read_toml
from .platform import ConstantTurn, Waypoints, constant_velocity, standing, stop_and_go

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"
ROBOTS = ("standing", "constant_velocity", "turn", "stop_and_go", "waypoints")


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
    "accel_noise": ("m/s^2", 0.0, 5.0, True),
    "accel_bias": ("m/s^2", 0.0, 2.0, True),
    "tilt_max": ("rad", 0.0, 0.52, False),
    "gust_std": ("m/s", 0.0, 10.0, True),
    "gust_tau": ("s", 0.0, 60.0, False),
    "gain_mismatch": ("fraction", 0.0, 0.9, True),
    "drag_mismatch": ("fraction", 0.0, 0.9, True),
    "battery_drift": ("fraction of gain per minute", 0.0, 0.5, True),
    "camera_latency": ("s", 0.0, 2.0, True),
    "camera_jitter": ("s", 0.0, 0.5, True),
    "camera_outliers": ("probability", 0.0, 1.0, True),
    "camera_dropout": ("probability", 0.0, 1.0, True),
    "frame_rate": ("Hz", 0.0, 120.0, False),
    "robot_go": ("s", 0.0, 600.0, False),
    "robot_stop": ("s", 0.0, 600.0, False),
    "robot_odometry_rate": ("Hz, 0 = none", 0.0, 100.0, True),
    "robot_odometry_latency": ("s", 0.0, 2.0, True),
    "robot_odometry_noise": ("m/s", 0.0, 5.0, True),
}
_LIGHTING = {"gain": (0.05, 5.0), "offset": (-255.0, 255.0), "gamma": (0.1, 10.0)}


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
    tilt_max: float = math.radians(12.0)  # rad, the drone's configured tilt limit (AR.Drone
    # control:euler_angle_max: 0.21 rad by default, up to 0.52), (0, 0.52]
    # The accelerometer's horizontal reading in navdata (the rotor drag): white noise and a
    # constant bias drawn per seed (std per axis).  10 mg of noise at 30 Hz and 20 mg of bias
    # left after the flat trim: assumptions within the AR.Drone 2.0's published +-50 mg.
    accelerometer: bool = True
    accel_noise: float = 0.1  # m/s^2, std, [0, 5]
    accel_bias: float = 0.2  # m/s^2, std per axis of the per-seed bias, [0, 2]
    wind_mean: tuple[float, float] = (0.0, 0.0)  # m/s, world x, y, each |.| <= 15
    gust_std: float = 0.0  # m/s, std of the gust velocity per axis (Gauss-Markov), [0, 10]
    gust_tau: float = 2.0  # s, correlation time of the gusts, (0, 60]
    gain_mismatch: float = 0.0  # the plant's tilt->velocity gain, drawn per seed in 1 +- this
    drag_mismatch: float = 0.0  # the plant's drag coefficient, drawn per seed in 1 +- this
    battery_drift: float = 0.0  # fraction of the actuator gain lost per minute, [0, 0.5]
    camera_latency: float = 0.075  # s, [0, 2]
    camera_jitter: float = 0.01  # s, std of the latency, [0, 0.5]
    camera_outliers: float = 0.01  # probability per fix, [0, 1]
    camera_dropout: float = 0.0  # probability a frame is lost (on top of the detector's)
    frame_rate: float = 15.0  # Hz of the bottom camera's fixes, (0, 120]
    lighting: dict | None = None  # rendered camera: {gain, offset (grey levels), gamma}
    blackout: tuple[float, float] | None = None  # m, (from, to) heights with no fixes
    robot_waypoints: tuple | None = None  # m, [[x, y], ...] world, robot = "waypoints"
    robot_go: float = 8.0  # s driving per stop_and_go cycle, (0, 600]
    robot_stop: float = 4.0  # s standing per stop_and_go cycle, (0, 600]
    robot_odometry_rate: float = 0.0  # Hz of the robot's velocity messages, 0 = none
    robot_odometry_latency: float = 0.1  # s, [0, 2]
    robot_odometry_noise: float = 0.05  # m/s, std per axis of the reported velocity, [0, 5]

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ScenarioError(f"name: must be a non-empty string, got {self.name!r}")
        if self.robot not in ROBOTS:
            raise ScenarioError(f"robot: must be one of {', '.join(ROBOTS)}, got "
                                f"{self.robot!r}")
        if not isinstance(self.accelerometer, bool):
            raise ScenarioError(f"accelerometer: must be true or false, got "
                                f"{self.accelerometer!r}")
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
        wind = _vector("wind_mean", self.wind_mean, 2, "m/s: world x, y")
        if max(abs(w) for w in wind) > 15:
            raise ScenarioError(f"wind_mean: each component must be in [-15, 15] m/s, got "
                                f"{list(wind)}")
        object.__setattr__(self, "wind_mean", wind)
        if self.lighting is not None:
            if not isinstance(self.lighting, dict) or set(self.lighting) - set(_LIGHTING):
                raise ScenarioError(f"lighting: a table of {', '.join(_LIGHTING)}, got "
                                    f"{self.lighting!r}")
            for k, v in self.lighting.items():
                lo, hi = _LIGHTING[k]
                if not lo <= _number(f"lighting.{k}", v) <= hi:
                    raise ScenarioError(f"lighting.{k}: must be in [{lo:g}, {hi:g}], got {v}")
        if self.robot == "waypoints":
            pts = self.robot_waypoints
            if not isinstance(pts, (list, tuple)) or len(pts) < 2:
                raise ScenarioError("robot_waypoints: robot = \"waypoints\" needs at least "
                                    f"two [x, y] points (m), got {pts!r}")
            pts = tuple(_vector(f"robot_waypoints[{i}]", q, 2, "m: x, y")
                        for i, q in enumerate(pts))
            if any(a == b for a, b in zip(pts, pts[1:])):
                raise ScenarioError("robot_waypoints: consecutive points must differ")
            object.__setattr__(self, "robot_waypoints", pts)
        elif self.robot_waypoints is not None:
            raise ScenarioError(f"robot_waypoints: only with robot = \"waypoints\" (robot is "
                                f"{self.robot!r})")
        if self.robot in ("stop_and_go", "waypoints") and not self.robot_speed > 0:
            raise ScenarioError(f"robot_speed: robot = {self.robot!r} needs a speed > 0 m/s")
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
        data = read_toml(path, ScenarioError)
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
        def plain(v):
            return [plain(x) for x in v] if isinstance(v, tuple) else v

        return {f.name: plain(getattr(self, f.name)) for f in fields(self)}

    def robot_profile(self):
        """The ground robot's motion (:mod:`.platform`), starting at the origin."""
        if self.robot == "standing":
            return standing((0.0, 0.0), self.pad_yaw)
        if self.robot == "constant_velocity":
            return constant_velocity(self.robot_speed, (0.0, 0.0), self.robot_heading)
        if self.robot == "stop_and_go":
            return stop_and_go(self.robot_speed, self.robot_go, self.robot_stop,
                               duration=self.duration + 60.0, yaw=self.robot_heading)
        if self.robot == "waypoints":
            return Waypoints(self.robot_waypoints, self.robot_speed)
        return ConstantTurn(self.robot_speed, self.robot_yaw_rate, (0.0, 0.0),
                            self.robot_heading)
