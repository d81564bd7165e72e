"""Fit of the horizontal axis model (p0..p3, Sect. 4.2) from a logged pitch step response.

The thesis's model (Krajník et al. 2011, Fig. 15) was identified by least squares from the
response to a step of the pitch command.  We do the same in two stages, in navdata units so
that the numbers compare with the thesis directly:

1. equation-error least squares on ``theta(k+1) = p1 theta(k) + p0 u(k)`` and
   ``v(k+1) = p3 v(k) + p2 theta(k)`` (fast, but biased when the regressors are noisy);
2. output-error refinement (scipy ``least_squares``): simulate the model from the commanded
   input alone and fit the measured pitch and velocity.  With white measurement noise this is
   the maximum-likelihood estimate, unbiased, with covariance ``(J'WJ)^-1`` at the optimum.

The fit quality is the NRMSE fit ``100 (1 - ||y - y_sim|| / ||y - mean(y)||)`` per output.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize


@dataclass(frozen=True)
class StepFit:
    p: np.ndarray  # (4,) p0, p1, p2, p3
    p_std: np.ndarray  # (4,) standard errors from the output-error Jacobian
    p_equation_error: np.ndarray  # (4,) stage-1 estimate
    fit_pitch: float  # %, NRMSE fit of the simulated pitch
    fit_velocity: float  # %, NRMSE fit of the simulated velocity
    pitch_sim: np.ndarray
    velocity_sim: np.ndarray


def simulate_axis(p, u, theta0: float = 0.0, v0: float = 0.0):
    """Pitch and velocity of the axis model for input ``u`` (navdata units)."""
    p0, p1, p2, p3 = p
    n = len(u)
    th, v = np.empty(n), np.empty(n)
    th[0], v[0] = theta0, v0
    for k in range(n - 1):
        th[k + 1] = p1 * th[k] + p0 * u[k]
        v[k + 1] = p3 * v[k] + p2 * th[k]
    return th, v


def nrmse_fit(y, y_sim) -> float:
    """NRMSE fit in percent (100 = perfect, 0 = no better than the mean)."""
    y, y_sim = np.asarray(y), np.asarray(y_sim)
    return float(100.0 * (1.0 - np.linalg.norm(y - y_sim) / np.linalg.norm(y - np.mean(y))))


def fit_axis_step(u, pitch, velocity, sigma_pitch: float = 1.0,
                  sigma_velocity: float = 1.0) -> StepFit:
    """Identify p0..p3 from samples of the command ``u``, measured ``pitch`` and ``velocity``.

    ``sigma_*`` are the measurement noise standard deviations (navdata units) used to weigh
    the two outputs; only their ratio matters for the estimate.
    """
    u, th, v = (np.asarray(a, dtype=float) for a in (u, pitch, velocity))
    if not (len(u) == len(th) == len(v)) or len(u) < 10:
        raise ValueError("u, pitch and velocity must have the same length (>= 10 samples)")
    (p1, p0), *_ = np.linalg.lstsq(np.column_stack([th[:-1], u[:-1]]), th[1:], rcond=None)
    (p3, p2), *_ = np.linalg.lstsq(np.column_stack([v[:-1], th[:-1]]), v[1:], rcond=None)
    p_ee = np.array([p0, p1, p2, p3])

    def residual(p):
        ts, vs = simulate_axis(p, u, th[0], v[0])
        return np.concatenate([(ts - th) / sigma_pitch, (vs - v) / sigma_velocity])

    sol = scipy.optimize.least_squares(residual, p_ee, x_scale="jac", xtol=1e-14, ftol=1e-14)
    J = sol.jac
    dof = max(1, len(sol.fun) - 4)
    s2 = float(sol.fun @ sol.fun) / dof
    cov = s2 * np.linalg.inv(J.T @ J)
    ts, vs = simulate_axis(sol.x, u, th[0], v[0])
    return StepFit(sol.x, np.sqrt(np.diag(cov)), p_ee, nrmse_fit(th, ts), nrmse_fit(v, vs),
                   ts, vs)
