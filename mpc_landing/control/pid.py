"""Discrete PID controllers in the thesis's forms (Sect. 3.1.3).

One :class:`PID` class, four control laws selected by :attr:`PIDSettings.form`:

``positional``   eq. (13): ``u = K_P {e + T0/T_I sum_{i<=k} e(i) + T_D/T0 [e(k) - e(k-1)]}``
                 (forward-rectangle integral, eq. 11); transfer function eq. (14).
``incremental``  eq. (15): ``u(k) = K_P {e(k) - e(k-1) + T0/T_I e(k-1) + T_D/T0 [e(k) -
                 2e(k-1) + e(k-2)]} + u(k-1)``.  The stored u(k-1) is the *saturated* command,
                 which makes the velocity form wind-up free.
``component``    the component form ``u = u_P + u_I + u_D``; with ``N`` the derivative is the
                 filtered one of eq. (8) discretised step-invariantly as in eq. (16),
                 ``u_D(k) = beta u_D(k-1) + K_P N [e(k) - e(k-1)]``, ``beta = exp(-T0 N / T_D)``;
                 anti-windup by back-calculation with tracking constant ``T_t`` (Fig. 8),
                 default ``T_t = sqrt(T_I T_D)``.
``takahashi``    eq. (24): P and D act on the output only, ``u(k) = K_P {-y(k) + y(k-1) +
                 T0/T_I [w(k) - y(k)] + T_D/T0 [2y(k-1) - y(k) - y(k-2)]} + u(k-1)``.

``action = -1`` makes the controller reverse acting (for plants with a negative gain, such as
the drone's pitch -> position in navdata units): the error becomes ``-(w - y)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .base import check_limits, clip

FORMS = ("positional", "incremental", "component", "takahashi")


@dataclass(frozen=True)
class PIDSettings:
    """PID parameters (eq. 5) and discrete-time options."""

    K_P: float  # gain, command units per output unit, > 0
    T_I: float  # s, integral time, > 0 (math.inf: no integral action)
    T_D: float  # s, derivative time, >= 0
    T0: float  # s, sample period, > 0
    form: str = "incremental"  # one of FORMS
    N: float | None = None  # derivative filter coefficient, 3..20 (component form only)
    T_t: float | None = None  # s, anti-windup tracking constant (component form only)
    u_min: float = -math.inf  # command lower limit
    u_max: float = math.inf  # command upper limit
    action: int = 1  # +1 direct acting, -1 reverse acting

    def __post_init__(self):
        if self.form not in FORMS:
            raise ValueError(f"form must be one of {FORMS}, got {self.form!r}")
        if not self.K_P > 0:
            raise ValueError(f"K_P must be > 0, got {self.K_P}")
        if not self.T_I > 0:
            raise ValueError(f"T_I must be > 0 s, got {self.T_I}")
        if not self.T_D >= 0:
            raise ValueError(f"T_D must be >= 0 s, got {self.T_D}")
        if not self.T0 > 0:
            raise ValueError(f"T0 must be > 0 s, got {self.T0}")
        if self.N is not None:
            if self.form != "component":
                raise ValueError("N (derivative filter) is used by the component form only")
            if not 3 <= self.N <= 20:
                raise ValueError(f"N must be in [3, 20] (Sect. 3.1.2), got {self.N}")
        if self.T_t is not None and not self.T_t > 0:
            raise ValueError(f"T_t must be > 0 s, got {self.T_t}")
        if self.action not in (1, -1):
            raise ValueError(f"action must be +1 or -1, got {self.action}")
        check_limits(self.u_min, self.u_max)

    @property
    def tracking_constant(self) -> float:
        """T_t (s): given, or sqrt(T_I T_D) (Sect. 3.1.2), or T_I without derivative action."""
        if self.T_t is not None:
            return self.T_t
        if self.T_D > 0 and math.isfinite(self.T_I):
            return math.sqrt(self.T_I * self.T_D)
        return self.T_I


@dataclass(frozen=True)
class PIDDiagnostics:
    error: float  # reference - output (times action)
    u_unsaturated: float
    u: float  # command after saturation
    u_I: float  # integral component (positional/component forms), else nan


class PID:
    """Discrete PID in one of the thesis's forms; see the module docstring."""

    def __init__(self, settings: PIDSettings):
        self.settings = settings
        self.reset(0.0, np.zeros(1), 0.0)

    # state: e1, e2 = e(k-1), e(k-2); y1, y2 = y(k-1), y(k-2); u1 = u(k-1) (saturated);
    # u1_raw = unsaturated u(k-1); s_i = integral component; u_d = derivative component.
    def reset(self, t: float, measurement, command: float = 0.0) -> None:
        y = float(np.ravel(measurement)[-1])
        self._fresh = True
        self.e1 = self.e2 = 0.0
        self.y1 = self.y2 = y
        self.u1 = self.u1_raw = float(command)
        self.u_I = 0.0
        self.u_D = 0.0
        self._diag = PIDDiagnostics(0.0, float(command), float(command), 0.0)

    @property
    def diagnostics(self) -> PIDDiagnostics:
        return self._diag

    def set_parameters(self, K_P: float, T_I: float, T_D: float) -> None:
        """Change the gains on line (used by the self-tuning regulator); state is kept."""
        self.settings = replace(self.settings, K_P=K_P, T_I=T_I, T_D=T_D)

    def step(self, t: float, measurement, reference: float) -> float:
        s = self.settings
        y = float(np.ravel(measurement)[-1])
        e = s.action * (reference - y)
        if self._fresh:  # bumpless take-over: no difference terms, integral carries u
            self._fresh = False
            self.e1 = self.e2 = e
            self.y1 = self.y2 = s.action * y
            self.u_I = self.u1 - s.K_P * e
        law = getattr(self, "_" + s.form)
        u_raw = law(e, s.action * y, s.action * reference)
        u = clip(u_raw, s.u_min, s.u_max)
        self.e2, self.e1 = self.e1, e
        self.y2, self.y1 = self.y1, s.action * y
        self.u1, self.u1_raw = u, u_raw
        self._diag = PIDDiagnostics(e, u_raw, u, self.u_I if s.form in ("positional",
                                                                        "component") else
                                    math.nan)
        return u

    def _ki(self) -> float:
        s = self.settings
        return 0.0 if math.isinf(s.T_I) else s.K_P * s.T0 / s.T_I

    def _positional(self, e, y, w):
        s = self.settings
        self.u_I += self._ki() * e
        return s.K_P * e + self.u_I + s.K_P * s.T_D / s.T0 * (e - self.e1)

    def _incremental(self, e, y, w):
        s = self.settings
        return (s.K_P * (e - self.e1) + self._ki() * self.e1
                + s.K_P * s.T_D / s.T0 * (e - 2.0 * self.e1 + self.e2) + self.u1)

    def _component(self, e, y, w):
        s = self.settings
        # Back-calculation (Fig. 8): bleed the integral by the last saturation excess.
        self.u_I += self._ki() * e + s.T0 / s.tracking_constant * (self.u1 - self.u1_raw)
        if s.N is None:
            self.u_D = s.K_P * s.T_D / s.T0 * (e - self.e1)
        elif s.T_D > 0:
            beta = math.exp(-s.T0 * s.N / s.T_D)
            self.u_D = beta * self.u_D + s.K_P * s.N * (e - self.e1)
        else:
            self.u_D = 0.0
        return s.K_P * e + self.u_I + self.u_D

    def _takahashi(self, e, y, w):
        s = self.settings
        return (s.K_P * (-y + self.y1 + s.T0 / s.T_I * (w - y)
                         + s.T_D / s.T0 * (2.0 * self.y1 - y - self.y2)) + self.u1)
