"""Kalman fusion of camera fixes of the pad with odometry.

State (world frame REP-103, SI)::

    x = [rx, ry, vx, vy, psi, omega]

``r`` the pad's position relative to the drone (pad - drone), ``v`` the pad's velocity,
``psi`` the pad's yaw relative to the drone's (pad - drone), ``omega`` the pad's yaw rate.

Prediction over ``dt`` with the drone's odometry as input (navdata velocity rotated by its
yaw, and its yaw rate): ``r += dt (v - v_drone)``, ``psi += dt (omega - r_drone)``; the pad's
velocity and yaw rate are random walks driven by white acceleration noise (process noise
``G G' sigma^2`` with ``G = [dt^2/2, dt]``, as PX4's landing-target estimator), plus the
odometry's own noise on ``r`` and ``psi``.

Updates:

* a camera fix ``z = [rx, ry(, psi)]`` (:func:`fix_to_measurement` turns a detector's pixel
  into it with the camera model, the attitude and the height at the time of the frame);
* the robot's odometry ``z = [vx, vy]`` when it is available.

Fixes arrive late (video latency): the filter keeps a short history of its predictions and,
for a fix stamped ``t_fix < now``, goes back to ``t_fix``, updates there and replays the stored
odometry to now -- latency costs no accuracy.  Every update is gated: a fix whose normalised
innovation squared exceeds :data:`GATE_CHI2` for its degrees of freedom is rejected.  With no
accepted fix for ``lost_after`` seconds the target is lost; the next fix re-initialises.

The state splits exactly: the yaw pair ``(psi, omega)`` never correlates with the position
quartet (no model term or measurement couples them), so the covariance is kept as its blocks
-- ``A = cov(r)``, ``B = cov(r, v)``, ``C = cov(v)`` and the yaw pair's ``Y`` -- in plain
floats.  The math (:func:`cv_predict`, :func:`cv_update`) is pure and stays apart from the
bookkeeping (DESIGN.md, after PX4's KalmanFilter / LandingTargetEstimator split); tests check
it against filterpy's full-matrix filter.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..units import wrap_angle
from ..vision.camera import Pose

# chi^2 quantiles (99 %) for 1, 2, 3 degrees of freedom: the gate of a measurement update.
GATE_CHI2 = {1: 6.635, 2: 9.210, 3: 11.345}
NX = 6

# The filter's numbers, all plain floats:
#   x = (rx, ry, vx, vy, psi, omega)
#   p = (a0, a1, a2,  b00, b01, b10, b11,  c0, c1, c2,  y0, y1, y2)
# with A = [[a0, a1], [a1, a2]] = cov(r), B = [[b00, b01], [b10, b11]] = cov(r, v),
# C = [[c0, c1], [c1, c2]] = cov(v), Y = [[y0, y1], [y1, y2]] = cov(psi, omega).
# q = (qrr, qrv, qvv, qyy, qyw, qww): the process noise of one prediction, per axis.


def cv_predict(x: tuple, p: tuple, dt: float, u: tuple, q: tuple) -> tuple[tuple, tuple]:
    """``x = F x - dt [u0, u1, 0, 0, u2, 0]``, ``P = F P F' + Q`` with ``F = I + dt E``
    (``E`` adds v to r and omega to psi): the constant-velocity model, by blocks."""
    rx, ry, vx, vy, psi, om = x
    a0, a1, a2, b00, b01, b10, b11, c0, c1, c2, y0, y1, y2 = p
    qrr, qrv, qvv, qyy, qyw, qww = q
    d2 = dt * dt
    x = (rx + dt * (vx - u[0]), ry + dt * (vy - u[1]), vx, vy,
         wrap_angle(psi + dt * (om - u[2])), om)
    p = (a0 + 2.0 * dt * b00 + d2 * c0 + qrr, a1 + dt * (b01 + b10) + d2 * c1,
         a2 + 2.0 * dt * b11 + d2 * c2 + qrr,
         b00 + dt * c0 + qrv, b01 + dt * c1, b10 + dt * c1, b11 + dt * c2 + qrv,
         c0 + qvv, c1, c2 + qvv,
         y0 + 2.0 * dt * y1 + d2 * y2 + qyy, y1 + dt * y2 + qyw, y2 + qww)
    return x, p


def cv_update(x: tuple, p: tuple, z: tuple, R: tuple, z_psi: float | None = None,
              var_psi: float | None = None) -> tuple[tuple, tuple, tuple, float]:
    """Kalman update with a fix of the relative position ``z = (rx, ry)``, covariance
    ``R = (r0, r1, r2)`` (symmetric 2x2), and optionally of the relative yaw ``z_psi``
    (variance ``var_psi``; its innovation wrapped to [-pi, pi)).  Joseph form by blocks
    (``(I - KH) P (I - KH)' + K R K'``).  Returns ``(x, p, innovation, nis)``."""
    rx, ry, vx, vy, psi, om = x
    a0, a1, a2, b00, b01, b10, b11, c0, c1, c2, y0, y1, y2 = p
    r0, r1, r2 = R
    e0, e1 = z[0] - rx, z[1] - ry
    s0, s1, s2 = a0 + r0, a1 + r1, a2 + r2  # S = A + R
    det = s0 * s2 - s1 * s1
    i0, i1, i2 = s2 / det, -s1 / det, s0 / det  # S^-1
    nis = e0 * (i0 * e0 + i1 * e1) + e1 * (i1 * e0 + i2 * e1)
    # gains K_r = A S^-1, K_v = B' S^-1 (general 2x2, row-major)
    k0, k1, k2, k3 = a0 * i0 + a1 * i1, a0 * i1 + a1 * i2, a1 * i0 + a2 * i1, a1 * i1 + a2 * i2
    g0, g1 = b00 * i0 + b10 * i1, b00 * i1 + b10 * i2
    g2, g3 = b01 * i0 + b11 * i1, b01 * i1 + b11 * i2
    # A+ = M A M' + K_r R K_r', M = I - K_r
    m0, m1, m2, m3 = 1.0 - k0, -k1, -k2, 1.0 - k3
    ma0, ma1 = m0 * a0 + m1 * a1, m0 * a1 + m1 * a2  # M A
    ma2, ma3 = m2 * a0 + m3 * a1, m2 * a1 + m3 * a2
    kr0, kr1 = k0 * r0 + k1 * r1, k0 * r1 + k1 * r2  # K_r R
    kr2, kr3 = k2 * r0 + k3 * r1, k2 * r1 + k3 * r2
    A0 = ma0 * m0 + ma1 * m1 + kr0 * k0 + kr1 * k1
    A1 = ma0 * m2 + ma1 * m3 + kr0 * k2 + kr1 * k3
    A2 = ma2 * m2 + ma3 * m3 + kr2 * k2 + kr3 * k3
    # B+ = M (B - A K_v') + K_r R K_v'
    n00 = b00 - (a0 * g0 + a1 * g1)
    n01 = b01 - (a0 * g2 + a1 * g3)
    n10 = b10 - (a1 * g0 + a2 * g1)
    n11 = b11 - (a1 * g2 + a2 * g3)
    B00 = m0 * n00 + m1 * n10 + kr0 * g0 + kr1 * g1
    B01 = m0 * n01 + m1 * n11 + kr0 * g2 + kr1 * g3
    B10 = m2 * n00 + m3 * n10 + kr2 * g0 + kr3 * g1
    B11 = m2 * n01 + m3 * n11 + kr2 * g2 + kr3 * g3
    # C+ = C - K_v B - (K_v B)' + K_v S K_v'
    kb0, kb1 = g0 * b00 + g1 * b10, g0 * b01 + g1 * b11  # K_v B
    kb2, kb3 = g2 * b00 + g3 * b10, g2 * b01 + g3 * b11
    ks0, ks1 = g0 * s0 + g1 * s1, g0 * s1 + g1 * s2  # K_v S
    ks2, ks3 = g2 * s0 + g3 * s1, g2 * s1 + g3 * s2
    C0 = c0 - 2.0 * kb0 + ks0 * g0 + ks1 * g1
    C1 = c1 - kb1 - kb2 + ks0 * g2 + ks1 * g3
    C2 = c2 - 2.0 * kb3 + ks2 * g2 + ks3 * g3
    rx, ry = rx + k0 * e0 + k1 * e1, ry + k2 * e0 + k3 * e1
    vx, vy = vx + g0 * e0 + g1 * e1, vy + g2 * e0 + g3 * e1
    if z_psi is None or var_psi is None:
        return ((rx, ry, vx, vy, psi, om),
                (A0, A1, A2, B00, B01, B10, B11, C0, C1, C2, y0, y1, y2), (e0, e1), nis)
    # the yaw pair, a scalar measurement of psi
    e = wrap_angle(z_psi - psi)
    sy = y0 + var_psi
    h0, h1 = y0 / sy, y1 / sy
    m = 1.0 - h0
    Y0 = m * m * y0 + h0 * h0 * var_psi
    Y1 = m * (y1 - y0 * h1) + h0 * var_psi * h1
    Y2 = y2 - 2.0 * h1 * y1 + h1 * h1 * sy
    return ((rx, ry, vx, vy, wrap_angle(psi + h0 * e), om + h1 * e),
            (A0, A1, A2, B00, B01, B10, B11, C0, C1, C2, Y0, Y1, Y2), (e0, e1, e),
            nis + e * e / sy)


def swap_rv(x: tuple, p: tuple) -> tuple[tuple, tuple]:
    """The state with the roles of r and v exchanged (``cv_update`` on the swapped state
    observes the velocity).  Its own inverse."""
    rx, ry, vx, vy, psi, om = x
    a0, a1, a2, b00, b01, b10, b11, c0, c1, c2, y0, y1, y2 = p
    return (vx, vy, rx, ry, psi, om), (c0, c1, c2, b00, b10, b01, b11, a0, a1, a2, y0, y1, y2)


def blocks_to_matrix(p: tuple) -> np.ndarray:
    """The 6x6 covariance of the blocks ``p`` (state order ``rx, ry, vx, vy, psi, omega``)."""
    a0, a1, a2, b00, b01, b10, b11, c0, c1, c2, y0, y1, y2 = p
    return np.array([[a0, a1, b00, b01, 0.0, 0.0], [a1, a2, b10, b11, 0.0, 0.0],
                     [b00, b10, c0, c1, 0.0, 0.0], [b01, b11, c1, c2, 0.0, 0.0],
                     [0.0, 0.0, 0.0, 0.0, y0, y1], [0.0, 0.0, 0.0, 0.0, y1, y2]])


@dataclass(frozen=True)
class EstimatorSettings:
    """Noise and timing settings (SI)."""

    pad_accel_std: float = 0.5  # m/s^2, white acceleration of the pad (robot)
    pad_yaw_accel_std: float = 0.2  # rad/s^2
    odometry_velocity_std: float = 0.05  # m/s, drone velocity (navdata) error
    odometry_yaw_rate_std: float = 0.02  # rad/s
    robot_odometry_std: float = 0.05  # m/s, the robot's own velocity measurement
    init_velocity_std: float = 1.0  # m/s, velocity uncertainty at (re-)initialisation
    init_yaw_rate_std: float = 0.5  # rad/s
    lost_after: float = 2.0  # s without an accepted fix -> target lost
    history: float = 0.6  # s of predictions kept for late fixes
    gate: bool = True  # apply the chi^2 gate

    def __post_init__(self):
        for name in ("pad_accel_std", "pad_yaw_accel_std", "odometry_velocity_std",
                     "odometry_yaw_rate_std", "robot_odometry_std", "init_velocity_std",
                     "init_yaw_rate_std"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not self.lost_after > 0:
            raise ValueError("lost_after must be > 0 s")
        if not self.history >= 0:
            raise ValueError("history must be >= 0 s")


class Measurement(NamedTuple):
    """A camera fix in the filter's terms."""

    t: float  # s, time the frame was taken
    r: tuple[float, float]  # m, pad - drone, world frame (any 2-sequence)
    R_r: tuple  # m^2, 2x2 (nested sequences or an array)
    psi: float | None = None  # rad, pad yaw - drone yaw
    var_psi: float | None = None  # rad^2


