"""The "truth" simulator: four AR.Drone axes with saturation, delays, noise, wind and drift.

Horizontal dynamics are the identified axis models (:mod:`mpc_landing.model`) in the body
frame: tilt follows the commanded tilt, body velocity follows the tilt.  The world position
integrates the body velocity rotated by the yaw, so at zero yaw the x axis is exactly the
thesis model.  Vertical speed and yaw rate are first order.  On top of that:

* command saturation (tilt, vertical speed, yaw rate), applied when the command reaches the
  drone;
* a command delay and a measurement delay, each a whole number of plant steps;
* additive Gaussian sensor noise on attitude, velocity and altitude;
* wind as a world-frame disturbance acceleration: steady plus first-order (Ornstein-Uhlenbeck)
  turbulence;
* battery drift: the tilt->velocity and vertical-speed gains fall linearly with flight time;
* parameter mismatch against the design model (a gain factor on the tilt->velocity coupling).

All randomness comes from one ``numpy.random.Generator`` seeded from :class:`PlantConfig`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .model import (THESIS_P, THESIS_TS, vertical_model, x_axis_model, y_axis_model,
                    yaw_rate_model)
from .units import wrap_angle


def _check(cond: bool, name: str, msg: str):
    if not cond:
        raise ValueError(f"{name}: {msg}")


@dataclass(frozen=True)
class PlantConfig:
    """Settings of the truth plant; every field in SI with its range."""

    dt: float = THESIS_TS  # s, plant step, > 0
    tilt_max: float = math.radians(12.0)  # rad, |pitch|,|roll| command limit, (0, 0.52]
    vz_max: float = 0.7  # m/s, |vertical speed| command limit, (0, 2]
    yaw_rate_max: float = math.radians(100.0)  # rad/s, |yaw rate| command limit, (0, 6.11]
    command_delay: float = 0.0  # s, >= 0, rounded to whole plant steps
    measurement_delay: float = 0.0  # s, >= 0, rounded to whole plant steps
    attitude_noise: float = 0.0  # rad, std of pitch/roll/yaw noise, >= 0
    velocity_noise: float = 0.0  # m/s, std of body-velocity noise, >= 0
    altitude_noise: float = 0.0  # m, std of altitude noise, >= 0
    wind_accel: tuple[float, float] = (0.0, 0.0)  # m/s^2, steady world-frame wind accel.
    turbulence_std: float = 0.0  # m/s^2, stationary std of the turbulent accel., >= 0
    turbulence_tau: float = 2.0  # s, correlation time of the turbulence, > 0
    battery_drift: float = 0.0  # 1/s, relative gain loss per second of flight, [0, 0.01]
    gain_mismatch: float = 1.0  # -, truth/design ratio of the tilt->velocity gain, (0, 3]
    model_p: tuple[float, float, float, float] = THESIS_P  # p0..p3 of the axis model
    seed: int = 0  # seed of the plant's numpy Generator

    def __post_init__(self):
        _check(self.dt > 0, "dt", f"must be > 0 s, got {self.dt}")
        _check(0 < self.tilt_max <= 0.52, "tilt_max", f"must be in (0, 0.52] rad, got "
               f"{self.tilt_max}")
        _check(0 < self.vz_max <= 2.0, "vz_max", f"must be in (0, 2] m/s, got {self.vz_max}")
        _check(0 < self.yaw_rate_max <= 6.11, "yaw_rate_max",
               f"must be in (0, 6.11] rad/s, got {self.yaw_rate_max}")
        for name in ("command_delay", "measurement_delay", "attitude_noise", "velocity_noise",
                     "altitude_noise", "turbulence_std"):
            _check(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")
        _check(self.turbulence_tau > 0, "turbulence_tau", "must be > 0 s")
        _check(0 <= self.battery_drift <= 0.01, "battery_drift",
               f"must be in [0, 0.01] 1/s, got {self.battery_drift}")
        _check(0 < self.gain_mismatch <= 3, "gain_mismatch",
               f"must be in (0, 3], got {self.gain_mismatch}")
        _check(len(self.wind_accel) == 2, "wind_accel", "must have two components (x, y)")

    @property
    def command_delay_steps(self) -> int:
        """Command delay in whole plant steps."""
        return int(round(self.command_delay / self.dt))

    @property
    def measurement_delay_steps(self) -> int:
        """Measurement delay in whole plant steps."""
        return int(round(self.measurement_delay / self.dt))


@dataclass(frozen=True)
class Command:
    """Command to the drone, REP-103, SI: the AR.Drone's four pilot inputs."""

    pitch: float = 0.0  # rad, nose down > 0 (forward)
    roll: float = 0.0  # rad, right side down > 0 (to the right)
    vz: float = 0.0  # m/s, up > 0
    yaw_rate: float = 0.0  # rad/s, counter-clockwise > 0

    def as_array(self) -> np.ndarray:
        return np.array([self.pitch, self.roll, self.vz, self.yaw_rate])


