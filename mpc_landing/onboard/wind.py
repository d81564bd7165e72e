"""The drone's horizontal disturbance, estimated online from navdata alone.

The identified axis models with air-relative drag (notes/ardrone.md, ``dv/dt = c1 (c2 sin(tilt)
- (v - w))``), per body axis and navdata period ``Ts``::

    v(k+1) = F11 v(k) + F10 tilt(k) + (1 - F11) w_b(k)       w_b = R(yaw)' w (body frame)
    w(k+1) = w(k) + n_w                       (random walk, q = sigma_w^2 2 Ts / tau)

with the measured body velocity as the measurement of ``v``.  ``w`` is the air velocity the
drag pulls the drone towards -- the wind, plus whatever the model misses (a gain mismatch of
the tilt coupling shows up here too), which is what an offset-free controller needs.  Two
2-state Kalman filters (one per body axis) in plain floats, sharing one covariance (it is the
same for both); when the drone yaws by ``d``, the means turn by ``-d`` in the body frame (both
velocities are world-fixed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..model import THESIS_P, THESIS_TS, x_axis_model, y_axis_model
from ..units import body_to_world, world_to_body
from ..vehicle.base import Navdata


@dataclass(frozen=True)
class WindSettings:
    """Noise model of the estimator (SI); checked on construction."""

    velocity_std: float = 0.03  # m/s, navdata velocity noise
    model_std: float = 0.005  # m/s per step, what the velocity model misses
    gust_std: float = 1.0  # m/s, how much the air velocity moves ...
    gust_tau: float = 2.0  # s ... and how fast
    initial_std: float = 2.0  # m/s, the air velocity before any data

    def __post_init__(self):
        for name in ("velocity_std", "model_std", "gust_std", "gust_tau", "initial_std"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 < v < math.inf):
                raise ValueError(f"{name} must be > 0 and finite, got {v!r}")


class WindEstimator:
    def __init__(self, settings: WindSettings = WindSettings(), model_p=THESIS_P,
                 Ts: float = THESIS_TS):
        self.settings = s = settings
        mx, my = x_axis_model(model_p).resample(Ts), y_axis_model(model_p).resample(Ts)
        self.Ts = Ts
        self._f10 = (float(mx.F[1, 0]), float(my.F[1, 0]))
        self._f11 = float(mx.F[1, 1])
        if abs(float(my.F[1, 1]) - self._f11) > 1e-9:
            raise ValueError("the x and y velocity poles differ: one world-frame filter "
                             "per axis needs them equal")
        self._q = (s.model_std ** 2, s.gust_std ** 2 * 2.0 * Ts / s.gust_tau)
        self._r = s.velocity_std ** 2
        self._last: Navdata | None = None
        self._yaw = 0.0  # rad, the body frame the state is in
        self._v = (0.0, 0.0)  # m/s, the drone's body velocity (x, y)
        self._w = (0.0, 0.0)  # m/s, the air's, in the same frame
        # The covariance (var v, cov v w, var w) is the same for both axes: they start alike
        # and share F11, the noises and the measurement, so it stays isotropic and a turn of
        # the frame leaves it unchanged.
        self._pc = (1.0, 0.0, s.initial_std ** 2)

    @property
    def wind(self) -> tuple[float, float]:
        """The air velocity (m/s, world)."""
        return body_to_world(self._yaw, *self._w)

    @property
    def wind_std(self) -> float:
        """1-sigma of the air velocity (m/s, per axis)."""
        return math.sqrt(self._pc[2])

    MAX_PERIODS = 4  # a longer gap between samples restarts the velocity

    def update(self, nav: Navdata) -> None:
        """Fuse a navdata sample.  Samples come every ``k`` control periods (k = 1 in the
        simulation, 2 from the AR.Drone's 15 Hz demo navdata; ``k`` is the sample interval
        rounded to periods, the tilt interpolated over it); the same sample again is no news; a gap
        of more than :attr:`MAX_PERIODS` restarts the velocity."""
        last = self._last
        if last is not None and nav.t == last.t:
            return
        self._last = nav
        k = 0 if last is None else round((nav.t - last.t) / self.Ts)
        if not 1 <= k <= self.MAX_PERIODS:
            if last is None:
                self._yaw = nav.yaw
            self._turn(nav.yaw)
            self._v = nav.velocity_body
            self._pc = (self._r, 0.0, self._pc[2])
            return
        f = self._f11
        g = 1.0 - f
        qv, qw = self._q
        pvv, pvw, pww = self._pc
        (vx, vy), (wx, wy) = self._v, self._w
        # predict over the last k periods, in the last sample's body frame, the tilt
        # interpolated between the two samples (k = 1: the last sample's)
        for j in range(k):
            a = j / k
            pitch = last.pitch + a * (nav.pitch - last.pitch)
            roll = last.roll + a * (nav.roll - last.roll)
            vx, vy = (f * vx + g * wx + self._f10[0] * pitch,
                      f * vy + g * wy + self._f10[1] * roll)
            pvv, pvw, pww = f * f * pvv + 2 * f * g * pvw + g * g * pww + qv, \
                f * pvw + g * pww, pww + qw
        self._v = (vx, vy)
        self._turn(nav.yaw)
        # update with the measured body velocity
        (vx, vy), (wx, wy) = self._v, self._w
        zx, zy = nav.velocity_body
        sv = pvv + self._r
        kv, kw = pvv / sv, pvw / sv
        ex, ey = zx - vx, zy - vy
        self._v = (vx + kv * ex, vy + kv * ey)
        self._w = (wx + kw * ex, wy + kw * ey)
        self._pc = ((1 - kv) * pvv, (1 - kv) * pvw, pww - kw * pvw)

    def _turn(self, yaw: float) -> None:
        """Carry the state to the body frame of ``yaw``: the drone's velocity and the air's
        are world-fixed, so their body components turn by the opposite of the yaw change."""
        d = yaw - self._yaw
        self._yaw = yaw
        if d != 0.0:
            self._v, self._w = world_to_body(d, *self._v), world_to_body(d, *self._w)