class UpdateDiagnostics(NamedTuple):
    t: float  # s, time of the measurement
    kind: str  # "camera" or "odometry"
    innovation: tuple[float, ...]
    nis: float
    dof: int
    accepted: bool
    delay: float  # s, how late the measurement arrived
    reinitialised: bool = False


@dataclass(slots=True)
class _Record:
    t: float
    x: tuple
    p: tuple
    dt: float = 0.0  # the prediction that led here
    u: tuple = (0.0, 0.0, 0.0)  # [vdx, vdy, r_drone]


class PadEstimator:
    """The pad filter with latency replay, gating and loss detection.

    ``x`` and ``P`` give the state and its 6x6 covariance as arrays; ``mean`` and
    ``position_cov`` the floats the closed loop reads every step.
    """

    def __init__(self, settings: EstimatorSettings = EstimatorSettings()):
        self.settings = settings
        self._q_cache: dict = {}
        self.reset()

    def reset(self, t: float = 0.0) -> None:
        self.t = t
        self.mean: tuple = (0.0,) * NX  # (rx, ry, vx, vy, psi, omega)
        self._p: tuple = (1e6, 0.0, 1e6, 0.0, 0.0, 0.0, 0.0, 1e6, 0.0, 1e6, 1e6, 0.0, 1e6)
        self.initialised = False
        self.last_accepted: float | None = None
        self.diagnostics: list[UpdateDiagnostics] = []
        self._hist: deque[_Record] = deque()

    @property
    def x(self) -> np.ndarray:
        return np.array(self.mean)

    @property
    def P(self) -> np.ndarray:
        return blocks_to_matrix(self._p)

    @property
    def position_cov(self) -> tuple[float, float, float]:
        """``(var rx, cov rx ry, var ry)`` (m^2)."""
        return self._p[0], self._p[1], self._p[2]

    # --- model ----------------------------------------------------------------------
    def _q(self, dt: float) -> tuple:
        """Process noise of a prediction over ``dt``: white acceleration ``G G' sigma^2``,
        ``G = [dt^2/2, dt]``, plus the odometry's noise on r and psi (cached per dt)."""
        hit = self._q_cache.get(dt)
        if hit is not None:
            return hit
        s = self.settings
        g1, g2 = 0.5 * dt * dt, dt
        qa, qy = s.pad_accel_std ** 2, s.pad_yaw_accel_std ** 2
        q = (g1 * g1 * qa + (dt * s.odometry_velocity_std) ** 2, g1 * g2 * qa, g2 * g2 * qa,
             g1 * g1 * qy + (dt * s.odometry_yaw_rate_std) ** 2, g1 * g2 * qy, g2 * g2 * qy)
        if len(self._q_cache) > 64:
            self._q_cache.clear()
        self._q_cache[dt] = q
        return q

    # --- public API -----------------------------------------------------------------
    def predict(self, t: float, drone_velocity_world, drone_yaw_rate: float) -> None:
        """Advance to ``t`` (s) with the drone's odometry held over the interval."""
        dt = t - self.t
        if dt < 0:
            raise ValueError(f"predict: time went backwards ({t} < {self.t})")
        u = (float(drone_velocity_world[0]), float(drone_velocity_world[1]),
             float(drone_yaw_rate))
        if self.initialised and dt > 0:
            self.mean, self._p = cv_predict(self.mean, self._p, dt, u, self._q(dt))
        self.t = t
        hist = self._hist
        hist.append(_Record(t, self.mean, self._p, dt, u))
        oldest = t - self.settings.history
        while hist[0].t < oldest:
            hist.popleft()

    def update_camera(self, m: Measurement) -> UpdateDiagnostics:
        """Fuse a (possibly late) camera fix."""
        R = m.R_r
        z = (float(m.r[0]), float(m.r[1]))
        Rb = (float(R[0][0]), float(R[0][1]), float(R[1][1]))
        psi = None if m.psi is None else float(m.psi)
        var = None if psi is None or m.var_psi is None else float(m.var_psi)
        if not self.initialised or self.lost:
            return self._initialise(m.t, z, Rb, psi, var)
        return self._update(m.t, "camera", lambda x, p: cv_update(x, p, z, Rb, psi, var))

    def update_robot_odometry(self, t: float, pad_velocity_world) -> UpdateDiagnostics:
        """Fuse the robot's own velocity (world frame, m/s)."""
        z = (float(pad_velocity_world[0]), float(pad_velocity_world[1]))
        var = self.settings.robot_odometry_std ** 2
        if not self.initialised:
            d = UpdateDiagnostics(t, "odometry", z, math.nan, 2, False, self.t - t)
            self.diagnostics.append(d)
            return d

        def fuse(x, p):
            xs, ps = swap_rv(x, p)
            xs, ps, y, nis = cv_update(xs, ps, z, (var, 0.0, var))
            return (*swap_rv(xs, ps), y, nis)

        return self._update(t, "odometry", fuse)

    def prior(self, t: float, r, v=(0.0, 0.0), r_std: float = 0.3, v_std: float = 0.5) -> None:
        """Start from a prior (e.g. the robot's reported position relative to the drone):
        the filter predicts from it, but the target counts as not yet seen (``searching``),
        and the first camera fix re-initialises it."""
        self.reset(t)
        self.mean = (float(r[0]), float(r[1]), float(v[0]), float(v[1]), 0.0, 0.0)
        rv, vv = r_std ** 2, v_std ** 2
        self._p = (rv, 0.0, rv, 0.0, 0.0, 0.0, 0.0, vv, 0.0, vv, math.pi ** 2, 0.0,
                   self.settings.init_yaw_rate_std ** 2)
        self.initialised = True
        self._hist.append(_Record(t, self.mean, self._p))

    @property
    def lost(self) -> bool:
        """No accepted fix for ``lost_after`` seconds (or none yet)."""
        return (self.last_accepted is None
                or self.t - self.last_accepted > self.settings.lost_after)

    @property
    def status(self) -> str:
        if self.last_accepted is None:
            return "searching"
        return "lost" if self.lost else "tracking"

    # --- internals ------------------------------------------------------------------
    def _replay(self, x, p, t, records) -> None:
        """From the state ``x, p`` at ``t``, predict through ``records`` (updating them) to
        now."""
        for rec in records:
            x, p = cv_predict(x, p, rec.t - t, rec.u, self._q(rec.t - t))
            rec.x, rec.p, t = x, p, rec.t
        self.mean, self._p = x, p

    def _initialise(self, t, z, R, psi, var_psi) -> UpdateDiagnostics:
        s = self.settings
        iv, iw = s.init_velocity_std ** 2, s.init_yaw_rate_std ** 2
        x = (z[0], z[1], 0.0, 0.0, 0.0 if psi is None else psi, 0.0)
        p = (R[0], R[1], R[2], 0.0, 0.0, 0.0, 0.0, iv, 0.0, iv,
             math.pi ** 2 if psi is None else var_psi, 0.0, iw)
        self.initialised = True
        self.last_accepted = self.t
        # The fix describes time t: replay the odometry stored since then, and restart the
        # history there.
        later = [r for r in self._hist if r.t > t + 1e-9]
        self._hist = deque([_Record(t, x, p), *later])
        self._replay(x, p, t, later)
        dof = 2 if psi is None else 3
        d = UpdateDiagnostics(t, "camera", (0.0,) * dof, 0.0, dof, True, self.t - t, True)
        self.diagnostics.append(d)
        return d

    def _update(self, t, kind, fuse) -> UpdateDiagnostics:
        """``fuse(x, p) -> (x, p, innovation, nis)`` at the measurement's time ``t``."""
        delay = self.t - t
        # Go back to the measurement's time, if it is late and within the history.
        hist = self._hist
        idx = None
        if delay > 1e-9 and hist and hist[0].t <= t:
            idx = len(hist) - 1  # the last record at or before t (late fixes: near the end)
            while hist[idx].t > t + 1e-9:
                idx -= 1
        if idx is None:
            x, p = self.mean, self._p
        else:
            base = hist[idx]
            x, p = base.x, base.p
            if t - base.t > 1e-9 and idx + 1 < len(hist):  # part of the next interval
                x, p = cv_predict(x, p, t - base.t, hist[idx + 1].u, self._q(t - base.t))
        xu, pu, y, nis = fuse(x, p)
        accepted = (not self.settings.gate) or nis <= GATE_CHI2[len(y)]
        if accepted:
            if idx is None:
                self.mean, self._p = xu, pu
            else:  # replay the stored odometry from t to now
                self._replay(xu, pu, t, [hist[i] for i in range(idx + 1, len(hist))])
            if kind == "camera":
                self.last_accepted = max(self.last_accepted or t, t)
        d = UpdateDiagnostics(t, kind, y, nis, len(y), accepted, delay)
        self.diagnostics.append(d)
        return d


