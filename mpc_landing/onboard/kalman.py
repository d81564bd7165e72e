"""The pad filter's pure math (:mod:`.estimation` keeps the bookkeeping): the constant-speed
prediction (the velocity turning with the estimated yaw rate) and the gated update on the
covariance kept as its blocks, in plain floats.  Checked against filterpy's full-matrix
filter (tests/test_estimation.py)."""

from __future__ import annotations

import math

import numpy as np

from ..units import wrap_angle

# chi^2 quantiles (99 %) for 1, 2, 3 degrees of freedom: the gate of a measurement update.
GATE_CHI2 = {1: 6.635, 2: 9.210, 3: 11.345}
NX = 6

# The filter's numbers, all plain floats:
#   x = (rx, ry, vx, vy, psi, omega)
#   p = (a0, a1, a2,  b00, b01, b10, b11,  c0, c1, c2,  y0, y1, y2)
# with A = [[a0, a1], [a1, a2]] = cov(r), B = [[b00, b01], [b10, b11]] = cov(r, v),
# C = [[c0, c1], [c1, c2]] = cov(v), Y = [[y0, y1], [y1, y2]] = cov(psi, omega).
# q = (qrr, qrv, qvv, qyy, qyw, qww): the process noise of one prediction, per axis.


TURN_SIGMAS = 2.0  # the turn's yaw rate is shrunk by its uncertainty at this many sigma
_K2 = TURN_SIGMAS * TURN_SIGMAS
_cos, _sin = math.cos, math.sin  # (module-level names: the prediction runs every step)


def turn(om: float, var_om: float, dt: float) -> tuple[float, float]:
    """``(cos, sin)`` of the velocity's turn over ``dt``: the estimated yaw rate shrunk towards
    0 by its uncertainty, ``om * om^2 / (om^2 + (2 sigma)^2)``.  A turn seen well (S2: 0.15
    rad/s at sigma 0.027) counts 89 %; a yaw rate within its noise, or one left over
    from a lost track while the uncertainty grows, hardly turns the prediction (unshrunk, a
    -0.04 rad/s left by a re-acquisition turned a straight 3.25 m/s pad's predicted path off
    the real one, and the drone chased it: pad speed 3.25 m/s, LQI 92 -> 38 of 100)."""
    w = om * om * om / (om * om + _K2 * var_om) if var_om > 0.0 else om
    return _cos(w * dt), _sin(w * dt)


