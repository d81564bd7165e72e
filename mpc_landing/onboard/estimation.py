"""Kalman fusion of camera fixes of the pad with odometry.

State (world frame REP-103, SI)::

    x = [rx, ry, vx, vy, psi, omega]

``r`` the pad's position relative to the drone (pad - drone), ``v`` the pad's velocity,
``psi`` the pad's yaw relative to the drone's (pad - drone), ``omega`` the pad's yaw rate.

Prediction over ``dt`` with the drone's odometry as input (navdata velocity rotated by its
yaw, and its yaw rate): ``r += dt (v - v_drone)``, ``psi += dt (omega - r_drone)``; the pad's
velocity turns with its estimated yaw rate, ``v = R(w dt) v`` (a robot drives along its
heading: Bar-Shalom's coordinated turn, ``w`` the yaw rate shrunk by its uncertainty,
:func:`.kalman.turn`, taken as known over a step so that the yaw pair stays apart; as a random
walk the velocity lagged S2's turn by 0.07 m/s, docs/results.md).
The velocity and the yaw rate are driven by white acceleration noise (process noise
``G G' sigma^2`` with ``G = [dt^2/2, dt]``, as PX4's landing-target estimator), plus the
odometry's own noise on ``r`` and ``psi``.  The acceleration's level ``sigma`` adjusts
(Bar-Shalom's adjustable process noise): ``manoeuvre_gain`` x the pad's acceleration the
estimate shows over ``manoeuvre_window``, within ``pad_accel_std_min`` .. ``pad_accel_std``,
and at its most after a robot odometry the gate refuses -- a pad seen driving straight is
predicted as such over a long camera latency, one seen turning keeps the noise it needs.

Updates:

* a camera fix ``z = [rx, ry(, psi)]`` (:func:`fix_to_measurement` turns a detector's pixel
  into it with the camera model, the attitude and the height at the time of the frame);
* the robot's odometry ``z = [vx, vy]`` when it is available.

Fixes arrive late (video latency), and out of order with the robot's messages: the filter
keeps a short history of its predictions and updates and, for a measurement stamped
``t < now``, goes back to ``t``, updates there and replays the stored odometry and the updates
fused since to now -- latency and arrival order cost no accuracy.  Every update is gated: a
fix whose normalised innovation squared exceeds :data:`GATE_CHI2` for its degrees of freedom
is rejected.  With no accepted fix for ``lost_after`` seconds the target is lost once the
position's 1-sigma exceeds ``lost_std`` (predicting on odometry -- the drone's, and the
robot's when it reports -- keeps an estimate good for a while), and after ``lost_after_max``
in any case; three consistent fixes (``acquire_fixes``) re-initialise.

The state splits: the yaw pair ``(psi, omega)`` does not correlate with the position quartet
(no measurement couples them, and the turn takes omega's estimate as known), so the
covariance is kept as its blocks -- ``A = cov(r)``, ``B = cov(r, v)``, ``C = cov(v)`` and the
yaw pair's ``Y`` -- in plain floats.  The math (:mod:`.kalman`: ``cv_predict``,
``cv_update``) is pure and stays apart from the bookkeeping (DESIGN.md, after PX4's
KalmanFilter / LandingTargetEstimator split); tests check it against filterpy's full-matrix
filter.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..vision.camera import Pose

from .kalman import (GATE_CHI2, NX, NXB, bias_from_blocks, blocks_to_matrix, cv_predict,
                     cv_update, cvb_predict, cvb_update, cvb_update_velocity, swap_rv, turn)


@dataclass(frozen=True)
class EstimatorSettings:
    """Noise and timing settings (SI)."""

    pad_accel_std: float = 0.5  # m/s^2, white acceleration of the pad (robot), at most
    # ... and at least (the level follows the pad's estimated acceleration in between:
    # Bar-Shalom's adjustable process noise; = pad_accel_std: a fixed level)
    pad_accel_std_min: float = 0.25  # m/s^2
    manoeuvre_window: float = 1.0  # s, the estimated velocity's change over it: the level
    manoeuvre_gain: float = 2.5  # level / estimated acceleration (a white-acceleration model
    # following a sustained one: 2.5 makes S2's curves consistent, NEES 2.04 on 2 dof)
    pad_yaw_accel_std: float = 0.2  # rad/s^2
    odometry_velocity_std: float = 0.05  # m/s, drone velocity (navdata) error
    odometry_yaw_rate_std: float = 0.02  # rad/s
    # the odometry's correlated velocity error (an autopilot's EKF: PX4 SIH's is ~0.2 m/s,
    # correlated over seconds): a Gauss-Markov state per axis of this stationary 1-sigma and
    # correlation time, which the camera calibrates against a pad of known velocity; 0: none
    odometry_bias_std: float = 0.0  # m/s
    odometry_bias_tau: float = 5.0  # s
    robot_odometry_std: float = 0.05  # m/s, the robot's own velocity measurement
    init_velocity_std: float = 1.0  # m/s, velocity uncertainty at (re-)initialisation
    init_yaw_rate_std: float = 0.5  # rad/s
    lost_after: float = 1.0  # s without an accepted fix, then lost when the 1-sigma ...
    lost_std: float = 0.25  # m ... of the position exceeds this
    lost_after_max: float = 6.0  # s without an accepted fix: lost whatever the estimate
    history: float = 1.5  # s of predictions kept for late fixes (older ones are refused)
    gate: bool = True  # apply the chi^2 gate
    reinit_after: int = 10  # camera fixes gated out in a row -> re-acquire (no lock-out)
    acquire_fixes: int = 3  # mutually consistent fixes that (re-)acquire the target, >= 2

    def __post_init__(self):
        for name in ("pad_accel_std", "pad_yaw_accel_std", "odometry_velocity_std",
                     "odometry_yaw_rate_std", "robot_odometry_std", "init_velocity_std",
                     "init_yaw_rate_std"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.odometry_bias_std < math.inf:
            raise ValueError(f"odometry_bias_std must be >= 0 m/s, got {self.odometry_bias_std}")
        if not 0 < self.odometry_bias_tau < math.inf:
            raise ValueError(f"odometry_bias_tau must be > 0 s, got {self.odometry_bias_tau}")
        if not 0 < self.pad_accel_std_min <= self.pad_accel_std:
            raise ValueError(f"pad_accel_std_min must be > 0 and <= pad_accel_std, got "
                             f"{self.pad_accel_std_min}")
        if not 0 < self.manoeuvre_window < math.inf:
            raise ValueError(f"manoeuvre_window must be > 0 s, got {self.manoeuvre_window}")
        if not 0 < self.manoeuvre_gain < math.inf:
            raise ValueError(f"manoeuvre_gain must be > 0, got {self.manoeuvre_gain}")
        if not 0 < self.lost_after <= self.lost_after_max < math.inf:
            raise ValueError(f"lost_after must be > 0 s and <= lost_after_max, got "
                             f"{self.lost_after}, {self.lost_after_max}")
        if not self.lost_std > 0:
            raise ValueError(f"lost_std must be > 0 m, got {self.lost_std}")
        if not self.history >= 0:
            raise ValueError("history must be >= 0 s")
        if not (isinstance(self.acquire_fixes, int) and self.acquire_fixes >= 2):
            raise ValueError(f"acquire_fixes must be an integer >= 2, got "
                             f"{self.acquire_fixes!r}")
        if not (isinstance(self.reinit_after, int) and self.reinit_after >= 1):
            raise ValueError(f"reinit_after must be an integer >= 1, got {self.reinit_after!r}")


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
    note: str = ""  # "candidate", "too old", "re-acquired after N rejections", ...


@dataclass(slots=True)
class _Record:
    """The filter at ``t``: after the prediction over the interval that ends at ``t`` (with
    the odometry ``u`` held over it) and the updates ``fused`` at ``t``."""

    t: float
    x: tuple
    p: tuple
    u: tuple = (0.0, 0.0, 0.0)  # [vdx, vdy, r_drone]
    fused: list | None = None  # fuse(x, p) -> (x, p, ...) of each update accepted at t


class PadEstimator:
    """The pad filter with latency replay, gating and loss detection.

    ``x`` and ``P`` give the state and its 6x6 covariance as arrays; ``mean`` and
    ``position_cov`` the floats the closed loop reads every step.
    """

    def __init__(self, settings: EstimatorSettings = EstimatorSettings()):
        self.settings = settings
        self._q_cache: dict = {}
        self.biased = settings.odometry_bias_std > 0  # the 8-state filter (numpy), else blocks
        self._predict = cvb_predict if self.biased else cv_predict
        self._fix = cvb_update if self.biased else cv_update
        self.reset()

    def reset(self, t: float = 0.0) -> None:
        self.t = t
        self.mean: tuple = (0.0,) * (NXB if self.biased else NX)  # (rx, ry, vx, vy, psi,
        # omega(, bx, by))
        self._p = self._with_bias((1e6, 0.0, 1e6, 0.0, 0.0, 0.0, 0.0, 1e6, 0.0, 1e6, 1e6, 0.0,
                                   1e6))
        self.initialised = False
        self.last_accepted: float | None = None
        self.diagnostics: list[UpdateDiagnostics] = []
        self._candidates: list = []  # the fixes of a (re-)acquisition so far
        self._rejections = 0  # camera fixes gated out in a row
        self._hist: deque[_Record] = deque()
        self._accel_std = self.settings.pad_accel_std  # m/s^2, the process noise's level
        self._velocities: deque = deque()  # (newest measurement time fused, v) per update

    def _with_bias(self, p: tuple, mean=None, cov=None):
        """The blocks ``p`` as this filter keeps its covariance: the 8x8 matrix with the bias
        of ``mean``/``cov`` (uncorrelated; its stationary prior if none) when biased."""
        if not self.biased:
            return p
        P = bias_from_blocks(p, self.settings.odometry_bias_std ** 2)
        if cov is not None:
            P[6:, 6:] = cov[6:, 6:]
        return P

    @property
    def x(self) -> np.ndarray:
        return np.array(self.mean)

    @property
    def P(self) -> np.ndarray:
        return self._p.copy() if self.biased else blocks_to_matrix(self._p)

    @property
    def position_cov(self) -> tuple[float, float, float]:
        """``(var rx, cov rx ry, var ry)`` (m^2)."""
        p = self._p
        if self.biased:
            return float(p[0, 0]), float(p[0, 1]), float(p[1, 1])
        return p[0], p[1], p[2]

    @property
    def apparent_velocity(self) -> tuple[float, float]:
        """The pad's velocity as the drone's odometry sees it (m/s, world): ``v + b``, what the
        drone's measured velocity is compared with (= ``v`` without the bias state)."""
        x = self.mean
        return (x[2] + x[6], x[3] + x[7]) if self.biased else (x[2], x[3])

    @property
    def position_std(self) -> float:
        """Horizontal 1-sigma of the position (m): the root of cov(r)'s largest eigenvalue."""
        a, b, c = self.position_cov
        d = a - c
        lam = 0.5 * (a + c) + math.sqrt(0.25 * d * d + b * b)
        return math.sqrt(lam) if lam > 0.0 else 0.0

    # --- model ----------------------------------------------------------------------
    def _q(self, dt: float) -> tuple:
        """Process noise of a prediction over ``dt``: white acceleration ``G G' sigma^2``,
        ``G = [dt^2/2, dt]`` (sigma the present level), plus the odometry's noise on r and
        psi (cached per dt and level)."""
        key = (dt, self._accel_std)
        hit = self._q_cache.get(key)
        if hit is not None:
            return hit
        s = self.settings
        g1, g2 = 0.5 * dt * dt, dt
        qa, qy = self._accel_std ** 2, s.pad_yaw_accel_std ** 2
        q = (g1 * g1 * qa + (dt * s.odometry_velocity_std) ** 2, g1 * g2 * qa, g2 * g2 * qa,
             g1 * g1 * qy + (dt * s.odometry_yaw_rate_std) ** 2, g1 * g2 * qy, g2 * g2 * qy)
        if self.biased:
            phi = math.exp(-dt / s.odometry_bias_tau)
            q += (phi, s.odometry_bias_std ** 2 * (1.0 - phi * phi))
        if len(self._q_cache) > 64:
            self._q_cache.clear()
        self._q_cache[key] = q
        return q

    def _adjust_level(self, t: float) -> None:
        """After an accepted update at ``t``: the white-acceleration level from how fast the
        estimated pad velocity changed over the last ``manoeuvre_window`` of measurement time
        (a pad seen driving straight is predicted as such over a long camera latency; one
        seen turning gets the noise its acceleration needs), clipped to the settings' range."""
        s, vs = self.settings, self._velocities
        if s.pad_accel_std_min == s.pad_accel_std:
            return
        newest = max(t, vs[-1][0]) if vs else t
        v = (self.mean[2], self.mean[3])
        vs.append((newest, v))
        while len(vs) > 2 and vs[1][0] <= newest - s.manoeuvre_window:
            vs.popleft()
        t0, v0 = vs[0]
        if newest - t0 < s.manoeuvre_window:  # not yet a window of it: the most
            self._accel_std = s.pad_accel_std
            return
        # (what the predicted turn does not explain)
        var_om = float(self._p[5, 5]) if self.biased else self._p[12]
        c, sn = turn(self.mean[5], var_om, newest - t0)
        a = math.hypot(v[0] - (c * v0[0] - sn * v0[1]), v[1] - (sn * v0[0] + c * v0[1])) \
            / (newest - t0)
        self._accel_std = min(s.pad_accel_std, max(s.pad_accel_std_min, s.manoeuvre_gain * a))

    # --- public API -----------------------------------------------------------------
    def predict(self, t: float, drone_velocity_world, drone_yaw_rate: float) -> None:
        """Advance to ``t`` (s) with the drone's odometry held over the interval."""
        dt = t - self.t
        if dt < 0:
            raise ValueError(f"predict: time went backwards ({t} < {self.t})")
        u = (float(drone_velocity_world[0]), float(drone_velocity_world[1]),
             float(drone_yaw_rate))
        if self.initialised and dt > 0:
            self.mean, self._p = self._predict(self.mean, self._p, dt, u, self._q(dt))
        self.t = t
        hist = self._hist
        hist.append(_Record(t, self.mean, self._p, u))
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
            return self._acquire(m.t, z, Rb, psi, var, "")
        if self._rejections >= self.settings.reinit_after:
            return self._acquire(m.t, z, Rb, psi, var, f"re-acquired after "
                                 f"{self._rejections} rejections in a row")
        fix = self._fix
        d = self._update(m.t, "camera", lambda x, p: fix(x, p, z, Rb, psi, var))
        if d.note != "too old":
            self._rejections = 0 if d.accepted else self._rejections + 1
        return d

    def update_robot_odometry(self, t: float, pad_velocity_world) -> UpdateDiagnostics:
        """Fuse the robot's own velocity (world frame, m/s)."""
        z = (float(pad_velocity_world[0]), float(pad_velocity_world[1]))
        var = self.settings.robot_odometry_std ** 2
        if not self.initialised:
            d = UpdateDiagnostics(t, "odometry", z, math.nan, 2, False, self.t - t)
            self.diagnostics.append(d)
            return d

        def fuse(x, p):
            if self.biased:
                return cvb_update_velocity(x, p, z, var)
            xs, ps = swap_rv(x, p)
            xs, ps, y, nis = cv_update(xs, ps, z, (var, 0.0, var))
            return (*swap_rv(xs, ps), y, nis)

        return self._update(t, "odometry", fuse)

    def prior(self, t: float, r, v=(0.0, 0.0), r_std: float = 0.3, v_std: float = 0.5) -> None:
        """Start from a prior (e.g. the robot's reported position relative to the drone):
        the filter predicts from it, but the target counts as not yet seen (``searching``),
        and the first camera fix re-initialises it."""
        self.reset(t)
        self.mean = (float(r[0]), float(r[1]), float(v[0]), float(v[1]), 0.0, 0.0) + \
            ((0.0, 0.0) if self.biased else ())
        rv, vv = r_std ** 2, v_std ** 2
        self._p = self._with_bias((rv, 0.0, rv, 0.0, 0.0, 0.0, 0.0, vv, 0.0, vv, math.pi ** 2,
                                   0.0, self.settings.init_yaw_rate_std ** 2))
        self.initialised = True
        self._hist.append(_Record(t, self.mean, self._p))

    def forget_velocity(self, v=(0.0, 0.0)) -> None:
        """The pad's velocity starts unknown again, from now: its mean ``v`` (m/s, world), its
        variance the re-initialisation's, uncorrelated.  The fixes it was learnt from were
        cast with a latency found wrong, or not yet found (:mod:`.latency`).  The position,
        which the next fixes correct, is kept."""
        if not self.initialised:
            return
        iv = self.settings.init_velocity_std ** 2
        x = list(self.mean)
        x[2], x[3] = float(v[0]), float(v[1])
        if self.biased:
            P = self._p.copy()
            P[2:4, :] = 0.0
            P[:, 2:4] = 0.0
            P[2, 2] = P[3, 3] = iv
        else:
            a0, a1, a2, _, _, _, _, _, _, _, y0, y1, y2 = self._p
            P = (a0, a1, a2, 0.0, 0.0, 0.0, 0.0, iv, 0.0, iv, y0, y1, y2)
        self.mean, self._p = tuple(x), P
        self._velocities.clear()  # (the velocity unknown: the process noise at its level)
        self._accel_std = self.settings.pad_accel_std
        self._hist = deque([_Record(self.t, self.mean, self._p)])  # (older fixes: too old)

    @property
    def lost(self) -> bool:
        """No fix yet, or none for ``lost_after_max``, or none for ``lost_after`` and the
        position's 1-sigma above ``lost_std``."""
        s, last = self.settings, self.last_accepted
        if last is None:
            return True
        age = self.t - last
        if age <= s.lost_after:
            return False
        if age > s.lost_after_max:
            return True
        return self.position_std > s.lost_std

    @property
    def status(self) -> str:
        if self.last_accepted is None:
            return "searching"
        return "lost" if self.lost else "tracking"

    # --- internals ------------------------------------------------------------------
    def _acquire(self, t, z, R, psi, var_psi, why: str) -> UpdateDiagnostics:
        """(Re-)acquisition from ``acquire_fixes`` mutually consistent fixes within
        ``lost_after``: the filter restarts from the first, and each later one must pass the
        gate.  Two fixes 1/15 s apart fix the position but hardly the velocity (a 5 cm error in
        one is 0.8 m/s); the third checks the velocity the first two imply.  A set that
        disagrees drops its oldest fix and waits for the next.  The filter keeps predicting
        (e.g. from the robot's prior) meanwhile."""
        cands = [c for c in self._candidates if 0 < t - c[0] <= self.settings.lost_after]
        cands.append((t, z, R, psi, var_psi))
        dof = 2 if psi is None else 3
        if len(cands) < self.settings.acquire_fixes:
            self._candidates = cands
            d = UpdateDiagnostics(t, "camera", (0.0,) * dof, math.nan, dof, False, self.t - t,
                                  False, "candidate" + (f"; {why}" if why else ""))
            self.diagnostics.append(d)
            return d
        saved = (self.mean, self._p, [_Record(r.t, r.x, r.p, r.u, r.fused and list(r.fused))
                                       for r in self._hist],
                 self.initialised, self.last_accepted)
        n_diagnostics = len(self.diagnostics)  # the trial's own entries are replaced by one
        self._initialise(*cands[0])
        fix = self._fix
        for c in cands[1:]:
            _, cz, cR, cpsi, cvar = c
            d = self._update(c[0], "camera",
                             lambda x, p, cz=cz, cR=cR, cpsi=cpsi, cvar=cvar:
                             fix(x, p, cz, cR, cpsi, cvar))
            if not d.accepted:
                break
        del self.diagnostics[n_diagnostics:]
        if d.accepted:
            self._candidates, self._rejections = [], 0
            d = d._replace(reinitialised=True, note=why or f"acquired from {len(cands)} fixes")
        else:
            self.mean, self._p, hist, self.initialised, self.last_accepted = saved
            self._hist = deque(hist)
            self._candidates = cands[1:]
            d = d._replace(t=t, note="candidates: the set disagreed")
        self.diagnostics.append(d)
        return d

    def _replay(self, x, p, t, records) -> None:
        """From the state ``x, p`` at ``t``, predict through ``records`` to now, applying again
        the updates each holds (a measurement older than some already fused must not undo
        them), and store the results in them."""
        for rec in records:
            x, p = self._predict(x, p, rec.t - t, rec.u, self._q(rec.t - t))
            if rec.fused:
                for fuse in rec.fused:
                    x, p = fuse(x, p)[:2]
            rec.x, rec.p, t = x, p, rec.t
        self.mean, self._p = x, p

    def _initialise(self, t, z, R, psi, var_psi) -> UpdateDiagnostics:
        s = self.settings
        iv, iw = s.init_velocity_std ** 2, s.init_yaw_rate_std ** 2
        x = (z[0], z[1], 0.0, 0.0, 0.0 if psi is None else psi, 0.0)
        p = (R[0], R[1], R[2], 0.0, 0.0, 0.0, 0.0, iv, 0.0, iv,
             math.pi ** 2 if psi is None else var_psi, 0.0, iw)
        if self.biased:  # (the odometry's error outlives the pad's loss: it is kept)
            p = self._with_bias(p, cov=self._p)
            x += self.mean[6:]
        self.initialised = True
        self.last_accepted = self.t
        self._velocities.clear()  # (the velocity starts unknown: the level at its most)
        self._accel_std = s.pad_accel_std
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
        """``fuse(x, p) -> (x, p, innovation, nis)`` at the measurement's time ``t``: fused
        into the history where ``t`` falls (a record of its own), then replayed to now."""
        delay = self.t - t
        hist = self._hist
        if delay > 1e-9 and (not hist or hist[0].t > t + 1e-9):  # older than the history
            d = UpdateDiagnostics(t, kind, (), math.nan, 0, False, delay, False, "too old")
            self.diagnostics.append(d)
            return d
        idx = len(hist) - 1  # the last record at or before t (late fixes: near the end)
        while idx > 0 and hist[idx].t > t + 1e-9:
            idx -= 1
        base = hist[idx]
        inside = t - base.t > 1e-9 and idx + 1 < len(hist)  # within the next interval
        if inside:
            u = hist[idx + 1].u
            x, p = self._predict(base.x, base.p, t - base.t, u, self._q(t - base.t))
        else:
            x, p = base.x, base.p
        xu, pu, y, nis = fuse(x, p)
        accepted = (not self.settings.gate) or nis <= GATE_CHI2[len(y)]
        if accepted:
            if inside:
                idx += 1
                hist.insert(idx, _Record(t, xu, pu, u, [fuse]))
            else:
                base.x, base.p = xu, pu
                base.fused = [*(base.fused or ()), fuse]
            self._replay(xu, pu, hist[idx].t, [hist[i] for i in range(idx + 1, len(hist))])
            self._adjust_level(t)
            if kind == "camera":
                self.last_accepted = max(self.last_accepted or t, t)
        elif kind == "odometry":
            # the robot's velocity off the model: a manoeuvre; the level at its most for a
            # window
            self._velocities.clear()
            self._accel_std = self.settings.pad_accel_std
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