def fix_to_measurement(fix, camera, height: float, roll: float, pitch: float, yaw: float,
                       pixel_std_floor: float = 0.5, attitude_std: float = 0.005,
                       height_std: float = 0.02) -> Measurement:
    """A detector's :class:`~mpc_landing.vision.detect.PadFix` -> filter measurement.

    The pixel is cast onto the pad's plane with the camera model and the drone's attitude and
    height *at the time of the frame*; its covariance is the pixel covariance (floored at
    ``pixel_std_floor`` px) pushed through the ray cast's exact Jacobian, plus the attitude
    error (``height x attitude_std`` per axis) and the height error (relative: ``|r|
    height_std / height``).
    """
    pose = Pose(0.0, 0.0, height, roll, pitch, yaw)
    (rx, ry), ((a, b), (c, d)) = camera.pixel_to_ground_jacobian(
        float(fix.center_px[0]), float(fix.center_px[1]), pose)
    cov = fix.cov_px
    (p, q), (_, w) = cov.tolist() if isinstance(cov, np.ndarray) else cov  # symmetric
    p, w = p + pixel_std_floor ** 2, w + pixel_std_floor ** 2
    # R = J C J' + (height attitude_std)^2 I + r r' (height_std / height)^2, 2x2 by hand
    ja = (a * p + b * q, a * q + b * w)  # first row of J C
    jc = (c * p + d * q, c * q + d * w)
    e2, k2 = (height * attitude_std) ** 2, (height_std / height) ** 2
    r01 = ja[0] * c + ja[1] * d + rx * ry * k2
    R = ((ja[0] * a + ja[1] * b + e2 + rx * rx * k2, r01),
         (r01, jc[0] * c + jc[1] * d + e2 + ry * ry * k2))
    psi = None if fix.yaw is None else float(fix.yaw)
    return Measurement(fix.t, (rx, ry), R, psi, fix.yaw_var)
