"""The "truth" simulator: four AR.Drone axes with saturation, delays, noise, wind and drift.

Horizontal dynamics are the identified axis models (:mod:`mpc_landing.model`) in the body
frame: tilt follows the commanded tilt, body velocity follows the tilt.  The world position
integrates the body velocity rotated by the yaw, so at zero yaw the x axis is exactly the
thesis model.  Vertical speed and yaw rate are first order.  On top of that:

* command saturation (tilt, vertical speed, yaw rate), applied when the command reaches the
  drone;
* a command delay and a measurement delay, each a whole number of plant steps;
* additive Gaussian sensor noise on attitude, velocity and altitude;
* wind through the air-relative drag of the identified model: the body velocity relaxes
  towards the wind's, ``v(k+1) = F11 v + F10 tilt + G1 u + (1 - F11) w`` (the discrete form
  of ``dv/dt = c1 (c2 sin(tilt) - (v - w))``, docs/ardrone.md), with ``w`` the world wind
  velocity -- a steady mean plus a first-order Gauss-Markov gust -- rotated into the body frame;
* an accelerometer: the horizontal specific force in the body frame is the drag alone (the
  thrust is along the body z axis), ``c1 (w_b - v)``, with a constant bias and white noise
  (its own Generator, so the other noise streams do not depend on it);
* battery drift: the tilt->velocity and vertical-speed gains fall linearly with flight time;
* parameter mismatch against the design model (a gain factor on the tilt->velocity coupling,
  and one on the drag coefficient: the drone's velocity and its accelerometer both see it).

All randomness comes from ``numpy.random.Generator`` s seeded from :class:`PlantConfig`'s
``seed``: one for the motion and navdata noise, one for the accelerometer's.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..model import (THESIS_P, THESIS_TS, vertical_model, x_axis_model, y_axis_model,
                    yaw_rate_model)
from ..units import wrap_angle
from ..messages import Command, ControlState, Navdata


def _check(cond: bool, name: str, msg: str):
    if not cond:
        raise ValueError(f"{name}: {msg}")


_BLOCK = 1024  # standard normals drawn per Generator call


class _Normals:
    """A Generator's standard normals, drawn ahead in blocks and handed out in order: the
    Generator fills an array in the order single draws would come, so the stream is the same
    as drawing ``k`` at a time."""

    def __init__(self, rng: np.random.Generator):
        self._rng, self._buf, self._i = rng, [], 0

    def take(self, k: int) -> list[float]:
        i = self._i
        if i + k > len(self._buf):
            self._buf = self._buf[i:] + self._rng.standard_normal(_BLOCK).tolist()
            i = 0
        self._i = i + k
        return self._buf[i:i + k]


_FLYING = ControlState.FLYING  # (an Enum member read costs ~70 ns; every step reads it)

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
    yaw_rate_noise: float = 0.0  # rad/s, std of yaw-rate noise, >= 0
    accelerometer: bool = True  # navdata carries the horizontal specific force
    accel_noise: float = 0.0  # m/s^2, std of the accelerometer's white noise, >= 0
    accel_bias: tuple[float, float] = (0.0, 0.0)  # m/s^2, its constant bias, body x, y
    wind_mean: tuple[float, float] = (0.0, 0.0)  # m/s, steady world-frame wind velocity
    gust_std: float = 0.0  # m/s, stationary std of the gust velocity per axis, >= 0
    gust_tau: float = 2.0  # s, correlation time of the gusts, > 0
    battery_drift: float = 0.0  # 1/s, relative gain loss per second of flight, [0, 0.01]
    gain_mismatch: float = 1.0  # -, truth/design ratio of the tilt->velocity gain, (0, 3]
    drag_mismatch: float = 1.0  # -, truth/design ratio of the drag coefficient c1, (0, 3]
    endurance: float = 720.0  # s, flight time on a full charge (AR.Drone 2: ~12 min), > 0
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
                     "altitude_noise", "yaw_rate_noise", "accel_noise", "gust_std"):
            _check(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")
        _check(self.gust_tau > 0, "gust_tau", "must be > 0 s")
        _check(0 <= self.battery_drift <= 0.01, "battery_drift",
               f"must be in [0, 0.01] 1/s, got {self.battery_drift}")
        _check(0 < self.gain_mismatch <= 3, "gain_mismatch",
               f"must be in (0, 3], got {self.gain_mismatch}")
        _check(0 < self.drag_mismatch <= 3, "drag_mismatch",
               f"must be in (0, 3], got {self.drag_mismatch}")
        _check(len(self.wind_mean) == 2, "wind_mean", "must have two components (x, y)")
        _check(len(self.accel_bias) == 2, "accel_bias", "must have two components (x, y)")
        _check(self.endurance > 0, "endurance", f"must be > 0 s, got {self.endurance}")

    @property
    def command_delay_steps(self) -> int:
        """Command delay in whole plant steps."""
        return int(round(self.command_delay / self.dt))

    @property
    def measurement_delay_steps(self) -> int:
        """Measurement delay in whole plant steps."""
        return int(round(self.measurement_delay / self.dt))


class VehicleState(NamedTuple):
    """True state of the drone (world frame REP-103, SI)."""

    t: float  # s
    position: tuple[float, float, float]  # m, world x, y, z (z = height above the floor)
    velocity_body: tuple[float, float]  # m/s, body x (forward), y (left)
    vz: float  # m/s, vertical speed, up > 0
    pitch: float  # rad
    roll: float  # rad
    yaw: float  # rad
    yaw_rate: float  # rad/s


@dataclass
class _State:
    """Internal mutable integration state (private to :class:`TruthPlant`), plain floats."""

    pitch: float
    vbx: float
    roll: float
    vby: float
    pos: list  # [x, y, z]
    vz: float
    yaw: float
    yaw_rate: float
    gust: tuple = (0.0, 0.0)  # m/s, world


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
        # (the drag mismatch scales 1 - F11, the drag's share of the velocity per step)
        kd = c.drag_mismatch
        self._Fx = (float(mx.F[0, 0]), float(mx.F[1, 0]), 1.0 - kd * (1.0 - float(mx.F[1, 1])))
        self._Gx = (float(mx.G[0, 0]), float(mx.G[1, 0]))
        self._Fy = (float(my.F[0, 0]), float(my.F[1, 0]), 1.0 - kd * (1.0 - float(my.F[1, 1])))
        self._Gy = (float(my.G[0, 0]), float(my.G[1, 0]))
        self._az = float(vertical_model(c.dt).F[0, 0])
        self._ar = float(yaw_rate_model(c.dt).F[0, 0])
        self._gust_a = math.exp(-c.dt / c.gust_tau)
        self._gust_b = c.gust_std * math.sqrt(1.0 - self._gust_a ** 2)
        self._c1 = (1.0 - self._Fx[2]) / c.dt  # 1/s, the drag of dv/dt = ... - c1 (v - w)
        self._noise = _Normals(np.random.default_rng(c.seed))
        self._accel_noise = _Normals(np.random.default_rng([c.seed, 1]))
        self._lim = (c.tilt_max, c.tilt_max, c.vz_max, c.yaw_rate_max)
        self.t = 0.0
        self._s = _State(0.0, 0.0, 0.0, 0.0, [float(v) for v in position], 0.0,
                         float(yaw), 0.0)
        self._commands: deque = deque([Command()] * c.command_delay_steps)
        first = self.measure()
        self._measurements = deque([first] * c.measurement_delay_steps)

    # ----------------------------------------------------------------------------------
    @property
    def state(self) -> VehicleState:
        """The true state now."""
        s = self._s
        return VehicleState(self.t, (s.pos[0], s.pos[1], s.pos[2]), (s.vbx, s.vby), s.vz,
                            s.pitch, s.roll, s.yaw, s.yaw_rate)

    @property
    def position(self) -> tuple[float, float, float]:
        """The true world position now (m)."""
        p = self._s.pos
        return (p[0], p[1], p[2])

    @property
    def wind(self) -> tuple[float, float]:
        """The true world wind velocity now (m/s): the mean plus the gust."""
        g, m = self._s.gust, self.config.wind_mean
        return m[0] + g[0], m[1] + g[1]

    def rest(self) -> None:
        """Resting on a surface: no tilt, no velocity, no yaw rate (the position stays), and
        no command in the delay line (the motors were off)."""
        s = self._s
        s.pitch = s.vbx = s.roll = s.vby = s.vz = s.yaw_rate = 0.0
        self._commands = deque([Command()] * self.config.command_delay_steps)

    def battery_gain(self, t: float | None = None) -> float:
        """Relative actuator gain at flight time ``t`` (s): 1 falling linearly, floor 0.5."""
        g = 1.0 - self.config.battery_drift * (self.t if t is None else t)
        return g if g > 0.5 else 0.5

    def _accel(self) -> tuple[float, float] | None:
        """The accelerometer's horizontal reading now (m/s^2, body): the drag, bias, noise."""
        c, s = self.config, self._s
        if not c.accelerometer:
            return None
        nx, ny = self._accel_noise.take(2)
        k, sd = self._c1, c.accel_noise
        wx, wy = c.wind_mean[0] + s.gust[0], c.wind_mean[1] + s.gust[1]
        cy, sy = math.cos(s.yaw), math.sin(s.yaw)
        return (k * (cy * wx + sy * wy - s.vbx) + c.accel_bias[0] + sd * nx,
                k * (-sy * wx + cy * wy - s.vby) + c.accel_bias[1] + sd * ny)

    def step(self, command: Command) -> Navdata:
        """Apply ``command`` (delayed, saturated) for one step; return the delayed navdata."""
        c, dt = self.config, self.config.dt
        cmds = self._commands
        cmds.append(command)
        u = cmds.popleft()
        # saturation (conditional expressions: a min/max pair costs 0.2 us, 30x these)
        tl, zl, rl = self._lim[0], self._lim[2], self._lim[3]
        u0, u1, u2, u3 = u
        u0 = tl if u0 > tl else -tl if u0 < -tl else u0
        u1 = tl if u1 > tl else -tl if u1 < -tl else u1
        u2 = zl if u2 > zl else -zl if u2 < -zl else u2
        u3 = rl if u3 > rl else -rl if u3 < -rl else u3
        s = self._s
        g = self.battery_gain()
        # Horizontal, body frame: the axis models, with the tilt->velocity coupling scaled by
        # the gain mismatch and the battery drift.
        k = c.gain_mismatch * g
        Fx, Gx, Fy, Gy = self._Fx, self._Gx, self._Fy, self._Gy
        vx_old, vy_old = s.vbx, s.vby
        px = Fx[0] * s.pitch + Gx[0] * u0
        vx = k * (Fx[1] * s.pitch + Gx[1] * u0) + Fx[2] * vx_old
        py = Fy[0] * s.roll + Gy[0] * u1
        vy = k * (Fy[1] * s.roll + Gy[1] * u1) + Fy[2] * vy_old
        # Wind: the air-relative drag pulls the body velocity towards the wind's.
        wx, wy = c.wind_mean[0] + s.gust[0], c.wind_mean[1] + s.gust[1]
        cy, sy = math.cos(s.yaw), math.sin(s.yaw)
        vx += (1.0 - Fx[2]) * (cy * wx + sy * wy)
        vy += (1.0 - Fy[2]) * (-sy * wx + cy * wy)
        if c.gust_std > 0:  # this step's 2 gust normals, then the navdata's 8
            n = self._noise.take(10)
            a, b = self._gust_a, self._gust_b
            s.gust = (a * s.gust[0] + b * n[0], a * s.gust[1] + b * n[1])
        else:
            n = [0.0, 0.0, *self._noise.take(8)]
        # World position integrates the previous body velocity (thesis row [0, Ts, 1]).
        pos = s.pos
        pos[0] += dt * (cy * vx_old - sy * vy_old)
        pos[1] += dt * (sy * vx_old + cy * vy_old)
        z = pos[2] + dt * s.vz
        pos[2] = z if z > 0.0 else 0.0
        s.vz = self._az * s.vz + (1.0 - self._az) * g * u2
        # Yawing turns the body frame under the velocity, not the velocity: the body components
        # of the (world-fixed) velocity turn by -d (no force turns the drone's path).
        d = dt * s.yaw_rate
        s.yaw = wrap_angle(s.yaw + d)
        s.yaw_rate = self._ar * s.yaw_rate + (1.0 - self._ar) * u3
        cd, sd = math.cos(d), math.sin(d)
        s.pitch, s.vbx, s.roll, s.vby = px, cd * vx + sd * vy, py, -sd * vx + cd * vy
        self.t += dt
        self._measurements.append(self._navdata(n, 2))
        return self._measurements.popleft()

    def measure(self) -> Navdata:
        """A navdata sample of the present true state (draws the sensor noise)."""
        return self._navdata(self._noise.take(8), 0)

    def _navdata(self, n: list[float], i: int) -> Navdata:
        """The navdata of the present true state with the normals ``n[i:i + 8]``."""
        c, s = self.config, self._s
        na, nv, nh = c.attitude_noise, c.velocity_noise, c.altitude_noise
        battery = 1.0 - self.t / c.endurance
        return Navdata(self.t, s.pitch + na * n[i], s.roll + na * n[i + 1],
                       wrap_angle(s.yaw + na * n[i + 2]),
                       (s.vbx + nv * n[i + 3], s.vby + nv * n[i + 4]), s.vz + nv * n[i + 5],
                       s.pos[2] + nh * n[i + 6], s.yaw_rate + c.yaw_rate_noise * n[i + 7],
                       _FLYING,
                       battery if battery > 0.0 else 0.0, self._accel())
