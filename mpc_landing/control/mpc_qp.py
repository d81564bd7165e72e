"""The landing MPC's condensed QP (see :mod:`.mpc` for the formulation): the stacked model,
the LQ fallback and terminal weight, and the CasADi function from parameters to first move,
built once per :class:`~.mpc_settings.MPCSettings`."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import scipy.linalg
import scipy.sparse

from ..model import first_order_model, x_axis_model, y_axis_model
from .mpc_settings import MPCSettings
from .tuning import dlqr

NX, NU = 10, 4  # stacked state [tx, vx, ex, ty, vy, ey, vz, h, r, psi], inputs [px, py, vz, r]
_BIG = 1e6



def _stacked_model(s: MPCSettings):
    """Block-diagonal ``(F, G, E)``: ``x+ = F x + G u + E w``, ``w = [vpx, vpy, r_pad]``."""
    mx = x_axis_model(s.model_p).resample(s.Ts)
    my = y_axis_model(s.model_p).resample(s.Ts)
    mz = first_order_model(s.vz_time_constant, s.Ts)
    mr = first_order_model(s.yaw_rate_time_constant, s.Ts)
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
        Ka, Pa, _ = dlqr(F[xs, xs], G[xs, us], Q[xs, xs], R[np.ix_(us, us)])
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
    Gd = np.zeros((N * NX, 2))  # the air velocity dw (yaw-aligned frame), constant
    # drag: v(k+1) = F11 v + ... + (1 - F11) dw on the x and y axes
    Ed = np.zeros((NX, 2))
    Ed[1, 0], Ed[4, 1] = 1.0 - p.F[1, 1], 1.0 - p.F[4, 4]
    p.Ed = Ed
    powers = [np.eye(NX)]
    for i in range(N):
        powers.append(powers[-1] @ p.F)
    for i in range(N):
        Phi[i * NX:(i + 1) * NX] = powers[i + 1]
        for j in range(i + 1):
            Gam[i * NX:(i + 1) * NX, j * NU:(j + 1) * NU] = powers[i - j] @ p.G
            Gw[i * NX:(i + 1) * NX, j * 3:(j + 1) * 3] = powers[i - j] @ p.E
            Gd[i * NX:(i + 1) * NX] += powers[i - j] @ Ed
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
    tans = {2: math.tan(s.fov_half_angles[0]), 5: math.tan(s.fov_half_angles[1])}
    for i in pts:
        base = i * NX
        for ax in (2, 5):
            for sign in (1.0, -1.0):
                for fam, slope in ((0, tans[ax]), (1, s.cone_slope)):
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
    # Row bounds: S (Phi x0 + Gw w) + A u <= c_row (+ the cone's radius r0 on its rows, a
    # parameter: the sequencer narrows it for the final centimetres)
    c_row = np.array([-s.fov_margin if f == 0 else 0.0 for f in sl])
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
    # The tilt and command that make the drone follow the pad's velocity sequence v(k) (which
    # turns on a curve): the model inverted, tilt(k) = (v(k+1) - F11 v(k)) / F10 and
    # u(k) = (tilt(k+1) - F00 tilt(k)) / G0 (v extrapolated past the end) -- for a straight
    # pad the steady tilt k v; on a turn it adds the centripetal tilt.
    def tilt_rows(i0):  # (N+1, N+1): tilt(k) from v(0..N) on the axis starting at state i0
        f00, f10, f11 = p.F[i0, i0], p.F[i0 + 1, i0], p.F[i0 + 1, i0 + 1]
        T = np.zeros((N + 1, N + 1))
        for k in range(N):
            T[k, k + 1], T[k, k] = 1.0 / f10, -f11 / f10
        # at the horizon's end v(N+1) extrapolated linearly, 2 v(N) - v(N-1)
        T[N, N], T[N, N - 1] = (2.0 - f11) / f10, -1.0 / f10
        g0 = p.G[i0, i0 // 3]
        U = (T[1:] - f00 * T[:-1]) / g0  # (N, N+1): u(k), k = 0..N-1
        return T, U

    Tx, Utx = tilt_rows(0)
    Ty, Uty = tilt_rows(3)
    Xx = np.zeros((N * NX, N + 1))  # state refs of x_1..x_N from vx(0..N)
    Xy = np.zeros((N * NX, N + 1))
    for i in range(N):
        Xx[i * NX + 0], Xx[i * NX + 1, i + 1] = Tx[i + 1], 1.0
        Xy[i * NX + 3], Xy[i * NX + 4, i + 1] = Ty[i + 1], 1.0
    Xh = np.tile(np.eye(NX)[7], N)
    Xrr = np.tile(np.eye(NX)[8], N)
    Xy_aw = np.tile(np.eye(NX)[9], N)
    Ux = np.zeros((N * NU, N + 1))  # input refs u_0..u_{N-1}
    Uy = np.zeros((N * NU, N + 1))
    Ux[0::NU], Uy[1::NU] = Utx, Uty
    Urr = np.tile([0.0, 0.0, 0.0, 1.0], N)
    Mq = 2.0 * GT.T @ Qbar  # (nb*NU, N*NX)
    Mr = 2.0 * Tb.T @ Rbar  # (nb*NU, N*NU)
    Gx = Mq @ Phi
    Gvx = Mq @ (Gw @ Wx - Xx) - Mr @ Ux
    Gvy = Mq @ (Gw @ Wy - Xy) - Mr @ Uy
    Grp = Mq @ (Gw @ Wr - Xrr) - Mr @ Urr
    Gh = -Mq @ Xh
    Gyaw = -Mq @ Xy_aw
    # offset-free: the air velocity shifts the steady tilt and command by -k dw
    Xd = np.zeros((N * NX, 2))
    Xd[0::NX, 0], Xd[3::NX, 1] = -kx, -ky
    Ud = np.zeros((N * NU, 2))
    Ud[0::NU, 0], Ud[1::NU, 1] = -kx, -ky
    Gdw = Mq @ (Gd - Xd) - Mr @ Ud
    Sx, Svx, Svy, Srp = S @ Phi, S @ Gw @ Wx, S @ Gw @ Wy, S @ Gw @ Wr
    Sd = S @ Gd
    # Delay: x_d = F^d x0 + sum_j F^(d-1-j) (G u_j + E w_j), pad velocity rotating.
    Fd = np.linalg.matrix_power(p.F, d)
    Dp = np.hstack([np.linalg.matrix_power(p.F, d - 1 - j) @ p.G for j in range(d)]) \
        if d else np.zeros((NX, NU))
    De = [np.linalg.matrix_power(p.F, d - 1 - j) @ p.E for j in range(d)]
    Dd = sum((np.linalg.matrix_power(p.F, d - 1 - j) @ Ed for j in range(d)),
             np.zeros((NX, 2)))

    x0 = ca.MX.sym("x0", NX)  # measured state in the yaw-aligned frame
    pend = ca.MX.sym("pending", max(d, 1) * NU)  # commands sent but not yet applied
    vp = ca.MX.sym("vp", 2)  # pad velocity, yaw-aligned frame, now
    rp = ca.MX.sym("rp")  # pad yaw rate
    href = ca.MX.sym("href")
    yref = ca.MX.sym("yref")
    enable = ca.MX.sym("enable", 2)  # fov, cone
    r0 = ca.MX.sym("r0")  # m, the cone's radius at the pad
    dw = ca.MX.sym("dw", 2)  # air velocity (the drag's disturbance), yaw-aligned frame
    xd = ca.mtimes(_sparse(Fd), x0)
    if d:
        xd = xd + ca.mtimes(_sparse(Dp), pend) + ca.mtimes(_sparse(Dd), dw)
        for j in range(d):
            c_, s_ = ca.cos(rp * s.Ts * j), ca.sin(rp * s.Ts * j)
            w = ca.vertcat(c_ * vp[0] - s_ * vp[1], s_ * vp[0] + c_ * vp[1], rp)
            xd = xd + ca.mtimes(_sparse(De[j]), w)
    ang = rp * s.Ts * ca.DM(np.arange(d, d + N + 1))
    vx = ca.cos(ang) * vp[0] - ca.sin(ang) * vp[1]
    vy = ca.sin(ang) * vp[0] + ca.cos(ang) * vp[1]
    g_u = (ca.mtimes(_sparse(Gx), xd) + ca.mtimes(_sparse(Gvx), vx)
           + ca.mtimes(_sparse(Gvy), vy) + _sparse(Grp) * rp + _sparse(Gh) * href
           + _sparse(Gyaw) * yref + ca.mtimes(_sparse(Gdw), dw))
    g = ca.densify(ca.vertcat(g_u, ca.DM([s.slack_linear, s.slack_linear])))
    fam = np.array(sl)
    relax = ca.mtimes(ca.DM(np.eye(2)[fam] * _BIG), 1 - enable)
    uba = ca.densify(ca.DM(c_row) + ca.DM((fam == 1).astype(float)) * r0
                     - ca.mtimes(_sparse(Sx), xd) - ca.mtimes(_sparse(Svx), vx)
                     - ca.mtimes(_sparse(Svy), vy) - _sparse(Srp) * rp
                     - ca.mtimes(_sparse(Sd), dw) + relax)
    lim = np.tile([s.tilt_max, s.tilt_max, s.vz_max, s.yaw_rate_max], nb)
    lbx = np.concatenate([-lim, [0.0, 0.0]])
    ubx = np.concatenate([lim, [np.inf, np.inf]])
    # the tilt bounds in the model's tilt: a plant of known gain k turns the commanded limit
    # into k tilt_max of the model's (the command, tilt / k, then meets the airframe's limit)
    kt = ca.MX.sym("kt")
    tilt = ca.DM(np.concatenate([np.tile([1.0, 1.0, 0.0, 0.0], nb), [0.0, 0.0]]))
    scale = 1.0 + (kt - 1.0) * tilt
    lbx_k, ubx_k = ca.DM(lbx) * scale, ca.DM(ubx) * scale
    opts = {"error_on_fail": False}
    if s.qp_solver == "qpoases":
        opts.update(printLevel="none")
    elif s.qp_solver == "osqp":
        opts.update(osqp={"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7})
    z0 = ca.MX.sym("z0", n)
    if s.qp_solver == "daqp":
        # daqp gets the QP in its least-distance form: with H = R'R (Cholesky, once, here)
        # and z = R^-1 y, min 1/2 y'y + (R^-T g)'y s.t. A R^-1 y <= uba and the bounds on z
        # as rows of R^-1.  Given H, this dual active-set solver makes that transformation
        # at every call; made here, a call of the bench landing takes ~0.75 of the time
        # (benchmarks/mpc_ldp.py; qpOASES and OSQP are slower on it, and get the QP as posed).
        Rc = np.linalg.cholesky(H).T
        Ri = scipy.linalg.solve_triangular(Rc, np.eye(n))
        A_ldp = np.vstack([A @ Ri, Ri])
        solver = ca.conic("qp", s.qp_solver, {"h": ca.DM.eye(n).sparsity(),
                                              "a": ca.DM(A_ldp).sparsity()}, opts)
        sol = solver(h=ca.DM.eye(n), g=ca.mtimes(ca.DM(Ri.T), g), a=ca.DM(A_ldp),
                     lba=ca.vertcat(-ca.inf * ca.DM.ones(m), lbx_k),
                     uba=ca.vertcat(uba, ubx_k), lbx=-ca.inf, ubx=ca.inf,
                     x0=ca.mtimes(ca.DM(Rc), z0))
        z = ca.mtimes(ca.DM(Ri), sol["x"])
    else:
        solver = ca.conic("qp", s.qp_solver, {"h": ca.DM(H).sparsity(),
                                              "a": ca.DM(A).sparsity()}, opts)
        z = solver(h=ca.DM(H), g=g, a=ca.DM(A), lba=-ca.inf, uba=uba, lbx=lbx_k,
                   ubx=ubx_k, x0=z0)["x"]
    # the checks of the solution, inside the function: the largest violation of a row or a
    # bound, and a sum that is finite only when every element is
    viol = ca.mmax(ca.vertcat(ca.mtimes(ca.DM(A), z) - uba, lbx_k - z, z - ubx_k))
    p.function = ca.Function("landing_mpc",
                             [x0, pend, vp, rp, href, yref, enable, dw, r0, kt, z0],
                             [z, ca.vertcat(viol, ca.sum1(z)), xd])
    # the QP as posed (daqp gets its least-distance form), for checks: the same parameters
    # -> gradient g, row bounds uba and bounds lbx, ubx of min 1/2 z'Hz + g'z, A z <= uba,
    # lbx <= z <= ubx
    p.qp_data = ca.Function("landing_mpc_qp",
                            [x0, pend, vp, rp, href, yref, enable, dw, r0, kt],
                            [g, uba, lbx_k, ubx_k])
    p.H = H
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
