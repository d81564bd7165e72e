"""Receding-horizon landing controller: a condensed QP over the four AR.Drone axes (CasADi).

Prediction model (plant step ``Ts``, horizon ``N = horizon / Ts`` steps), in the level frame
aligned with the drone's current yaw (re-linearised at every call):

* x and y: the identified tilt -> velocity models (:mod:`mpc_landing.model`), state
  ``[tilt, v, e]`` with ``e`` the drone's position relative to the pad,
  ``e(k+1) = e(k) + Ts (v(k) - v_pad(k))``;
* vertical: ``[vz, h]``, first-order vertical speed, ``h`` the height above the pad;
* yaw: ``[r, psi]``, first-order yaw rate, ``psi`` the yaw offset drone - pad,
  ``psi(k+1) = psi(k) + Ts (r(k) - r_pad)``.

The pad moves at constant speed along a constant turn (``v_pad`` rotates at ``r_pad``); a
standing or straight-driving pad is the special case.  A known command delay of ``d`` steps is
compensated by predicting the state over the commands already sent.

Cost: ``sum_k (x_k - x_ref,k)' Q (x_k - x_ref,k) + u_k' R u_k`` with the terminal weight
from the discrete Riccati equation (so that with no constraint active and no move blocking the
first move *is* the LQ gain's), where the velocity reference is the pad's velocity.  Inputs are
move-blocked (first block one step, growing after), which leaves a few decision variables per
axis and a constant Hessian and constraint matrix: only the gradient and the bounds depend on
the parameters, and the whole problem -- parameters to first move -- is one CasADi
``Function`` around a ``conic`` solver (daqp by default), called through ``Function.buffer``.

Constraints:

* commanded tilt, vertical speed and yaw rate within their limits (bounds on the blocks).  The
  predicted tilt and vertical speed then stay within the limits too: each follows its command
  through a unit-gain first-order lag, ``x(k+1) = a x(k) + (1 - a) u(k)``, a convex
  combination, so ``|u| <= L`` and ``|x(0)| <= L`` give ``|x(k)| <= L`` for all k;
* field of view: ``|e_x|, |e_y| <= tan(fov/2) h - margin`` (the pad stays in the bottom camera's
  image) and the descent cone ``|e_x|, |e_y| <= r0 + slope h`` (the drone comes down only as
  fast as the horizontal error shrinks), at a few points of the horizon, each family softened
  by one slack variable (an L-infinity exact penalty) so that the QP is always feasible.

If the solver fails, the command comes from the LQ gains of the same weights (saturated), and
the diagnostics say so.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.linalg
import scipy.sparse

from ..model import THESIS_P, THESIS_TS, vertical_model, x_axis_model, y_axis_model, yaw_rate_model
from ..vehicle.base import Command
from .base import LandingReference, LandingState
from ..units import wrap_angle
from .tuning import dlqr_scipy

NX, NU = 10, 4  # stacked state [tx, vx, ex, ty, vy, ey, vz, h, r, psi], inputs [px, py, vz, r]
_BIG = 1e6


def _check(cond, name, msg):
    if not cond:
        raise ValueError(f"{name}: {msg}")


def default_blocks(n_steps: int) -> tuple[int, ...]:
    """Move blocks covering ``n_steps``: 1, 1, 2, 4, 8, ... (the last block takes the rest)."""
    blocks, total, size = [], 0, 1
    while total < n_steps:
        b = min(size, n_steps - total)
        blocks.append(b)
        total += b
        size = size if len(blocks) < 2 else size * 2
    return tuple(blocks)


@dataclass(frozen=True)
class MPCSettings:
    """Settings of :class:`LandingMPC`; SI units, ranges validated on construction."""

    Ts: float = THESIS_TS  # s, controller and prediction step, > 0
    horizon: float = 4.0  # s, prediction horizon, >= Ts
    blocks: tuple[int, ...] | None = None  # move blocks (steps); None: default_blocks
    tilt_max: float = math.radians(12.0)  # rad, (0, 0.52]
    vz_max: float = 0.7  # m/s, > 0
    yaw_rate_max: float = math.radians(100.0)  # rad/s, > 0
    q_pos: float = 4.0  # 1/m^2, relative horizontal position weight, >= 0
    q_vel: float = 0.5  # s^2/m^2, relative horizontal velocity weight, >= 0
    q_tilt: float = 1.0  # 1/rad^2, tilt weight, >= 0
    r_tilt: float = 40.0  # 1/rad^2, tilt command weight, > 0
    q_height: float = 4.0  # 1/m^2, height error weight, >= 0
    q_vz: float = 1.0  # s^2/m^2, vertical speed weight, >= 0
    r_vz: float = 2.0  # s^2/m^2, vertical speed command weight, > 0
    q_yaw: float = 4.0  # 1/rad^2, yaw offset weight, >= 0
    q_yaw_rate: float = 0.1  # s^2/rad^2, >= 0
    r_yaw_rate: float = 1.0  # s^2/rad^2, > 0
    fov_half_angle: float = math.radians(32.0)  # rad, bottom camera half field of view
    fov_margin: float = 0.1  # m, keep the pad this far inside the image edge, >= 0
    cone_slope: float = 0.5  # m/m, descent cone: |e| <= cone_radius + slope h, > 0
    cone_radius: float = 0.1  # m, allowed |e| at touchdown, >= 0
    constraint_points: int = 8  # horizon points where the FOV and cone rows are imposed, >= 1
    slack_weight: float = 1e4  # quadratic slack weight, > 0
    slack_linear: float = 1e3  # linear slack weight (exact penalty), >= 0
    command_delay: float = 0.0  # s, known command delay to compensate, >= 0
    terminal: str = "dare"  # "dare" (Riccati terminal weight) or "stage"
    qp_solver: str = "daqp"  # CasADi conic plugin: "daqp", "qpoases", "osqp", ...
    model_p: tuple[float, float, float, float] = THESIS_P  # p0..p3 of the design model

    def __post_init__(self):
        _check(self.Ts > 0, "Ts", f"must be > 0 s, got {self.Ts}")
        _check(self.horizon >= self.Ts, "horizon", f"must be >= Ts = {self.Ts} s, got "
               f"{self.horizon}")
        _check(0 < self.tilt_max <= 0.52, "tilt_max",
               f"must be in (0, 0.52] rad, got {self.tilt_max}")
        _check(self.vz_max > 0, "vz_max", f"must be > 0 m/s, got {self.vz_max}")
        _check(self.yaw_rate_max > 0, "yaw_rate_max", f"must be > 0 rad/s, got "
               f"{self.yaw_rate_max}")
        for name in ("q_pos", "q_vel", "q_tilt", "q_height", "q_vz", "q_yaw", "q_yaw_rate",
                     "fov_margin", "cone_radius", "slack_linear", "command_delay"):
            _check(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")
        for name in ("r_tilt", "r_vz", "r_yaw_rate", "slack_weight", "cone_slope"):
            _check(getattr(self, name) > 0, name, f"must be > 0, got {getattr(self, name)}")
        _check(0 < self.fov_half_angle < math.pi / 2, "fov_half_angle",
               f"must be in (0, pi/2) rad, got {self.fov_half_angle}")
        _check(self.constraint_points >= 1, "constraint_points", "must be >= 1")
        _check(self.terminal in ("dare", "stage"), "terminal", "must be 'dare' or 'stage'")
        if self.blocks is not None:
            _check(len(self.blocks) > 0 and all(int(b) == b and b >= 1 for b in self.blocks),
                   "blocks", "must be positive whole numbers of steps")
            _check(sum(self.blocks) == self.steps, "blocks",
                   f"must add up to the horizon, {self.steps} steps, got {sum(self.blocks)}")

    @property
    def steps(self) -> int:
        """Horizon in steps."""
        return int(round(self.horizon / self.Ts))

    @property
    def delay_steps(self) -> int:
        return int(round(self.command_delay / self.Ts))

    @property
    def move_blocks(self) -> tuple[int, ...]:
        return tuple(self.blocks) if self.blocks is not None else default_blocks(self.steps)


@dataclass(frozen=True)
class MPCDiagnostics:
    ok: bool  # the QP solution passed the checks
    fallback: bool  # the command came from the LQ fallback
    solve_time: float  # s, wall time of the QP call
    slack_fov: float  # m, violation of the field-of-view rows
    slack_cone: float  # m, violation of the cone rows
    u_blocks: np.ndarray = field(repr=False)  # (n_blocks, 4) planned moves


def _stacked_model(s: MPCSettings):
    """Block-diagonal ``(F, G, E)``: ``x+ = F x + G u + E w``, ``w = [vpx, vpy, r_pad]``."""
    mx = x_axis_model(s.model_p).resample(s.Ts)
    my = y_axis_model(s.model_p).resample(s.Ts)
    mz = vertical_model(s.Ts)
    mr = yaw_rate_model(s.Ts)
    F = np.zeros((NX, NX))
    G = np.zeros((NX, NU))
    E = np.zeros((NX, 3))
    for i, m in ((0, mx), (3, my)):
        F[i:i + 3, i:i + 3] = m.F
        G[i:i + 3, i // 3] = m.G[:, 0]
        E[i + 2, i // 3] = -s.Ts
    az, ar = mz.F[0, 0], mr.F[0, 0]
    F[6:8, 6:8] = [[az, 0.0], [s.Ts, 1.0]]
    G[6, 2] = 1.0 - az
    F[8:10, 8:10] = [[ar, 0.0], [s.Ts, 1.0]]
    G[8, 3] = 1.0 - ar
    E[9, 2] = -s.Ts
    return F, G, E


def _weights(s: MPCSettings):
    Q = np.diag([s.q_tilt, s.q_vel, s.q_pos, s.q_tilt, s.q_vel, s.q_pos, s.q_vz, s.q_height,
                 s.q_yaw_rate, s.q_yaw])
    R = np.diag([s.r_tilt, s.r_tilt, s.r_vz, s.r_yaw_rate])
    return Q, R


def _axis_slices():
    return ((slice(0, 3), [0]), (slice(3, 6), [1]), (slice(6, 8), [2]), (slice(8, 10), [3]))


def lq_gains(s: MPCSettings, F, G):
    """Per-axis DARE ``(K, P)``, block diagonal: the fallback and the terminal weight."""
    Q, R = _weights(s)
    K = np.zeros((NU, NX))
    P = np.zeros((NX, NX))
    for xs, us in _axis_slices():
        Ka, Pa = dlqr_scipy(F[xs, xs], G[xs, us], Q[xs, xs], R[np.ix_(us, us)])
        K[np.ix_(us, range(NX)[xs])] = Ka
        P[xs, xs] = Pa
    return K, P


def _sparse(M) -> ca.DM:
    """A constant for the CasADi function with its exact zeros structural, so that the
    products skip them (the axes are decoupled: most of each matrix is zero)."""
    M = np.atleast_2d(np.asarray(M, dtype=float))
    if M.shape[0] == 1 and M.shape[1] > 1:
        M = M.T  # the vectors are columns
    return ca.DM(scipy.sparse.csc_matrix(M))


def steady_tilt_per_speed(F, G) -> tuple[float, float]:
    """Tilt (rad) per m/s of steady body speed on the x and y axes of the stacked model."""
    return ((1.0 - F[1, 1]) / (F[1, 0] + G[1, 0]), (1.0 - F[4, 4]) / (F[4, 3] + G[4, 1]))


class _Problem:
    """What a :class:`LandingMPC` needs that depends on its settings only: the model, the
    LQ fallback and the CasADi function (built once per settings, shared by instances)."""


def _build(s: MPCSettings) -> _Problem:
    p = _Problem()
    p.F, p.G, p.E = _stacked_model(s)
    p.K_lq, P = lq_gains(s, p.F, p.G)
    N, d = s.steps, s.delay_steps
    blocks = s.move_blocks
    nb = len(blocks)
    p.n_blocks = nb
    # Blocking: u_k = U[block(k)], U ordered block-major [b0: px py vz r, b1: ...].
    Tb = np.zeros((N * NU, nb * NU))
    k = 0
    for j, b in enumerate(blocks):
        for _ in range(b):
            Tb[k * NU:(k + 1) * NU, j * NU:(j + 1) * NU] = np.eye(NU)
            k += 1
    # Prediction x_1..x_N = Phi x0 + Gam u + Gw w (w stacked per step).
    Phi = np.zeros((N * NX, NX))
    Gam = np.zeros((N * NX, N * NU))
    Gw = np.zeros((N * NX, N * 3))
    powers = [np.eye(NX)]
    for i in range(N):
        powers.append(powers[-1] @ p.F)
    for i in range(N):
        Phi[i * NX:(i + 1) * NX] = powers[i + 1]
        for j in range(i + 1):
            Gam[i * NX:(i + 1) * NX, j * NU:(j + 1) * NU] = powers[i - j] @ p.G
            Gw[i * NX:(i + 1) * NX, j * 3:(j + 1) * 3] = powers[i - j] @ p.E
    Q, R = _weights(s)
    Qbar = scipy.linalg.block_diag(*([Q] * (N - 1) + [P if s.terminal == "dare" else Q]))
    Rbar = scipy.linalg.block_diag(*([R] * N))
    GT = Gam @ Tb
    n = nb * NU + 2  # + slacks (fov, cone)
    H = np.zeros((n, n))
    H[:nb * NU, :nb * NU] = 2.0 * (GT.T @ Qbar @ GT + Tb.T @ Rbar @ Tb)
    H[nb * NU:, nb * NU:] = 2.0 * s.slack_weight * np.eye(2)
    H = 0.5 * (H + H.T)
    # Constraint rows at points of the horizon (after the delay, the prediction starts).
    pts = np.unique(np.round(np.geomspace(1, N, s.constraint_points)).astype(int)) - 1
    rows, sl = [], []
    tan = math.tan(s.fov_half_angle)
    for i in pts:
        base = i * NX
        for ax in (2, 5):
            for sign in (1.0, -1.0):
                for fam, slope in ((0, tan), (1, s.cone_slope)):
                    r = np.zeros(NX * N)
                    r[base + ax] = sign
                    r[base + 7] = -slope
                    rows.append(r)
                    sl.append(fam)
    S = np.array(rows)  # (m, N*NX) selects sign*e - slope*h at the points
    m = S.shape[0]
    A = np.zeros((m, n))
    A[:, :nb * NU] = S @ GT
    A[np.arange(m), nb * NU + np.array(sl)] = -1.0
    # Row bounds: S (Phi x0 + Gw w) + A u <= c_row
    c_row = np.array([-s.fov_margin if f == 0 else s.cone_radius for f in sl])
    p._pts, p._m, p._n = pts, m, n
    p._A, p._S = A, S

    # ---- the CasADi function: parameters -> QP data -> first move -----------------
    # Everything parameter-dependent is linear in x_d (the state after the delay), the
    # pad-velocity sequences vx(k), vy(k) (k = 0..N, yaw-aligned frame), r_pad, href and
    # yref, so all the big products are precomputed here and the Function only does
    # small matrix-vector products.
    kx, ky = steady_tilt_per_speed(p.F, p.G)
    # w_k = [vx(k), vy(k), r_pad] for k = 0..N-1; x_ref at step k+1 uses v(k+1).
    Wx = np.kron(np.eye(N, N + 1), [[1.0], [0.0], [0.0]])  # (3N, N+1): W from vx(0..N)
    Wy = np.kron(np.eye(N, N + 1), [[0.0], [1.0], [0.0]])
    Wr = np.tile([0.0, 0.0, 1.0], N)
    shift = np.eye(N, N + 1, k=1)  # picks v(1..N)
    Xx = np.kron(shift, np.array([[kx, 1, 0, 0, 0, 0, 0, 0, 0, 0]]).T)  # (N*NX, N+1)
    Xy = np.kron(shift, np.array([[0, 0, 0, ky, 1, 0, 0, 0, 0, 0]]).T)
    Xh = np.tile(np.eye(NX)[7], N)
    Xrr = np.tile(np.eye(NX)[8], N)
    Xy_aw = np.tile(np.eye(NX)[9], N)
    Ux = np.kron(np.eye(N, N + 1), np.array([[kx, 0, 0, 0]]).T)  # input ref (N*NU, N+1)
    Uy = np.kron(np.eye(N, N + 1), np.array([[0, ky, 0, 0]]).T)
    Urr = np.tile([0.0, 0.0, 0.0, 1.0], N)
    Mq = 2.0 * GT.T @ Qbar  # (nb*NU, N*NX)
    Mr = 2.0 * Tb.T @ Rbar  # (nb*NU, N*NU)
    Gx = Mq @ Phi
    Gvx = Mq @ (Gw @ Wx - Xx) - Mr @ Ux
    Gvy = Mq @ (Gw @ Wy - Xy) - Mr @ Uy
    Grp = Mq @ (Gw @ Wr - Xrr) - Mr @ Urr
    Gh = -Mq @ Xh
    Gyaw = -Mq @ Xy_aw
    Sx, Svx, Svy, Srp = S @ Phi, S @ Gw @ Wx, S @ Gw @ Wy, S @ Gw @ Wr
    # Delay: x_d = F^d x0 + sum_j F^(d-1-j) (G u_j + E w_j), pad velocity rotating.
    Fd = np.linalg.matrix_power(p.F, d)
    Dp = np.hstack([np.linalg.matrix_power(p.F, d - 1 - j) @ p.G for j in range(d)]) \
        if d else np.zeros((NX, NU))
    De = [np.linalg.matrix_power(p.F, d - 1 - j) @ p.E for j in range(d)]

    x0 = ca.MX.sym("x0", NX)  # measured state in the yaw-aligned frame
    pend = ca.MX.sym("pending", max(d, 1) * NU)  # commands sent but not yet applied
    vp = ca.MX.sym("vp", 2)  # pad velocity, yaw-aligned frame, now
    rp = ca.MX.sym("rp")  # pad yaw rate
    href = ca.MX.sym("href")
    yref = ca.MX.sym("yref")
    enable = ca.MX.sym("enable", 2)  # fov, cone
    xd = ca.mtimes(_sparse(Fd), x0)
    if d:
        xd = xd + ca.mtimes(_sparse(Dp), pend)
        for j in range(d):
            c_, s_ = ca.cos(rp * s.Ts * j), ca.sin(rp * s.Ts * j)
            w = ca.vertcat(c_ * vp[0] - s_ * vp[1], s_ * vp[0] + c_ * vp[1], rp)
            xd = xd + ca.mtimes(_sparse(De[j]), w)
    ang = rp * s.Ts * ca.DM(np.arange(d, d + N + 1))
    vx = ca.cos(ang) * vp[0] - ca.sin(ang) * vp[1]
    vy = ca.sin(ang) * vp[0] + ca.cos(ang) * vp[1]
    g_u = (ca.mtimes(_sparse(Gx), xd) + ca.mtimes(_sparse(Gvx), vx)
           + ca.mtimes(_sparse(Gvy), vy) + _sparse(Grp) * rp + _sparse(Gh) * href
           + _sparse(Gyaw) * yref)
    g = ca.densify(ca.vertcat(g_u, ca.DM([s.slack_linear, s.slack_linear])))
    fam = np.array(sl)
    relax = ca.mtimes(ca.DM(np.eye(2)[fam] * _BIG), 1 - enable)
    uba = ca.densify(ca.DM(c_row) - ca.mtimes(_sparse(Sx), xd) - ca.mtimes(_sparse(Svx), vx)
                     - ca.mtimes(_sparse(Svy), vy) - _sparse(Srp) * rp + relax)
    lim = np.tile([s.tilt_max, s.tilt_max, s.vz_max, s.yaw_rate_max], nb)
    lbx = np.concatenate([-lim, [0.0, 0.0]])
    ubx = np.concatenate([lim, [np.inf, np.inf]])
    opts = {"error_on_fail": False}
    if s.qp_solver == "qpoases":
        opts.update(printLevel="none")
    elif s.qp_solver == "osqp":
        opts.update(osqp={"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7})
    solver = ca.conic("qp", s.qp_solver, {"h": ca.DM(H).sparsity(),
                                          "a": ca.DM(A).sparsity()}, opts)
    z0 = ca.MX.sym("z0", n)
    sol = solver(h=ca.DM(H), g=g, a=ca.DM(A), lba=-ca.inf, uba=uba, lbx=ca.DM(lbx),
                 ubx=ca.DM(ubx), x0=z0)
    z = sol["x"]
    # the checks of the solution, inside the function: the largest violation of a row or a
    # bound, and a sum that is finite only when every element is
    viol = ca.mmax(ca.vertcat(ca.mtimes(ca.DM(A), z) - uba, ca.DM(lbx) - z, z - ca.DM(ubx)))
    p.function = ca.Function("landing_mpc",
                             [x0, pend, vp, rp, href, yref, enable, z0],
                             [z, ca.vertcat(viol, ca.sum1(z)), xd])
    p.H, p.lbx, p.ubx = H, lbx, ubx
    return p


_PROBLEMS: dict = {}


def _problem(s: MPCSettings) -> _Problem:
    """The built problem of ``s``, cached: a seed study or a benchmark builds it once."""
    try:
        hit = _PROBLEMS.get(s)
    except TypeError:  # unhashable settings (e.g. blocks given as a list): no cache
        return _build(s)
    if hit is None:
        if len(_PROBLEMS) >= 16:
            _PROBLEMS.clear()
        hit = _PROBLEMS[s] = _build(s)
    return hit


class LandingMPC:
    """The landing MPC behind the controller protocol: ``step(t, state, reference)``."""

    def __init__(self, settings: MPCSettings = MPCSettings()):
        self.settings = s = settings
        p = _problem(s)
        self.F, self.G, self.E, self.K_lq = p.F, p.G, p.E, p.K_lq
        self.n_blocks, self.function = p.n_blocks, p.function
        self._pts, self._m, self._n, self._A, self._S = p._pts, p._m, p._n, p._A, p._S
        self._H, self._lbx, self._ubx = p.H, p.lbx, p.ubx
        n, d = p._n, s.delay_steps
        self._buf, self._trigger = self.function.buffer()
        self._in = [np.zeros(NX), np.zeros(max(d, 1) * NU), np.zeros(2), np.zeros(1),
                    np.zeros(1), np.zeros(1), np.zeros(2), np.zeros(n)]
        self._out = [np.zeros(n), np.zeros(2), np.zeros(NX)]
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._out):
            self._buf.set_res(i, memoryview(a))
        self._lim = (s.tilt_max, s.tilt_max, s.vz_max, s.yaw_rate_max)
        self.reset(0.0, LandingState())

    def steady_tilt_per_speed(self) -> tuple[float, float]:
        """Tilt (rad) per m/s of steady body speed on the x and y axes of the design model."""
        return steady_tilt_per_speed(self.F, self.G)

    # ----------------------------------------------------------------------------------
    def reset(self, t: float, state: LandingState, command: Command = Command()) -> None:
        """Forget the plan; the commands in flight are taken to equal ``command``."""
        if self.settings.delay_steps:
            self._in[1][:] = np.tile(np.array(command, dtype=float), self.settings.delay_steps)
        self._in[7][:] = 0.0
        self._last = (True, 0.0, np.zeros(self._n))  # ok, solve time, solution (or fallback)

    @property
    def pending(self) -> np.ndarray:
        """The commands sent but not yet applied, ``(delay_steps, 4)``, oldest first."""
        return self._in[1][:self.settings.delay_steps * NU].reshape(-1, NU).copy()

    @property
    def diagnostics(self) -> MPCDiagnostics:
        ok, dt, z = self._last
        return MPCDiagnostics(ok, not ok, dt, float(z[-2]), float(z[-1]),
                              z[:self.n_blocks * NU].reshape(self.n_blocks, NU))

    def frame_state(self, state: LandingState) -> np.ndarray:
        """The stacked state in the yaw-aligned level frame."""
        c, sn = math.cos(state.yaw), math.sin(state.yaw)
        ex, ey = state.rel_position
        return np.array([state.tilt[0], state.velocity_body[0], c * ex + sn * ey,
                         state.tilt[1], state.velocity_body[1], -sn * ex + c * ey,
                         state.vz, state.height, state.yaw_rate,
                         wrap_angle(state.yaw_offset)])

    def step(self, t: float, state: LandingState, reference: LandingReference) -> Command:
        s = self.settings
        inp = self._in
        x0 = inp[0]
        x0[:] = self.frame_state(state)
        c, sn = math.cos(state.yaw), math.sin(state.yaw)
        vpx, vpy = state.pad_velocity
        inp[2][0], inp[2][1] = c * vpx + sn * vpy, -sn * vpx + c * vpy
        inp[3][0] = state.pad_yaw_rate
        inp[4][0] = reference.height
        # yaw offset target, unwrapped next to the current offset
        psi = float(x0[9])
        inp[5][0] = psi + wrap_angle(reference.yaw_offset - psi)
        inp[6][0], inp[6][1] = float(reference.fov), float(reference.cone)
        t0 = time.perf_counter()
        self._trigger()
        dt = time.perf_counter() - t0
        z = self._out[0]
        viol, total = self._out[1]
        lim = self._lim
        if math.isfinite(total) and viol <= 1e-5:
            u = [min(max(float(v), -m), m) for v, m in zip(z[:NU], lim)]
            inp[7][:] = z  # warm start for solvers that take one
            self._last = (True, dt, z.copy())
        else:
            kx, ky = self.steady_tilt_per_speed()
            vx, vy = inp[2]
            x_ref = np.array([kx * vx, vx, 0, ky * vy, vy, 0, 0, reference.height,
                              state.pad_yaw_rate, inp[5][0]])
            u_ref = np.array([kx * vx, ky * vy, 0.0, state.pad_yaw_rate])
            u = u_ref - self.K_lq @ (self._out[2] - x_ref)
            u = [min(max(float(v), -m), m) for v, m in zip(u, lim)]
            self._last = (False, dt, np.concatenate([np.tile(u, self.n_blocks),
                                                      [math.nan, math.nan]]))
        if s.delay_steps:  # the commands in flight, oldest first
            pend = inp[1]
            pend[:-NU] = pend[NU:].copy()
            pend[-NU:] = u
        return Command(pitch=u[0], roll=u[1], vz=u[2], yaw_rate=u[3])
