"""Design routines as plain functions: LQ, pole placement, critical parameters, PID tuning.

* :func:`dlqr` -- infinite-horizon discrete LQ (eq. 26-31) by scipy's DARE, with
  python-control's ``dlqr`` (in the tests) and :func:`riccati_iteration` (the thesis's eq. 30
  iterated from P(N) = Q, eq. 31) as independent cross-checks.
* :func:`acker` -- single-input pole placement (Ackermann), which unlike scipy's
  ``place_poles`` also places repeated poles; :func:`pole_placement_baseline` -- the lab's
  existing position controller (Sect. 4.2) with K1 raised to 10.
* :func:`critical_parameters_alg3` -- Alg. 3 for a second-order ARX model, exactly as printed;
  :func:`critical_parameters` -- a numerically robust method for any order (frequency-domain
  crossing refined by root finding, verified by closed-loop eigenvalues).
* :func:`takahashi_gains` -- modified Ziegler-Nichols rules, eq. (25);
  :func:`ziegler_nichols_pid` -- the classic continuous rules.

Conventions: state feedback ``u = -K x``; ARX polynomials in z^-1, ``A = [1, a1, ..., an]``,
``B = [b0, b1, ..., bn]`` (b0 = 0 for a strictly proper plant), eq. (20).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize


# --- LQ ----------------------------------------------------------------------------------

def _check_lq(F, G, Q, R):
    F, G = np.atleast_2d(F).astype(float), np.atleast_2d(G).astype(float)
    Q, R = np.atleast_2d(Q).astype(float), np.atleast_2d(R).astype(float)
    n, m = G.shape
    if Q.shape != (n, n):
        raise ValueError(f"Q must be {n}x{n}, got {Q.shape}")
    if R.shape != (m, m):
        raise ValueError(f"R must be {m}x{m}, got {R.shape}")
    if np.min(np.linalg.eigvalsh(0.5 * (Q + Q.T))) < -1e-12:
        raise ValueError("Q must be positive semi-definite")
    if np.min(np.linalg.eigvalsh(0.5 * (R + R.T))) <= 0:
        raise ValueError("R must be positive definite")
    return F, G, Q, R


def dlqr(F, G, Q, R):
    """Discrete LQ gain from scipy's DARE: ``K = (R + G'PG)^-1 G'PF`` (eq. 29); returns
    ``(K, P, closed_loop_poles)``, the poles the eigenvalues of ``F - G K``."""
    F, G, Q, R = _check_lq(F, G, Q, R)
    P = scipy.linalg.solve_discrete_are(F, G, Q, R)
    K = np.linalg.solve(R + G.T @ P @ G, G.T @ P @ F)
    return K, P, np.linalg.eigvals(F - G @ K)


def riccati_iteration(F, G, Q, R, max_steps: int = 200_000, tol: float = 1e-12):
    """Thesis eq. (30)-(31): iterate the Riccati difference equation backwards from P(N) = Q
    until the gain converges (relative change < ``tol``).  Returns ``(K, P, steps)``."""
    F, G, Q, R = _check_lq(F, G, Q, R)
    P = Q.copy()
    K = np.zeros((G.shape[1], F.shape[0]))
    for k in range(1, max_steps + 1):
        K_new = np.linalg.solve(R + G.T @ P @ G, G.T @ P @ F)
        P = Q + F.T @ P @ F - F.T @ P @ G @ K_new
        if np.max(np.abs(K_new - K)) <= tol * max(1.0, np.max(np.abs(K_new))):
            return K_new, P, k
        K = K_new
    raise RuntimeError(f"Riccati iteration did not converge in {max_steps} steps")


# --- pole placement ----------------------------------------------------------------------

def acker(F, G, poles):
    """Single-input pole placement by Ackermann's formula; ``eig(F - G K) = poles``.

    ``K = e_n^T  Ctrb^-1  phi(F)`` with ``phi`` the desired characteristic polynomial.
    """
    F = np.atleast_2d(F).astype(float)
    G = np.reshape(np.asarray(G, dtype=float), (F.shape[0], -1))
    n = F.shape[0]
    if G.shape[1] != 1:
        raise ValueError("acker needs a single input")
    if len(poles) != n:
        raise ValueError(f"need {n} poles, got {len(poles)}")
    ctrb = np.hstack([np.linalg.matrix_power(F, i) @ G for i in range(n)])
    if np.linalg.matrix_rank(ctrb) < n:
        raise ValueError("system is not controllable")
    coeffs = np.real(np.poly(poles))
    phi = sum(c * np.linalg.matrix_power(F, n - i) for i, c in enumerate(coeffs))
    e_n = np.zeros((1, n))
    e_n[0, -1] = 1.0
    return e_n @ np.linalg.solve(ctrb, phi)


def pole_placement_baseline(F, G, K1: float = 10.0):
    """The lab's existing position controller (Sect. 4.2, Fig. 16) with K1 raised to 10.

    Structure: full state feedback ``u = -K x`` on ``[tilt, velocity, position]`` with the
    position gain K1, velocity gain K2 and tilt gain K3, designed by pole placement.  The thesis
    does not print the poles.  With K1 fixed, two gains remain; we place a *triple real pole*
    ``p``, the fastest non-oscillatory placement compatible with K1 (Figs. 17-19 show an
    aperiodic response whose action peaks at the initial -K1 * step).  ``p`` is found so that
    Ackermann's gain has position gain K1 (with the sign that stabilises the loop).

    Returns ``(K, p)``.
    """
    F = np.atleast_2d(F).astype(float)
    sign = math.copysign(1.0, F[1, 0] * np.ravel(G)[0])

    def residual(p):
        return acker(F, G, [p, p, p])[0, -1] - sign * K1

    p = scipy.optimize.brentq(residual, 0.5, 1.0 - 1e-9, xtol=1e-15)
    return acker(F, G, [p, p, p]), p


# --- critical parameters -----------------------------------------------------------------

@dataclass(frozen=True)
class CriticalParameters:
    """Critical (ultimate) proportional gain and period of oscillation."""

    K_PK: float  # critical gain, in the plant's input/output units
    T_K: float  # s, critical period
    omega: float  # rad/sample, frequency at which the closed loop reaches the unit circle


def critical_parameters_alg3(a1: float, a2: float, b1: float, b2: float,
                             T0: float) -> CriticalParameters:
    """Thesis Alg. 3 (after Bobál et al. 1999) for ``(1 + a1 z^-1 + a2 z^-2) y = (b1 z^-1 +
    b2 z^-2) u``, as printed."""
    KP1 = (1.0 - a2) / b2
    KP2 = (a1 - a2 - 1.0) / (b2 - b1)
    b = b1 * KP1 + a1
    c = b2 * KP1 + a2
    d = b * b - 4.0 * c
    if d > 0:  # the real-root branch: the loop reaches the unit circle at z = -1
        return CriticalParameters(KP2, 2.0 * T0, math.pi)
    alpha = min(1.0, max(-1.0, -b / 2.0))  # |b| <= 2 sqrt(c) = 2 up to rounding
    omega_k = math.acos(alpha) / T0
    return CriticalParameters(KP1, 2.0 * math.pi / omega_k, omega_k * T0)


def _poly_pad(A, B):
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    n = max(len(A), len(B))
    return np.pad(A, (0, n - len(A))), np.pad(B, (0, n - len(B)))


def spectral_radius(A, B, K: float) -> float:
    """Largest closed-loop pole modulus of ``A(z^-1) + K B(z^-1) = 0`` (P control)."""
    A, B = _poly_pad(A, B)
    return float(np.max(np.abs(np.roots(A + K * B))))


def critical_parameters(A, B, T0: float, grid: int = 20_000) -> CriticalParameters:
    """Critical gain and period of a discrete SISO plant ``B/A`` of any order.

    A closed-loop pole ``e^{jw}`` of ``A + K B = 0`` requires ``G(e^{jw}) = -1/K`` real and
    negative.  We sweep w in (0, pi], refine each sign change of Im G by Brent's method, add
    w = pi, and keep the smallest positive candidate at which the closed loop is stable just
    below and unstable just above (checked by the roots of ``A + K B``).  Working on the
    frequency response avoids the root-coefficient formulas that fail numerically for slow
    third-order plants (the thesis's finding, Sect. 4.2).
    """
    A, B = _poly_pad(A, B)
    if not T0 > 0:
        raise ValueError("T0 must be > 0 s")

    b_rev, a_rev = B[::-1], A[::-1]

    def G(w):
        zinv = np.exp(-1j * w)
        return np.polyval(b_rev, zinv) / np.polyval(a_rev, zinv)

    def G1(w):  # one frequency: np.polyval's Horner steps on 0-d arrays (bit for bit the
        zinv = np.asarray(np.exp(-1j * w))  # same numbers), without its per-call set-up
        num = den = np.zeros_like(zinv)
        for b, a in zip(b_rev, a_rev):
            num = num * zinv + b
            den = den * zinv + a
        return num / den

    def radius(K):
        return float(np.max(np.abs(np.roots(A + K * B))))

    w = np.concatenate([np.geomspace(1e-7, 1e-2, grid // 4), np.linspace(1e-2, math.pi, grid)])
    g = G(w)
    im = np.imag(g)
    candidates = []
    for i in np.nonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0)[0]:
        wc = scipy.optimize.brentq(lambda x: np.imag(G1(x)), w[i], w[i + 1], xtol=1e-14)
        candidates.append(wc)
    candidates.append(math.pi)
    found = []
    for wc in candidates:
        gc = G1(wc)
        if not np.isfinite(gc) or np.real(gc) >= 0:
            continue
        K = -1.0 / np.real(gc)
        if radius(K * (1 - 1e-6)) < 1.0 <= radius(K * (1 + 1e-6)):
            found.append((K, wc))
    if not found:
        raise ValueError("no positive critical gain: the loop is not stable for small positive "
                         "gains, or never becomes unstable (check the plant's sign)")
    K, wc = min(found)
    return CriticalParameters(float(K), float(2.0 * math.pi * T0 / wc), float(wc))


# --- PID tuning rules --------------------------------------------------------------------

@dataclass(frozen=True)
class PIDParameters:
    """PID parameters of eq. (5): gain, integral and derivative time constants."""

    K_P: float  # gain, output units per error unit
    T_I: float  # s
    T_D: float  # s


def takahashi_gains(K_PK: float, T_K: float, T0: float) -> PIDParameters:
    """Modified Ziegler-Nichols rules for the Takahashi PID, eq. (25)."""
    if not (K_PK > 0 and T_K > 0 and T0 > 0):
        raise ValueError("takahashi_gains needs K_PK > 0, T_K > 0, T0 > 0")
    K_P = 0.6 * K_PK * (1.0 - T0 / T_K)
    T_I = K_P * T_K / (1.2 * K_PK)
    T_D = 3.0 * K_PK * T_K / (40.0 * K_P)
    return PIDParameters(K_P, T_I, T_D)


def ziegler_nichols_pid(K_PK: float, T_K: float) -> PIDParameters:
    """Classic (continuous) Ziegler-Nichols ultimate-gain rules: 0.6 K_PK, T_K/2, T_K/8."""
    return PIDParameters(0.6 * K_PK, 0.5 * T_K, 0.125 * T_K)


# --- transport delay ---------------------------------------------------------------------

def delayed_closed_loop(A_c, B_c, Ts: float, K, delay: float) -> np.ndarray:
    """Closed-loop matrix of ``u(k) = -K x(k)`` with a command delay of ``delay`` seconds.

    Exact for any delay ``tau = d Ts + delta`` (0 <= delta < Ts) with a zero-order hold: over
    one sample the plant sees ``u(k-d-1)`` for ``delta`` and ``u(k-d)`` for ``Ts - delta``, so
    ``x(k+1) = F x + G1 u(k-d) + G2 u(k-d-1)``.  ``(A_c, B_c)`` is the continuous-time plant.
    State: ``[x(k), u(k-1), ..., u(k-d-1)]``.
    """
    A_c = np.atleast_2d(A_c)
    B_c = np.reshape(B_c, (A_c.shape[0], 1))
    K = np.atleast_2d(K)
    n = A_c.shape[0]
    d = int(math.floor(delay / Ts + 1e-12))
    delta = delay - d * Ts

    def zoh(tau):
        aug = np.zeros((n + 1, n + 1))
        aug[:n, :n], aug[:n, n:] = A_c, B_c
        E = scipy.linalg.expm(aug * tau)
        return E[:n, :n], E[:n, n:]

    F, _ = zoh(Ts)
    Phi_rest, G1 = zoh(Ts - delta)
    _, Gd = zoh(delta)
    G2 = Phi_rest @ Gd
    m = d + 1  # stored past commands u(k-1) .. u(k-d-1)
    M = np.zeros((n + m, n + m))
    M[:n, :n] = F
    # u(k-d): the current command if d == 0, else the stored u(k-d) (index n + d - 1).
    if d == 0:
        M[:n, :n] -= G1 @ K
    else:
        M[:n, n + d - 1:n + d] += G1
    M[:n, n + m - 1:n + m] += G2  # u(k-d-1)
    M[n, :n] = -K[0]  # u(k) becomes u(k-1) of the next step
    for i in range(1, m):
        M[n + i, n + i - 1] = 1.0
    return M


def delay_margin(A_c, B_c, Ts: float, K, max_delay: float = 5.0,
                 resolution: float = 1e-4) -> float:
    """Smallest command delay (s) at which ``u = -K x`` loses stability (spectral radius 1).

    Scans in steps of Ts/8, then bisects to ``resolution``.  Returns ``inf`` if still stable at
    ``max_delay``.
    """
    def rho(tau):
        return float(np.max(np.abs(np.linalg.eigvals(delayed_closed_loop(A_c, B_c, Ts, K, tau)))))

    if rho(0.0) >= 1.0:
        return 0.0
    step = Ts / 8
    lo = 0.0
    while lo < max_delay:
        hi = lo + step
        if rho(hi) >= 1.0:
            while hi - lo > resolution:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if rho(mid) < 1.0 else (lo, mid)
            return 0.5 * (lo + hi)
        lo = hi
    return math.inf
