"""State feedback on ``[tilt, velocity, position]``: the LQ regulator and the lab's baseline.

Both the LQ regulator (eq. 26-31) and the existing pole-placement position controller
(Sect. 4.2, Fig. 16) are the law ``u = -K (x - x_ref)`` with ``x_ref = [0, 0, r]``; they differ
only in how K is designed (:mod:`mpc_landing.control.tuning`).  In the thesis's words K1 is the
position gain, K2 the velocity gain and K3 the pitch gain; with ``u = -K x`` in navdata units
``K = [K3, -K2, -K1]`` (the drone's pitch -> velocity gain is negative there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from operator import mul

import numpy as np

from ..model import THESIS_P, THESIS_TS, AxisModel, si_gain_from_navdata, thesis_axis_model
from .base import check_limits, clip
from .tuning import dlqr, pole_placement_baseline


@dataclass(frozen=True)
class StateFeedbackDiagnostics:
    error: np.ndarray  # x - x_ref, (n,)
    u_unsaturated: float
    u: float


class StateFeedback:
    """``u = -K (x - x_ref)``, ``x_ref = r`` on the output state (last element), saturated.

    Parameters
    ----------
    K : (1, n) array
        Gain in the units of the measurement.
    u_min, u_max : float
        Command limits (command units).
    """

    def __init__(self, K, u_min: float = -math.inf, u_max: float = math.inf):
        K = np.atleast_2d(np.asarray(K, dtype=float))
        if K.shape[0] != 1:
            raise ValueError(f"K must be a single row, got shape {K.shape}")
        check_limits(u_min, u_max)
        self.K = K
        self._k = tuple(float(v) for v in K[0])
        self.u_min, self.u_max = u_min, u_max
        self._last: tuple = ((0.0,) * K.shape[1], 0.0, 0.0, 0.0)  # x, r, u_raw, u

    def reset(self, t: float, measurement, command: float = 0.0) -> None:
        """Static law: nothing to initialise (the command is a function of the state)."""

    @property
    def diagnostics(self) -> StateFeedbackDiagnostics:
        x, r, u_raw, u = self._last
        err = np.array(x, dtype=float)
        err[-1] -= r
        return StateFeedbackDiagnostics(err, u_raw, u)

    def step(self, t: float, measurement, reference: float) -> float:
        k = self._k
        x = measurement if type(measurement) is tuple else tuple(map(float, measurement))
        if len(x) != len(k):
            raise ValueError(f"measurement has {len(x)} elements, K {len(k)}")
        u_raw = k[-1] * reference - sum(map(mul, k, x))
        u = clip(u_raw, self.u_min, self.u_max)
        self._last = (x, reference, u_raw, u)
        return u


@dataclass(frozen=True)
class ThesisGains:
    """K1 (position), K2 (velocity), K3 (pitch) in navdata units, as the thesis prints them."""

    K1: float  # millideg per mm
    K2: float  # millideg per mm/s
    K3: float  # millideg per millideg

    @classmethod
    def from_K(cls, K) -> "ThesisGains":
        k = np.ravel(K)
        return cls(K1=float(-k[2]), K2=float(-k[1]), K3=float(k[0]))

    def as_K(self, axis: str = "x") -> np.ndarray:
        """``K`` of ``u = -K x`` for the navdata model of ``axis``: the pitch model (x) has a
        negative tilt -> velocity gain, the roll model (y, to the right) a positive one."""
        if axis == "x":
            return np.array([[self.K3, -self.K2, -self.K1]])
        if axis == "y":
            return np.array([[self.K3, self.K2, self.K1]])
        raise ValueError(f"axis must be 'x' or 'y', got {axis!r}")


def thesis_lq_gains(q=(100.0, 100.0, 100.0), r: float = 1.0,
                    model: AxisModel | None = None) -> ThesisGains:
    """LQ gains on the thesis model in navdata units, ``Q = diag(q)``, ``R = r``."""
    model = model or thesis_axis_model()
    K, _, _ = dlqr(model.F, model.G, np.diag(np.asarray(q, dtype=float)), [[r]])
    return ThesisGains.from_K(K)


def thesis_baseline_gains(K1: float = 10.0, model: AxisModel | None = None) -> ThesisGains:
    """The existing pole-placement controller, K1 = 10 (see tuning.pole_placement_baseline)."""
    model = model or thesis_axis_model()
    K, _ = pole_placement_baseline(model.F, model.G, K1)
    return ThesisGains.from_K(K)


STATE_FEEDBACK = ("pole", "lqr", "lqr-k3")


@lru_cache(maxsize=None)
def thesis_design(name: str, p: tuple = THESIS_P, Ts: float = THESIS_TS) -> ThesisGains:
    """The compared state-feedback designs on the thesis model (or the axis model ``p0..p3``
    at ``Ts`` of another vehicle, :class:`~mpc_landing.model.VehicleModel`), by name:
    ``"lqr"`` (Q = diag(100, 100, 100), R = 1), ``"lqr-k3"`` (its K1, K2 with K3 = 1) and
    ``"pole"`` (the lab's baseline, K1 = 10).  A Riccati equation or a root search: designed
    once per process and model."""
    model = thesis_axis_model(p, Ts)
    if name == "pole":
        return thesis_baseline_gains(10.0, model)
    if name not in STATE_FEEDBACK:
        raise ValueError(f"state feedback: unknown design {name!r} ({', '.join(STATE_FEEDBACK)})")
    lq = thesis_lq_gains((100, 100, 100), 1.0, model)
    return lq if name == "lqr" else ThesisGains(lq.K1, lq.K2, 1.0)


def si_controller(gains: ThesisGains, axis: str = "x", tilt_max: float = math.inf
                  ) -> StateFeedback:
    """The navdata-unit design as an SI controller for the REP-103 ``axis`` ('x' or 'y')."""
    return StateFeedback(si_gain_from_navdata(gains.as_K(axis), axis), -tilt_max, tilt_max)


class IntegralStateFeedback:
    """LQ with integral action (not in the thesis: the fair classical baseline in wind).

    ``u = -K [x - x_ref, z]`` with ``z(k+1) = z(k) + Ts (y(k) - r)`` the integral of the
    output error, ``K`` the DARE gain of the augmented model ``[[F, 0], [Ts C, 1]]``.  The
    integral stops while the command is saturated (conditional anti-windup).
    """

    def __init__(self, model: AxisModel, q: tuple[float, ...], r: float, q_int: float,
                 u_limit: float = math.inf):
        n = model.F.shape[0]
        Fa = np.zeros((n + 1, n + 1))
        Fa[:n, :n] = model.F
        Fa[n, :n] = model.Ts * np.asarray(model.C, dtype=float).ravel()
        Fa[n, n] = 1.0
        Ga = np.vstack([np.asarray(model.G, dtype=float).reshape(n, 1), [[0.0]]])
        K, _, _ = dlqr(Fa, Ga, np.diag([*q, q_int]), [[r]])
        self.K = K
        self._k = tuple(float(v) for v in K[0])
        self.Ts, self.u_limit = model.Ts, u_limit
        self.z = 0.0
        self._u = 0.0

    def reset(self, t: float, measurement, command: float = 0.0) -> None:
        self.z, self._u = 0.0, float(command)

    @property
    def diagnostics(self):
        return {"integral": self.z, "u": self._u}

    def step(self, t: float, measurement, reference: float) -> float:
        k = self._k
        x = tuple(measurement)
        e = x[-1] - reference
        u_raw = -(sum(ki * xi for ki, xi in zip(k[:-2], x[:-1])) + k[-2] * e + k[-1] * self.z)
        u = clip(u_raw, -self.u_limit, self.u_limit)
        if u == u_raw:  # integrate only while not saturated
            self.z += self.Ts * e
        self._u = u
        return u