@dataclass(frozen=True)
class VehicleState:
    """True state of the drone (world frame REP-103, SI)."""

    t: float  # s
    position: np.ndarray  # m, (3,) world x, y, z (z = height above the floor)
    velocity_body: np.ndarray  # m/s, (2,) body x (forward), y (left)
    vz: float  # m/s, vertical speed, up > 0
    pitch: float  # rad
    roll: float  # rad
    yaw: float  # rad
    yaw_rate: float  # rad/s

    @property
    def velocity_world(self) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        vx, vy = self.velocity_body
        return np.array([c * vx - s * vy, s * vx + c * vy, self.vz])


@dataclass(frozen=True)
class Navdata:
    """What the drone reports (delayed and noisy), converted to SI/REP-103 at the boundary."""

    t: float  # s, time the sample was taken on the drone
    pitch: float  # rad
    roll: float  # rad
    yaw: float  # rad
    velocity_body: np.ndarray  # m/s, (2,)
    vz: float  # m/s
    altitude: float  # m


@dataclass
class _State:
    """Internal mutable integration state (private to :class:`TruthPlant`)."""

    x: np.ndarray  # [pitch, vbx, roll, vby]
    pos: np.ndarray  # (3,)
    vz: float
    yaw: float
    yaw_rate: float
    turbulence: np.ndarray = field(default_factory=lambda: np.zeros(2))