def cv_predict(x: tuple, p: tuple, dt: float, u: tuple, q: tuple) -> tuple[tuple, tuple]:
    """``x = F x - dt [u0, u1, 0, 0, u2, 0]``, ``P = F P F' + Q``: ``r += dt (v - u)``, the
    velocity turned by the estimated yaw rate, ``v = R(w dt) v`` (a robot drives along its
    heading: the coordinated turn, ``w`` the yaw rate by :func:`turn`, taken as known over the
    step, so the yaw pair stays apart), ``psi += dt (omega - u2)``; by blocks."""
    rx, ry, vx, vy, psi, om = x
    a0, a1, a2, b00, b01, b10, b11, c0, c1, c2, y0, y1, y2 = p
    qrr, qrv, qvv, qyy, qyw, qww = q
    d2 = dt * dt
    oo = om * om  # (turn(), inlined: this runs on every step and replay)
    th = dt * om * oo / (oo + _K2 * y2) if y2 > 0.0 else dt * om
    cs, sn = _cos(th), _sin(th)
    x = (rx + dt * (vx - u[0]), ry + dt * (vy - u[1]), cs * vx - sn * vy, sn * vx + cs * vy,
         wrap_angle(psi + dt * (om - u[2])), om)
    # B+ = (B + dt C) R'; C+ = R C R' by the double angle (C symmetric)
    m00, m01, m10, m11 = b00 + dt * c0, b01 + dt * c1, b10 + dt * c1, b11 + dt * c2
    c2t, s2t = cs * cs - sn * sn, 2.0 * cs * sn
    mc, dc = 0.5 * (c0 + c2), 0.5 * (c0 - c2)
    dr = dc * c2t - c1 * s2t
    p = (a0 + 2.0 * dt * b00 + d2 * c0 + qrr, a1 + dt * (b01 + b10) + d2 * c1,
         a2 + 2.0 * dt * b11 + d2 * c2 + qrr,
         cs * m00 - sn * m01 + qrv, sn * m00 + cs * m01, cs * m10 - sn * m11,
         sn * m10 + cs * m11 + qrv,
         mc + dr + qvv, dc * s2t + c1 * c2t, mc - dr + qvv,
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


# The filter with the drone odometry's own velocity error (issue 32: PX4's EKF velocity is off
# the truth by ~0.2 m/s, correlated over seconds): two more states, full-matrix, numpy.
#   x = (rx, ry, vx, vy, psi, omega, bx, by), b = odometry's velocity - the drone's true one,
#   so r' = v + b - u; b a first-order Gauss-Markov process, b(k+1) = phi b(k) + noise.
NXB = 8
_R, _V, _B = slice(0, 2), slice(2, 4), slice(6, 8)


def bias_from_blocks(p: tuple, b_var: float) -> np.ndarray:
    """The 8x8 covariance of the blocks ``p`` with an uncorrelated bias of variance ``b_var``
    per axis."""
    P = np.zeros((NXB, NXB))
    P[:6, :6] = blocks_to_matrix(p)
    P[6, 6] = P[7, 7] = b_var
    return P


def cvb_predict(x: tuple, P: np.ndarray, dt: float, u: tuple, q: tuple) -> tuple:
    """:func:`cv_predict` with the bias: ``r += dt (v + b - u)``, ``b *= phi``; ``q`` as there
    plus ``(phi, qbb)``, ``qbb`` the bias's driving noise over ``dt``."""
    rx, ry, vx, vy, psi, om, bx, by = x
    qrr, qrv, qvv, qyy, qyw, qww, phi, qbb = q
    F = np.eye(NXB)
    F[0, 2] = F[1, 3] = F[0, 6] = F[1, 7] = F[4, 5] = dt
    F[6, 6] = F[7, 7] = phi
    cs, sn = turn(om, float(P[5, 5]), dt)  # the coordinated turn, as cv_predict
    F[2, 2], F[2, 3], F[3, 2], F[3, 3] = cs, -sn, sn, cs
    P = F @ P @ F.T
    for i, j, v in ((0, 0, qrr), (1, 1, qrr), (0, 2, qrv), (1, 3, qrv), (2, 2, qvv),
                    (3, 3, qvv), (4, 4, qyy), (4, 5, qyw), (5, 5, qww), (6, 6, qbb),
                    (7, 7, qbb)):
        P[i, j] += v
        if i != j:
            P[j, i] += v
    x = (rx + dt * (vx + bx - u[0]), ry + dt * (vy + by - u[1]), cs * vx - sn * vy,
         sn * vx + cs * vy, wrap_angle(psi + dt * (om - u[2])), om, phi * bx, phi * by)
    return x, P


def _linear_update(x: tuple, P: np.ndarray, idx, y: np.ndarray, R: np.ndarray):
    """Update observing the states ``idx`` (a slice or a list) with innovation ``y``, noise
    ``R``; Joseph form, written out: (I-KH) P (I-KH)' + K R K' = P - K HP - (K HP)' + K S K'
    (HP: the observed rows)."""
    HP = P[idx]
    S = HP[:, idx] + R
    if len(S) == 2:  # (closed form: numpy's inv is most of a 2x2 update's time)
        a, b, c, d = S[0, 0], S[0, 1], S[1, 0], S[1, 1]
        det = a * d - b * c
        Si = np.array([[d, -b], [-c, a]]) / det
    else:
        Si = np.linalg.inv(S)
    K = HP.T @ Si
    KHP = K @ HP
    P = P - KHP - KHP.T + K @ S @ K.T
    return tuple(np.asarray(x) + K @ y), 0.5 * (P + P.T), float(y @ Si @ y)


def cvb_update(x: tuple, P: np.ndarray, z: tuple, R: tuple, z_psi: float | None = None,
               var_psi: float | None = None) -> tuple:
    """:func:`cv_update` on the biased state."""
    r0, r1, r2 = R
    if z_psi is None or var_psi is None:
        y = np.array([z[0] - x[0], z[1] - x[1]])
        xu, P, nis = _linear_update(x, P, _R, y, np.array([[r0, r1], [r1, r2]]))
    else:
        y = np.array([z[0] - x[0], z[1] - x[1], wrap_angle(z_psi - x[4])])
        xu, P, nis = _linear_update(x, P, [0, 1, 4], y, np.array(
            [[r0, r1, 0.0], [r1, r2, 0.0], [0.0, 0.0, var_psi]]))
        xu = (*xu[:4], wrap_angle(xu[4]), *xu[5:])
    return tuple(float(v) for v in xu), P, tuple(float(v) for v in y), nis


def cvb_update_velocity(x: tuple, P: np.ndarray, z: tuple, var: float) -> tuple:
    """The pad's velocity observed (the robot's odometry), each axis with variance ``var``."""
    y = np.array([z[0] - x[2], z[1] - x[3]])
    xu, P, nis = _linear_update(x, P, _V, y, np.diag([var, var]))
    return tuple(float(v) for v in xu), P, tuple(float(v) for v in y), nis
