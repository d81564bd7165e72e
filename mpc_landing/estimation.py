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

The math (:func:`kf_predict`, :func:`kf_update`) is pure and stays apart from the bookkeeping
(DESIGN.md, after PX4's KalmanFilter / LandingTargetEstimator split); tests check it against
filterpy.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

# chi^2 quantiles (99 %) for 1, 2, 3 degrees of freedom: the gate of a measurement update.
GATE_CHI2 = {1: 6.635, 2: 9.210, 3: 11.345}
NX = 6
# camera measurement matrices: z = [rx, ry] or [rx, ry, psi]
_H_CAMERA = {2: np.eye(NX)[[0, 1]], 3: np.eye(NX)[[0, 1, 4]]}
for _h in _H_CAMERA.values():
    _h.flags.writeable = False


def kf_predict(x, P, F, Q, Bu=None):
    """``x = F x + Bu``, ``P = F P F' + Q``."""
    x = F @ x if Bu is None else F @ x + Bu
    return x, F @ P @ F.T + Q


def kf_update(x, P, z, R, H, wrap=None):
    """Kalman update; returns ``(x, P, innovation, S, nis)``.

    ``wrap`` lists the innovation components that are angles (wrapped to [-pi, pi)).
    Joseph form for the covariance (symmetric, positive for any gain).
    """
    y = z - H @ x
    if wrap is not None:
        for i in wrap:
            y[i] = (y[i] + math.pi) % (2 * math.pi) - math.pi
    PHt = P @ H.T
    S = H @ PHt + R
    Sinv = _inv_spd(S)
    K = PHt @ Sinv
    x = x + K @ y
    I_KH = _identity(len(x)) - K @ H
    P = I_KH @ P @ I_KH.T + K @ R @ K.T
    return x, P, y, S, float(y @ Sinv @ y)


def _inv_spd(S: np.ndarray) -> np.ndarray:
    """Inverse of a small symmetric positive-definite matrix: closed form (adjugate) up to
    3x3, where ``numpy.linalg.inv``'s call overhead is most of an update; LAPACK beyond."""
    n = S.shape[0]
    if n == 2:
        (a, b), (_, d) = S.tolist()
        det = a * d - b * b
        return np.array([[d, -b], [-b, a]]) / det
    if n == 3:
        (a, b, c), (_, d, e), (_, _, f) = S.tolist()
        A, B, C = d * f - e * e, c * e - b * f, b * e - c * d
        det = a * A + b * B + c * C
        return np.array([[A, B, C], [B, a * f - c * c, b * c - a * e],
                         [C, b * c - a * e, a * d - b * b]]) / det
    return np.linalg.inv(S)


_EYES: dict = {}


def _identity(n: int) -> np.ndarray:
    """A read-only identity matrix (cached: the update runs at every fix)."""
    e = _EYES.get(n)
    if e is None:
        e = _EYES[n] = np.eye(n)
        e.flags.writeable = False
    return e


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
    r: np.ndarray  # m, (2,) pad - drone, world frame
    R_r: np.ndarray  # m^2, (2, 2)
    psi: float | None = None  # rad, pad yaw - drone yaw
    var_psi: float | None = None  # rad^2


class UpdateDiagnostics(NamedTuple):
    t: float  # s, time of the measurement
    kind: str  # "camera" or "odometry"
    innovation: np.ndarray
    nis: float
    dof: int
    accepted: bool
    delay: float  # s, how late the measurement arrived
    reinitialised: bool = False


@dataclass
class _Record:
    t: float
    x: np.ndarray
    P: np.ndarray
    dt: float = 0.0  # the prediction that led here
    u: tuple = (0.0, 0.0, 0.0)  # [vdx, vdy, r_drone]


class PadEstimator:
    """The pad filter with latency replay, gating and loss detection."""

    def __init__(self, settings: EstimatorSettings = EstimatorSettings()):
        self.settings = settings
        self._fq_cache: dict = {}
        self.reset()

    def reset(self, t: float = 0.0) -> None:
        self.t = t
        self.x = np.zeros(NX)
        self.P = np.eye(NX) * 1e6
        self.initialised = False
        self.last_accepted: float | None = None
        self.diagnostics: list[UpdateDiagnostics] = []
        self._hist: deque[_Record] = deque()

    # --- model ----------------------------------------------------------------------
    def _FQ(self, dt: float):
        """Transition and process noise over ``dt`` (cached: the loop's steps repeat)."""
        hit = self._fq_cache.get(dt)
        if hit is not None:
            return hit
        s = self.settings
        F = np.eye(NX)
        F[0, 2] = F[1, 3] = F[4, 5] = dt
        g1, g2 = 0.5 * dt * dt, dt
        Q = np.zeros((NX, NX))
        qa, qy = s.pad_accel_std ** 2, s.pad_yaw_accel_std ** 2
        for i, j in ((0, 2), (1, 3)):
            Q[i, i] = g1 * g1 * qa + (dt * s.odometry_velocity_std) ** 2
            Q[i, j] = Q[j, i] = g1 * g2 * qa
            Q[j, j] = g2 * g2 * qa
        Q[4, 4] = g1 * g1 * qy + (dt * s.odometry_yaw_rate_std) ** 2
        Q[4, 5] = Q[5, 4] = g1 * g2 * qy
        Q[5, 5] = g2 * g2 * qy
        if len(self._fq_cache) > 64:
            self._fq_cache.clear()
        self._fq_cache[dt] = F, Q
        return F, Q

    def _predict(self, x, P, dt, u):
        F, Q = self._FQ(dt)
        x, P = kf_predict(x, P, F, Q, np.array([-dt * u[0], -dt * u[1], 0.0, 0.0,
                                                 -dt * u[2], 0.0]))
        x[4] = (x[4] + math.pi) % (2 * math.pi) - math.pi
        return x, P

    # --- public API -----------------------------------------------------------------
    def predict(self, t: float, drone_velocity_world, drone_yaw_rate: float) -> None:
        """Advance to ``t`` (s) with the drone's odometry held over the interval."""
        dt = t - self.t
        if dt < 0:
            raise ValueError(f"predict: time went backwards ({t} < {self.t})")
        u = (float(drone_velocity_world[0]), float(drone_velocity_world[1]),
             float(drone_yaw_rate))
        if self.initialised and dt > 0:
            self.x, self.P = self._predict(self.x, self.P, dt, u)
        self.t = t
        self._hist.append(_Record(t, self.x.copy(), self.P.copy(), dt, u))
        while self._hist and self._hist[0].t < t - self.settings.history:
            self._hist.popleft()

    def update_camera(self, m: Measurement) -> UpdateDiagnostics:
        """Fuse a (possibly late) camera fix."""
        has_yaw = m.psi is not None
        z = np.array([m.r[0], m.r[1], m.psi]) if has_yaw else np.asarray(m.r, dtype=float)
        R = np.zeros((len(z), len(z)))
        R[:2, :2] = m.R_r
        if has_yaw:
            R[2, 2] = m.var_psi
        return self._update(m.t, z, R, _H_CAMERA[len(z)], "camera", [2] if has_yaw else None)

    def update_robot_odometry(self, t: float, pad_velocity_world) -> UpdateDiagnostics:
        """Fuse the robot's own velocity (world frame, m/s)."""
        H = np.zeros((2, NX))
        H[0, 2] = H[1, 3] = 1.0
        R = np.eye(2) * self.settings.robot_odometry_std ** 2
        return self._update(t, np.asarray(pad_velocity_world, dtype=float), R, H, "odometry",
                            None)

    def prior(self, t: float, r, v=(0.0, 0.0), r_std: float = 0.3, v_std: float = 0.5) -> None:
        """Start from a prior (e.g. the robot's reported position relative to the drone):
        the filter predicts from it, but the target counts as not yet seen (``searching``),
        and the first camera fix re-initialises it."""
        self.reset(t)
        self.x[:2], self.x[2:4] = r, v
        self.P = np.diag([r_std ** 2, r_std ** 2, v_std ** 2, v_std ** 2, math.pi ** 2,
                          self.settings.init_yaw_rate_std ** 2])
        self.initialised = True
        self._hist.append(_Record(t, self.x.copy(), self.P.copy()))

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

    def state_at(self, t: float) -> np.ndarray:
        """The estimate predicted (without odometry) to ``t`` >= now."""
        x, _ = self._predict(self.x.copy(), self.P.copy(), max(0.0, t - self.t),
                             (0.0, 0.0, 0.0))
        return x

    # --- internals ------------------------------------------------------------------
    def _initialise(self, t, z, R, kind):
        s = self.settings
        self.x = np.zeros(NX)
        self.P = np.diag([0, 0, s.init_velocity_std ** 2, s.init_velocity_std ** 2,
                          math.pi ** 2, s.init_yaw_rate_std ** 2])
        self.x[:2] = z[:2]
        self.P[:2, :2] = R[:2, :2]
        if len(z) > 2:
            self.x[4] = z[2]
            self.P[4, 4] = R[2, 2]
        self.initialised = True
        self.last_accepted = self.t
        # The fix describes time t: replay the odometry stored since then, and restart the
        # history there.
        later = [r for r in self._hist if r.t > t + 1e-9]
        x, P, t_prev = self.x.copy(), self.P.copy(), t
        self._hist = deque([_Record(t, x.copy(), P.copy())])
        for rec in later:
            x, P = self._predict(x, P, rec.t - t_prev, rec.u)
            self._hist.append(_Record(rec.t, x.copy(), P.copy(), rec.t - t_prev, rec.u))
            t_prev = rec.t
        self.x, self.P = x, P
        d = UpdateDiagnostics(t, kind, np.zeros(len(z)), 0.0, len(z), True, self.t - t, True)
        self.diagnostics.append(d)
        return d

    def _update(self, t, z, R, H, kind, wrap) -> UpdateDiagnostics:
        s = self.settings
        delay = self.t - t
        if kind == "camera" and (not self.initialised or self.lost):
            return self._initialise(t, z, R, kind)
        if not self.initialised:
            d = UpdateDiagnostics(t, kind, z, math.nan, len(z), False, delay)
            self.diagnostics.append(d)
            return d
        # Go back to the measurement's time, if it is late and within the history.
        hist = list(self._hist)
        idx = None
        if delay > 1e-9 and hist and hist[0].t <= t:
            idx = len(hist) - 1  # the last record at or before t (late fixes: near the end)
            while hist[idx].t > t + 1e-9:
                idx -= 1
        if idx is None:
            x, P = self.x.copy(), self.P.copy()
        else:
            base = hist[idx]
            x, P = base.x.copy(), base.P.copy()
            if t - base.t > 1e-9 and idx + 1 < len(hist):  # part of the next interval
                x, P = self._predict(x, P, t - base.t, hist[idx + 1].u)
        xu, Pu, y, S, nis = kf_update(x, P, z, R, H, wrap)
        gate = GATE_CHI2[len(z)]
        accepted = (not s.gate) or nis <= gate
        if accepted:
            if idx is None:
                self.x, self.P = xu, Pu
            else:  # replay the stored odometry from t to now
                x, P = xu, Pu
                nxt = hist[idx + 1:] if idx + 1 < len(hist) else []
                t_prev = t
                for rec in nxt:
                    x, P = self._predict(x, P, rec.t - t_prev, rec.u)
                    rec.x, rec.P = x.copy(), P.copy()
                    t_prev = rec.t
                self.x, self.P = x, P
            if kind == "camera":
                self.last_accepted = max(self.last_accepted or t, t)
        d = UpdateDiagnostics(t, kind, y, nis, len(z), accepted, delay)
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
    from .vision.camera import Pose

    pose = Pose(0.0, 0.0, height, roll, pitch, yaw)
    (rx, ry), ((a, b), (c, d)) = camera.pixel_to_ground_jacobian(
        float(fix.center_px[0]), float(fix.center_px[1]), pose)
    (p, q), (_, w) = np.asarray(fix.cov_px, dtype=float).tolist()  # symmetric
    p, w = p + pixel_std_floor ** 2, w + pixel_std_floor ** 2
    # R = J C J' + (height attitude_std)^2 I + r r' (height_std / height)^2, 2x2 by hand
    ja = (a * p + b * q, a * q + b * w)  # first row of J C
    jc = (c * p + d * q, c * q + d * w)
    e2, k2 = (height * attitude_std) ** 2, (height_std / height) ** 2
    r01 = ja[0] * c + ja[1] * d + rx * ry * k2
    R = np.array([[ja[0] * a + ja[1] * b + e2 + rx * rx * k2, r01],
                  [r01, jc[0] * c + jc[1] * d + e2 + ry * ry * k2]])
    r = np.array([rx, ry])
    psi = None if fix.yaw is None else float(fix.yaw)
    return Measurement(fix.t, r, R, psi, fix.yaw_var)
