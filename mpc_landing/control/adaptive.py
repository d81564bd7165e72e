"""Heuristic adaptive PID: gain adaptation by the damping indicator, thesis Alg. 1.

After Klán et al. (1990), the thesis's source [5].  The algorithm runs at its own, adapted
period ``T0(l)`` (a whole number of base samples; the command is held in between):

    w1(l) = w1(l-1) + 0.5 [w(l) - w1(l-1)]                      set-point filter
    e = w1 - y,  De = e(l) - e(l-1),  D2e = e(l) - 2e(l-1) + e(l-2)
    if |e(l)| > 0.01 |w|:
        h(l)  = h(l-1) + c1 h(l-1) sign(|D2e| - h(l-1) |De|)     inverse global time constant
        g(l)  = g(l-1) + c2 h(l) g(l-1) [|sign(e(l-1) + e(l-3)) + sign(D2e)| - mu_ref]
        T0(l) = T0(l-1) + 0.03 T0(l-1) sign(b |De| - |D2e|)        adaptation period
    u(l) = u(l-1) + g(l) [e + c De + c D2e]

The noise variant, eq. (18), replaces ``sign(D2e)`` in the gain adaptation by
``sign(e(l) - 2e(l-2) + e(l-4))``.  mu (eq. 17) ranges over [0, 2]: 0 at the stability
boundary, 2 aperiodic; mu_ref ~ 0.7 sets the shape of the response.

Finding (tests/test_adaptive.py, REPORT.md): eq. (18) as printed is blind to an oscillation of
period four algorithm steps.  For ``e = 1, 0, -1, 0, 1`` Alg. 1's indicator is
``|0 + 0| = 0`` (gain decreases) but (18) gives ``|0 + sign(4)| = 1 > mu_ref`` (gain
increases), so on the plant (32) with the thesis's settings the noise variant winds its gain up
without bound.  We implement (18) as printed and report this rather than alter it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .base import check_limits, clip


@dataclass(frozen=True)
class AdaptivePIDSettings:
    """Constants of Alg. 1 (defaults: the thesis's Figs. 11-12 initial settings)."""

    c: float = 2.0  # weight of the differences in the control law, > 0
    c1: float = 0.1  # adaptation rate of h, (0, 1)
    c2: float = 0.05  # adaptation rate of g, (0, 1); 0.03 < c2 < 0.1 with noise
    b: float = 1.0  # period adaptation constant, > 0
    mu_ref: float = 0.7  # reference damping indicator, (0, 2)
    h0: float = 10.0  # initial inverse global time constant, > 0
    g0: float = 1.0  # initial gain, > 0
    T0_steps: float = 30.0  # initial algorithm period in base samples, >= 1
    T0_max_steps: float = 1000.0  # upper bound on the adapted period, base samples
    noise_variant: bool = False  # use eq. (18) in the gain adaptation
    u_min: float = -math.inf
    u_max: float = math.inf
    action: int = 1  # +1 direct, -1 reverse acting

    def __post_init__(self):
        for name in ("c", "b", "h0", "g0"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("c1", "c2"):
            if not 0 < getattr(self, name) < 1:
                raise ValueError(f"{name} must be in (0, 1), got {getattr(self, name)}")
        if not 0 < self.mu_ref < 2:
            raise ValueError(f"mu_ref must be in (0, 2), got {self.mu_ref}")
        if not 1 <= self.T0_steps <= self.T0_max_steps:
            raise ValueError("T0_steps must be in [1, T0_max_steps]")
        if self.action not in (1, -1):
            raise ValueError("action must be +1 or -1")
        check_limits(self.u_min, self.u_max)


@dataclass(frozen=True)
class AdaptivePIDDiagnostics:
    ran: bool  # the algorithm ran at this base sample
    adapted: bool  # h, g, T0 were adapted (|e| above 1 % of the set-point)
    error: float
    h: float
    g: float
    T0_steps: float
    u: float


class AdaptivePID:
    """Alg. 1 behind the common controller protocol (one call per base sample)."""

    def __init__(self, settings: AdaptivePIDSettings = AdaptivePIDSettings()):
        self.settings = settings
        self.reset(0.0, np.zeros(1), 0.0)

    def reset(self, t: float, measurement, command: float = 0.0) -> None:
        s = self.settings
        self.h, self.g, self.T0 = s.h0, s.g0, s.T0_steps
        self.u = float(command)
        self.w1 = None
        self.e_hist = None  # e(l-1) .. e(l-4)
        self.countdown = 0
        self._diag = AdaptivePIDDiagnostics(False, False, 0.0, self.h, self.g, self.T0, self.u)

    @property
    def diagnostics(self) -> AdaptivePIDDiagnostics:
        return self._diag

    def step(self, t: float, measurement, reference: float) -> float:
        s = self.settings
        if self.countdown > 0:
            self.countdown -= 1
            d = self._diag
            self._diag = AdaptivePIDDiagnostics(False, False, d.error, d.h, d.g, d.T0_steps,
                                                self.u)
            return self.u
        y = s.action * float(np.ravel(measurement)[-1])
        w = s.action * float(reference)
        if self.w1 is None:  # take over: filter starts at the output, no differences
            self.w1 = y
        self.w1 += 0.5 * (w - self.w1)
        e = self.w1 - y
        if self.e_hist is None:
            self.e_hist = [e] * 4
        e1, e2, e3, e4 = self.e_hist
        de = e - e1
        d2e = e - 2.0 * e1 + e2
        adapted = abs(e) > 0.01 * abs(w)
        if adapted:
            self.h += s.c1 * self.h * float(np.sign(abs(d2e) - self.h * abs(de)))
            curv = (e - 2.0 * e2 + e4) if s.noise_variant else d2e
            mu = abs(float(np.sign(e1 + e3)) + float(np.sign(curv)))
            self.g += s.c2 * self.h * self.g * (mu - s.mu_ref)
            self.T0 += 0.03 * self.T0 * float(np.sign(s.b * abs(de) - abs(d2e)))
            self.T0 = min(max(self.T0, 1.0), s.T0_max_steps)
        u = self.u + self.g * (e + s.c * de + s.c * d2e)
        if not (math.isfinite(u) and math.isfinite(self.g) and math.isfinite(self.T0)):
            raise FloatingPointError(f"Alg. 1 diverged at t = {t:g} s (g = {self.g:g}); "
                                     "set command limits or gentler constants")
        self.u = clip(u, s.u_min, s.u_max)
        self.e_hist = [e, e1, e2, e3]
        self.countdown = max(1, int(round(self.T0))) - 1
        self._diag = AdaptivePIDDiagnostics(True, adapted, e, self.h, self.g, self.T0, self.u)
        return self.u
