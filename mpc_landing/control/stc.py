"""Self-tuning regulator: RLS identification + critical parameters + Takahashi PID.

Each sample (thesis Sect. 3.2.6, Fig. 13):

1. Alg. 2 (:class:`identification.rls.RLS`) updates an ARX model of order ``na = nb``;
2. the critical gain and period of the estimate are computed -- Alg. 3 for second order
   (``method="alg3"``), or the robust frequency-domain method for any order
   (``method="robust"``, :func:`~mpc_landing.control.tuning.critical_parameters`);
3. eq. (25) gives K_P, T_I, T_D and the Takahashi PID, eq. (24), computes the command.

Step 2 is the costly one (a frequency sweep of the estimate); it is redone only when the
estimate has moved by more than ``retune_tol`` (relative, largest component) since the gains
were last computed: between such moves the critical parameters are those of the same model.

If step 2 fails (an estimate with no critical gain, early in the run), the previous gains are
kept and the diagnostics say so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from identification.arx import regressor
from identification.rls import RLS

from .pid import PID, PIDSettings
from .tuning import critical_parameters, critical_parameters_alg3, takahashi_gains


@dataclass(frozen=True)
class STCSettings:
    """Settings of the self-tuning regulator."""

    T0: float  # s, sample period, > 0
    theta0: tuple[float, ...]  # initial ARX estimate [a1..an, b1..bn]
    lam: float = 0.998  # forgetting factor, thesis range 0.995-0.999
    P0: float = 1e3  # initial RLS covariance scale, > 0
    method: str = "robust"  # "alg3" (second order only) or "robust"
    initial_gains: tuple[float, float, float] | None = None  # K_P, T_I (s), T_D (s)
    u_min: float = -math.inf
    u_max: float = math.inf
    action: int = 1  # +1 direct, -1 reverse acting (negative plant gain)
    retune_tol: float = 1e-4  # recompute the critical parameters when theta moved this much
    # (relative, largest component) since the last computation; 0: every sample

    def __post_init__(self):
        if len(self.theta0) % 2 or not self.theta0:
            raise ValueError("theta0 must hold na a-parameters and na b-parameters")
        if self.method not in ("alg3", "robust"):
            raise ValueError(f"method must be 'alg3' or 'robust', got {self.method!r}")
        if self.method == "alg3" and len(self.theta0) != 4:
            raise ValueError("method 'alg3' needs a second-order model (4 parameters)")
        if not self.T0 > 0:
            raise ValueError("T0 must be > 0 s")
        if not 0 <= self.retune_tol < 1:
            raise ValueError(f"retune_tol must be in [0, 1), got {self.retune_tol!r}")

    @property
    def order(self) -> int:
        return len(self.theta0) // 2


@dataclass(frozen=True)
class STCDiagnostics:
    theta: np.ndarray  # current ARX estimate
    prediction_error: float
    K_PK: float
    T_K: float  # s
    K_P: float
    T_I: float  # s
    T_D: float  # s
    tuned: bool  # the PID runs on gains of the estimate (its critical parameters were found)
    u: float
    retuned: bool = False  # the critical parameters were recomputed at this sample


class SelfTuningRegulator:
    """Indirect STC behind the common controller protocol."""

    def __init__(self, settings: STCSettings):
        self.settings = settings
        self.reset(0.0, np.zeros(1), 0.0)

    def reset(self, t: float, measurement, command: float = 0.0) -> None:
        s = self.settings
        n = s.order
        self.rls = RLS(2 * n, s.lam, s.theta0, s.P0)
        self.y_hist: list[float] = []
        self.u_hist: list[float] = []
        gains = s.initial_gains or self._gains(np.asarray(s.theta0))
        if gains is None:
            raise ValueError("no critical parameters for theta0; give initial_gains")
        self.crit = (math.nan, math.nan)
        K_P, T_I, T_D = gains
        self.pid = PID(PIDSettings(K_P, T_I, T_D, s.T0, form="takahashi", u_min=s.u_min,
                                   u_max=s.u_max, action=s.action))
        self.pid.reset(t, measurement, command)
        self._diag = None
        self._tuned_theta: np.ndarray | None = None  # the estimate the gains were computed on
        self._tuned_gains = None

    def _gains(self, theta):
        s = self.settings
        n = s.order
        A = np.concatenate([[1.0], theta[:n]])
        B = s.action * np.concatenate([[0.0], theta[n:]])
        try:
            if s.method == "alg3":
                cp = critical_parameters_alg3(A[1], A[2], B[1], B[2], s.T0)
            else:
                cp = critical_parameters(A, B, s.T0, grid=2000)
            if not (cp.K_PK > 0 and cp.T_K > s.T0):
                return None
            self.crit = (cp.K_PK, cp.T_K)
            g = takahashi_gains(cp.K_PK, cp.T_K, s.T0)
        except (ValueError, ZeroDivisionError, RuntimeError):
            return None
        return g.K_P, g.T_I, g.T_D

    @property
    def diagnostics(self) -> STCDiagnostics | None:
        return self._diag

    def step(self, t: float, measurement, reference: float) -> float:
        s = self.settings
        n = s.order
        y = float(np.ravel(measurement)[-1])
        err = math.nan
        if len(self.y_hist) >= n:
            k = len(self.y_hist)
            ys = self.y_hist + [y]
            phi = regressor(ys, self.u_hist + [0.0], k, n, n)
            err = self.rls.update(phi, y)
        self.y_hist.append(y)
        theta = self.rls.theta
        last = self._tuned_theta
        retuned = last is None or np.max(np.abs(theta - last)) > s.retune_tol * max(
            float(np.max(np.abs(last))), 1e-12)
        if retuned:
            self._tuned_theta = theta.copy()
            self._tuned_gains = gains = self._gains(theta)
        else:
            gains = self._tuned_gains
        if gains is not None:
            self.pid.set_parameters(*gains)
        u = self.pid.step(t, measurement, reference)
        self.u_hist.append(u)
        keep = 2 * n + 2
        if len(self.y_hist) > keep:  # keep the history short
            self.y_hist = self.y_hist[-keep:]
            self.u_hist = self.u_hist[-keep:]
        ps = self.pid.settings
        self._diag = STCDiagnostics(self.rls.theta.copy(), err, self.crit[0], self.crit[1],
                                    ps.K_P, ps.T_I, ps.T_D, gains is not None, u,
                                    bool(retuned))
        return u
