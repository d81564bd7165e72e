"""The drone's horizontal disturbance, estimated online from navdata alone.

The identified axis models with air-relative drag (docs/ardrone.md, ``dv/dt = c1 (c2 sin(tilt)
- (v - w))``), per body axis and navdata period ``Ts``::

    v(k+1) = F11 v(k) + F10 tilt(k) + (1 - F11) w_b(k)       w_b = R(yaw)' w (body frame)
    w(k+1) = w(k) + n_w                       (random walk, q = sigma_w^2 2 Ts / tau)
    b(k+1) = b(k) + n_b                       (the accelerometer's bias, a slow walk)

measured by the navdata's body velocity, ``v + n_v``, and, where the link reports it, its
accelerometer, ``a = c1 (w_b - v) + b + n_a`` with ``c1 = (1 - F11) / Ts``: the thrust is along
the body z axis, so the horizontal specific force is the rotor drag alone (Bristeau et al.
2011, how the AR.Drone's own firmware estimates its velocity).  ``w`` is the air velocity the
drag pulls the drone towards -- the wind, plus whatever the model misses (a gain mismatch of
the tilt coupling shows up here too), which is what an offset-free controller needs.  The
velocity channel alone sees a gust only through its slow effect on ``v`` (1 - F11 = 0.01 per
step); the accelerometer sees it at once, and the velocity channel calibrates its bias.

The two body axes share the model and the (isotropic) noises, so the filter runs on complex
numbers ``x + i y``: a real 2x2 block ``[[a, -c], [c, a]]`` is ``a + i c``, a transpose a
conjugate, and a yaw change ``d`` multiplies the world-fixed velocities ``v`` and ``w`` by
``exp(-i d)`` while the body-fixed bias stays -- exact, where per-axis filters would drop the
cross-axis covariance a turn creates.  Three complex states, a 3x3 Hermitian covariance, in
plain Python numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..model import THESIS_P, THESIS_TS, x_axis_model, y_axis_model
from ..units import body_to_world
from ..messages import Navdata


@dataclass(frozen=True)
class WindSettings:
    """Noise model of the estimator (SI); checked on construction."""

    velocity_std: float = 0.03  # m/s, navdata velocity noise
    model_std: float = 0.005  # m/s per step, what the velocity model misses
    gust_std: float = 1.0  # m/s, how much the air velocity moves ...
    gust_tau: float = 2.0  # s ... and how fast
    initial_std: float = 2.0  # m/s, the air velocity before any data
    accel_std: float = 0.1  # m/s^2, the accelerometer's noise per sample
    bias_std: float = 0.3  # m/s^2, its bias before any data
    bias_walk: float = 0.02  # m/s^2 per sqrt(s), how fast the bias may wander

    def __post_init__(self):
        for name in ("velocity_std", "model_std", "gust_std", "gust_tau", "initial_std",
                     "accel_std", "bias_std", "bias_walk"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and 0 < v < math.inf):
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
            raise ValueError("the x and y velocity poles differ: one complex filter for both "
                             "axes needs them equal")
        self._c1 = (1.0 - self._f11) / Ts  # 1/s, the drag coefficient
        self._q = (s.model_std ** 2, s.gust_std ** 2 * 2.0 * Ts / s.gust_tau,
                   s.bias_walk ** 2 * Ts)
        self._r = s.velocity_std ** 2
        self._ra = s.accel_std ** 2
        self._last: Navdata | None = None
        self._yaw = 0.0  # rad, the body frame the state is in
        self._x = (0j, 0j, 0j)  # v (m/s), w (m/s), b (m/s^2), body frame, x + i y
        # the covariance per axis: the diagonal (real) p00, p11, p22 and the upper triangle
        # (complex) p01, p02, p12
        self._p = (1.0, s.initial_std ** 2, s.bias_std ** 2, 0j, 0j, 0j)

    @property
    def wind(self) -> tuple[float, float]:
        """The air velocity (m/s, world)."""
        w = self._x[1]
        return body_to_world(self._yaw, w.real, w.imag)

    gain = 1.0  # the tilt coupling against the identified model's: taken as exact (an
    # estimated gain state bought S1 nothing, docs/results.md; the budget's oracle knows it)

    @property
    def wind_std(self) -> float:
        """1-sigma of the air velocity (m/s, per axis)."""
        return math.sqrt(self._p[1])

    @property
    def accel_bias(self) -> tuple[float, float]:
        """The accelerometer's estimated bias (m/s^2, body x, y)."""
        b = self._x[2]
        return b.real, b.imag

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
            _, w, b = self._x
            _, p11, p22, _, _, p12 = self._p
            v, p00, p01, p02 = complex(*nav.velocity_body), self._r, 0j, 0j
        else:
            f = self._f11
            g = 1.0 - f
            qv, qw, qb = self._q
            v, w, b = self._x
            p00, p11, p22, p01, p02, p12 = self._p
            f10x, f10y = self._f10
            # predict over the last k periods, in the last sample's body frame, the tilt
            # interpolated between the two samples (k = 1: the last sample's)
            for j in range(k):
                a = j / k
                v = f * v + g * w + complex(f10x * (last.pitch + a * (nav.pitch - last.pitch)),
                                            f10y * (last.roll + a * (nav.roll - last.roll)))
                # P <- F P F' + Q, F = [[f, g, 0], [0, 1, 0], [0, 0, 1]]
                p00 = f * f * p00 + 2.0 * f * g * p01.real + g * g * p11 + qv
                p01 = f * p01 + g * p11
                p02 = f * p02 + g * p12
                p11 += qw
                p22 += qb
            self._x, self._p = (v, w, b), (p00, p11, p22, p01, p02, p12)
            self._turn(nav.yaw)
            v, w, b = self._x
            p00, p11, p22, p01, p02, p12 = self._p
        # Each measurement z = h x + n (var r per axis): y = P h', s = h P h' + r,
        # x += y (z - h x) / s, P -= y y^H / s.  The velocity, h = (1, 0, 0):
        y1, y2 = p01.conjugate(), p02.conjugate()
        sv = p00 + self._r
        e = (complex(*nav.velocity_body) - v) / sv
        v, w, b = v + p00 * e, w + y1 * e, b + y2 * e
        p00, p11, p22, p01, p02, p12 = (p00 - p00 * p00 / sv, p11 - abs(y1) ** 2 / sv,
                                        p22 - abs(y2) ** 2 / sv, p01 - p00 * p01 / sv,
                                        p02 - p00 * p02 / sv, p12 - y1 * p02 / sv)
        if nav.accel_body is not None:  # the accelerometer, h = (-c1, c1, 1)
            c = self._c1
            y0 = c * (p01 - p00) + p02
            y1 = c * (p11 - p01.conjugate()) + p12
            y2 = c * (p12.conjugate() - p02.conjugate()) + p22
            sa = (c * (y1 - y0) + y2).real + self._ra
            e = (complex(*nav.accel_body) - (c * (w - v) + b)) / sa
            v, w, b = v + y0 * e, w + y1 * e, b + y2 * e
            p00, p11, p22 = (p00 - abs(y0) ** 2 / sa, p11 - abs(y1) ** 2 / sa,
                             p22 - abs(y2) ** 2 / sa)
            p01, p02, p12 = (p01 - y0 * y1.conjugate() / sa, p02 - y0 * y2.conjugate() / sa,
                             p12 - y1 * y2.conjugate() / sa)
        self._x = (v, w, b)
        self._p = (p00, p11, p22, p01, p02, p12)

    def _turn(self, yaw: float) -> None:
        """Carry the state to the body frame of ``yaw``: the drone's velocity and the air's
        are world-fixed, so their body components turn by the opposite of the yaw change
        (``exp(-i d)``, and with them their covariance with the bias, which is the sensor's,
        body-fixed)."""
        dy = yaw - self._yaw
        self._yaw = yaw
        if dy != 0.0:
            r = complex(math.cos(dy), -math.sin(dy))
            (v, w, b), p = self._x, self._p
            self._x = (v * r, w * r, b)
            self._p = (*p[:4], p[4] * r, p[5] * r)