class TruthPlant:
    """The simulated AR.Drone.  ``step(command) -> Navdata`` advances by ``config.dt``.

    Parameters
    ----------
    config : PlantConfig
    position : (3,) array, optional
        Initial world position (m).
    yaw : float
        Initial yaw (rad).
    """

    def __init__(self, config: PlantConfig = PlantConfig(), position=(0.0, 0.0, 0.0),
                 yaw: float = 0.0):
        self.config = config
        c = config
        p = c.model_p
        mx = x_axis_model(p).resample(c.dt)
        my = y_axis_model(p).resample(c.dt)
        # Tilt and body-velocity rows of the axis models; position integrated in world frame.
        self._Fx, self._Gx = mx.F[:2, :2].copy(), mx.G[:2, 0].copy()
        self._Fy, self._Gy = my.F[:2, :2].copy(), my.G[:2, 0].copy()
        self._az = float(vertical_model(c.dt).F[0, 0])
        self._ar = float(yaw_rate_model(c.dt).F[0, 0])
        self._turb_a = math.exp(-c.dt / c.turbulence_tau)
        self._turb_b = c.turbulence_std * math.sqrt(1.0 - self._turb_a ** 2)
        self._rng = np.random.default_rng(c.seed)
        self.t = 0.0
        self._s = _State(x=np.zeros(4), pos=np.array(position, dtype=float), vz=0.0,
                         yaw=float(yaw), yaw_rate=0.0)
        self._commands = deque([np.zeros(4)] * c.command_delay_steps)
        first = self.measure()
        self._measurements = deque([first] * c.measurement_delay_steps)

    # ----------------------------------------------------------------------------------
    @property
    def state(self) -> VehicleState:
        """The true state now."""
        s = self._s
        return VehicleState(self.t, s.pos.copy(), np.array([s.x[1], s.x[3]]), s.vz,
                            float(s.x[0]), float(s.x[2]), float(s.yaw), s.yaw_rate)

    def battery_gain(self, t: float | None = None) -> float:
        """Relative actuator gain at flight time ``t`` (s): 1 falling linearly, floor 0.5."""
        t = self.t if t is None else t
        return max(0.5, 1.0 - self.config.battery_drift * t)

    def saturate(self, u: np.ndarray) -> np.ndarray:
        """Clip ``[pitch, roll, vz, yaw_rate]`` to the configured limits."""
        c = self.config
        lim = np.array([c.tilt_max, c.tilt_max, c.vz_max, c.yaw_rate_max])
        return np.clip(u, -lim, lim)

    def step(self, command: Command) -> Navdata:
        """Apply ``command`` (delayed, saturated) for one step; return the delayed navdata."""
        c = self.config
        self._commands.append(command.as_array())
        u = self.saturate(self._commands.popleft())
        s = self._s
        g = self.battery_gain()
        # Horizontal, body frame: the axis models, with the tilt->velocity coupling scaled by
        # the gain mismatch and the battery drift.
        k = c.gain_mismatch * g
        vx_old, vy_old = s.x[1], s.x[3]
        px = self._Fx[0, 0] * s.x[0] + self._Gx[0] * u[0]
        vx = k * (self._Fx[1, 0] * s.x[0] + self._Gx[1] * u[0]) + self._Fx[1, 1] * vx_old
        py = self._Fy[0, 0] * s.x[2] + self._Gy[0] * u[1]
        vy = k * (self._Fy[1, 0] * s.x[2] + self._Gy[1] * u[1]) + self._Fy[1, 1] * vy_old
        # Wind: world-frame acceleration rotated into the body frame.
        wind = np.asarray(c.wind_accel, dtype=float) + s.turbulence
        cy, sy = math.cos(s.yaw), math.sin(s.yaw)
        vx += c.dt * (cy * wind[0] + sy * wind[1])
        vy += c.dt * (-sy * wind[0] + cy * wind[1])
        if c.turbulence_std > 0:
            s.turbulence = self._turb_a * s.turbulence + self._turb_b * self._rng.standard_normal(2)
        # World position integrates the previous body velocity (thesis row [0, Ts, 1]).
        s.pos[0] += c.dt * (cy * vx_old - sy * vy_old)
        s.pos[1] += c.dt * (sy * vx_old + cy * vy_old)
        s.pos[2] = max(0.0, s.pos[2] + c.dt * s.vz)
        s.vz = self._az * s.vz + (1.0 - self._az) * g * u[2]
        s.yaw = float(wrap_angle(s.yaw + c.dt * s.yaw_rate))
        s.yaw_rate = self._ar * s.yaw_rate + (1.0 - self._ar) * u[3]
        s.x = np.array([px, vx, py, vy])
        self.t += c.dt
        self._measurements.append(self.measure())
        return self._measurements.popleft()

    def measure(self) -> Navdata:
        """A navdata sample of the present true state (draws the sensor noise)."""
        c, s, r = self.config, self._s, self._rng
        att = c.attitude_noise * r.standard_normal(3) if c.attitude_noise > 0 else np.zeros(3)
        vel = c.velocity_noise * r.standard_normal(3) if c.velocity_noise > 0 else np.zeros(3)
        alt = c.altitude_noise * r.standard_normal() if c.altitude_noise > 0 else 0.0
        return Navdata(t=self.t, pitch=float(s.x[0] + att[0]), roll=float(s.x[2] + att[1]),
                       yaw=float(wrap_angle(s.yaw + att[2])),
                       velocity_body=np.array([s.x[1] + vel[0], s.x[3] + vel[1]]),
                       vz=float(s.vz + vel[2]), altitude=float(s.pos[2] + alt))
