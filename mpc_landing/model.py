"""Identified linear models of the AR.Drone (thesis Sect. 4.2-4.3) and the test plant (32).

Horizontal axis, thesis Sect. 4.3, state ``x = [tilt, velocity, position]``::

    x(k+1) = M x(k) + N u(k),   M = [[p1, 0, 0], [p2, p3, 0], [0, Ts, 1]],   N = [p0, 0, 0]^T

with p0 = 0.03, p1 = 0.97, p2 = -0.003, p3 = 0.99, Ts = 0.033 s (Krajník et al. 2011, identified
by least squares from a pitch step, Fig. 15).  In navdata units (millideg, mm/s, mm) as the
thesis prints it; :meth:`AxisModel.to_si` gives the same dynamics in SI/REP-103 (rad nose-down,
m/s, m): about 17.2 m/s of steady speed per radian of pitch.

The y axis is driven by roll by symmetry.  In navdata signs roll phi > 0 (right side down) moves
the drone to the right, so its navdata model has +|p2|; in REP-103 (y left) the coupling is
negative.

Vertical speed and yaw rate are first-order responses to their commands with the time
constants identified for the AR.Drone by Engel et al. (tum_ardrone, 2012: c7 = 1.4 1/s for the
vertical speed, c5 = 10 1/s for the yaw rate), unit static gain (the onboard loops track the
commanded vertical speed and yaw rate).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from .units import MDEG_PER_RAD, MM_PER_M

THESIS_TS: float = 0.033  # s, sample period of the thesis model
THESIS_P = (0.03, 0.97, -0.003, 0.99)  # p0, p1, p2, p3 (Sect. 4.2)
VZ_TIME_CONSTANT: float = 1.0 / 1.4  # s, vertical-speed response (Engel et al. c7)
YAW_RATE_TIME_CONSTANT: float = 1.0 / 10.0  # s, yaw-rate response (Engel et al. c5)

# Third-order test plant of the thesis simulations, eq. (32): G = B(z^-1)/A(z^-1).
PLANT32_A = (1.0, -2.277, 1.651, -0.3679)
PLANT32_B = (0.0, 0.0013, 0.0041, 0.0008)


def _frozen(a) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class AxisModel:
    """Discrete linear model ``x(k+1) = F x(k) + G u(k)``, ``y = C x + D u``.

    Parameters
    ----------
    F : (n, n) array
    G : (n, 1) array
    C : (1, n) array
    D : (1, 1) array
    Ts : float
        Sample period (s), > 0.
    units : str
        ``"navdata"`` (millideg, mm/s, mm; thesis) or ``"si"`` (rad, m/s, m; REP-103).
    """

    F: np.ndarray
    G: np.ndarray
    C: np.ndarray
    D: np.ndarray = field(default_factory=lambda: np.zeros((1, 1)))
    Ts: float = THESIS_TS
    units: str = "si"

    def __post_init__(self):
        F = _frozen(self.F)
        n = F.shape[0]
        if F.shape != (n, n):
            raise ValueError(f"F must be square, got shape {F.shape}")
        G = _frozen(np.reshape(self.G, (n, -1)))
        C = _frozen(np.reshape(self.C, (-1, n)))
        D = _frozen(np.reshape(self.D, (C.shape[0], G.shape[1])))
        if not self.Ts > 0:
            raise ValueError(f"Ts must be > 0 s, got {self.Ts}")
        if self.units not in ("navdata", "si"):
            raise ValueError(f"units must be 'navdata' or 'si', got {self.units!r}")
        for name, val in (("F", F), ("G", G), ("C", C), ("D", D)):
            object.__setattr__(self, name, val)

    @property
    def n(self) -> int:
        """State dimension."""
        return self.F.shape[0]

    def step(self, x, u):
        """One sample: ``F x + G u`` (shapes (n,) and scalar or (m,))."""
        return self.F @ np.asarray(x, dtype=float) + self.G @ np.atleast_1d(u)

    def continuous(self):
        """Continuous-time equivalent ``(A, B)`` under zero-order hold (matrix logarithm)."""
        n, m = self.G.shape
        aug = np.zeros((n + m, n + m))
        aug[:n, :n] = self.F
        aug[:n, n:] = self.G
        aug[n:, n:] = np.eye(m)
        L = np.real(scipy.linalg.logm(aug)) / self.Ts
        return L[:n, :n], L[:n, n:]

    def resample(self, dt: float) -> "AxisModel":
        """The same continuous dynamics sampled at ``dt`` (s) with zero-order hold."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        if abs(dt - self.Ts) < 1e-15:
            return self
        A, B = self.continuous()
        n, m = B.shape
        aug = np.zeros((n + m, n + m))
        aug[:n, :n] = A
        aug[:n, n:] = B
        E = scipy.linalg.expm(aug * dt)
        return AxisModel(E[:n, :n], E[:n, n:], self.C, self.D, dt, self.units)

    def transform(self, state_scale, input_scale, output_scale, units: str) -> "AxisModel":
        """Change of units ``x' = S x``, ``u' = s_u u``, ``y' = s_y y``, ``S = diag(state_scale)``."""
        S = np.diag(np.asarray(state_scale, dtype=float))
        Si = np.linalg.inv(S)
        su, sy = float(input_scale), float(output_scale)
        return AxisModel(S @ self.F @ Si, S @ self.G / su, sy * self.C @ Si, sy * self.D / su,
                         self.Ts, units)


# Scale factors navdata -> SI for the horizontal axes, x' = S x, u' = s_u u.
_X_AXIS_SCALE = ((-1.0 / MDEG_PER_RAD, 1.0 / MM_PER_M, 1.0 / MM_PER_M), -1.0 / MDEG_PER_RAD)
_Y_AXIS_SCALE = ((1.0 / MDEG_PER_RAD, -1.0 / MM_PER_M, -1.0 / MM_PER_M), 1.0 / MDEG_PER_RAD)


def thesis_axis_model(p=THESIS_P, Ts: float = THESIS_TS) -> AxisModel:
    """The thesis's horizontal model (Sect. 4.3) in navdata units: pitch (mdeg) -> x (mm)."""
    p0, p1, p2, p3 = (float(v) for v in p)
    M = [[p1, 0.0, 0.0], [p2, p3, 0.0], [0.0, Ts, 1.0]]
    return AxisModel(M, [[p0], [0.0], [0.0]], [[0.0, 0.0, 1.0]], [[0.0]], Ts, "navdata")


def thesis_roll_model(p=THESIS_P, Ts: float = THESIS_TS) -> AxisModel:
    """The y axis in navdata units: roll phi (mdeg) -> lateral position (mm, to the right)."""
    p0, p1, p2, p3 = (float(v) for v in p)
    return thesis_axis_model((p0, p1, -p2, p3), Ts)


def x_axis_model(p=THESIS_P, Ts: float = THESIS_TS) -> AxisModel:
    """REP-103 x axis in SI: pitch (rad, nose down) -> forward position (m)."""
    S, su = _X_AXIS_SCALE
    return thesis_axis_model(p, Ts).transform(S, su, S[2], "si")


def y_axis_model(p=THESIS_P, Ts: float = THESIS_TS) -> AxisModel:
    """REP-103 y axis in SI: roll (rad, right side down) -> lateral position (m, left)."""
    S, su = _Y_AXIS_SCALE
    return thesis_roll_model(p, Ts).transform(S, su, S[2], "si")


def si_gain_from_navdata(K_nav, axis: str = "x") -> np.ndarray:
    """Convert a state-feedback gain ``u = -K x`` from navdata units to SI for an axis.

    With ``x' = S x`` and ``u' = s_u u``: ``u' = -(s_u K S^-1) x'``.
    """
    S, su = _X_AXIS_SCALE if axis == "x" else _Y_AXIS_SCALE
    return su * np.atleast_2d(K_nav) @ np.linalg.inv(np.diag(S))


def first_order_model(time_constant: float, Ts: float = THESIS_TS) -> AxisModel:
    """``y(k+1) = a y(k) + (1 - a) u(k)``, ``a = exp(-Ts / tau)``: unit-gain first order."""
    if not time_constant > 0:
        raise ValueError(f"time_constant must be > 0 s, got {time_constant}")
    a = float(np.exp(-Ts / time_constant))
    return AxisModel([[a]], [[1.0 - a]], [[1.0]], [[0.0]], Ts, "si")


def vertical_model(Ts: float = THESIS_TS) -> AxisModel:
    """Commanded vertical speed (m/s) -> vertical speed (m/s), first order."""
    return first_order_model(VZ_TIME_CONSTANT, Ts)


def yaw_rate_model(Ts: float = THESIS_TS) -> AxisModel:
    """Commanded yaw rate (rad/s) -> yaw rate (rad/s), first order."""
    return first_order_model(YAW_RATE_TIME_CONSTANT, Ts)


def arx_polynomials(model: AxisModel):
    """ARX polynomials ``(A, B)`` in z^-1 (eq. 20) of a SISO state-space model.

    ``A = [1, a1, ..., an]`` and ``B = [0, b1, ..., bn]`` so that ``A(z^-1) y = B(z^-1) u``.
    For one input and one output ``C (zI - F)^-1 G + D = (det(zI - F + G C) + (D - 1)
    det(zI - F)) / det(zI - F)`` (scipy's ``ss2tf``; python-control's conversion is the
    tests' reference).
    """
    F, G = np.atleast_2d(model.F), np.atleast_2d(model.G)
    C, D = np.atleast_2d(model.C), float(np.squeeze(model.D))
    den = np.poly(F)
    num = np.poly(F - G @ C) + (D - 1.0) * den
    num = np.trim_zeros(np.where(np.abs(num) < 1e-14 * np.max(np.abs(den)), 0.0, num), "f")
    num = num / den[0]
    den = den / den[0]
    n = len(den) - 1
    B = np.zeros(n + 1)
    B[n + 1 - len(num):] = num  # right-align: a polynomial in z of degree < n
    num_small = np.abs(B) < 1e-12 * max(1.0, np.max(np.abs(B)))
    B[num_small] = 0.0
    return den, B


def plant32():
    """ARX polynomials ``(A, B)`` of the third-order test plant, eq. (32)."""
    return np.array(PLANT32_A), np.array(PLANT32_B)


class ModelFileError(ValueError):
    """A vehicle model file that cannot be read or holds no valid model."""


@dataclass(frozen=True)
class VehicleModel:
    """A vehicle's identified responses: the controllers' design model.  The horizontal axes
    in the thesis's form (Sect. 4.3: ``p0..p3`` in navdata units at ``Ts``, pitch -> forward
    velocity, roll by symmetry), the vertical speed and the yaw rate as unit-gain first-order
    responses to their commands, and the command delay (s).  The default is the AR.Drone of
    the thesis; ``mpc-landing identify`` writes one for another vehicle
    (:meth:`save` / :meth:`load`: a TOML file)."""

    name: str = "ar.drone"
    p: tuple[float, float, float, float] = THESIS_P
    vz_time_constant: float = VZ_TIME_CONSTANT  # s, > 0
    yaw_rate_time_constant: float = YAW_RATE_TIME_CONSTANT  # s, > 0
    delay: float = 0.1  # s, command -> response, in [0, 1]
    Ts: float = THESIS_TS  # s, the sample period of p
    source: str = "thesis Sect. 4.2 (Krajnik et al. 2011); Engel et al. 2012"
    # how far its odometry's velocity is from the truth: a correlated error of this 1-sigma
    # (m/s) and correlation time (s), which the pad filter carries as states (0: white only,
    # the AR.Drone's); and whether the wind filter reads its accelerometer
    odometry_bias_std: float = 0.0
    odometry_bias_tau: float = 5.0
    accelerometer: bool = True
    # rad, 1-sigma of its attitude estimate against the truth, per axis: how far a camera fix
    # cast with it is off (height x this; the AR.Drone's assumed 0.005, PX4 1.17 SIH's EKF
    # measured 0.02-0.03 rad against SITL's truth)
    attitude_std: float = 0.005
    # m, 1-sigma of its altitude reading's white noise, which the lander filters with the
    # vertical speed (onboard/height.py; the AR.Drone sonar's assumed 1 cm); 0: read as it is
    # (an autopilot's altitude is its EKF's fusion already)
    altitude_std: float = 0.01
    # m, how near the pad its altitude reads when it rests there, for the sequencer's contact
    # by height (None: the sequencer's own, the AR.Drone sonar's 0.02 m; an autopilot's EKF
    # read 0.03 m on the pad in PX4 1.17 SITL: 0.06)
    contact_height: float | None = None
    # s, after the contact the lander sinks this long before telling the vehicle to land: an
    # autopilot's land mode started at the impact takes its acceleration (PX4 1.17 SIH
    # launched to 12 m; SequencerSettings.touchdown_settle); 0: at once (the AR.Drone)
    touchdown_settle: float = 0.0

    def __post_init__(self):
        p = tuple(float(v) for v in self.p)
        object.__setattr__(self, "p", p)
        if len(p) != 4 or not all(np.isfinite(p)):
            raise ValueError(f"p: four finite numbers p0..p3, got {self.p!r}")
        p0, p1, p2, p3 = p
        checks = (("p0", p0 > 0, "> 0 (the tilt follows its command)"),
                  ("p1", 0 <= p1 < 1, "in [0, 1) (a stable tilt response)"),
                  ("p2", p2 < 0, "< 0 (nose down flies forward, navdata signs)"),
                  ("p3", 0 < p3 <= 1, "in (0, 1] (velocity: no growth by itself)"),
                  ("vz_time_constant", 0 < self.vz_time_constant < 60, "in (0, 60) s"),
                  ("yaw_rate_time_constant", 0 < self.yaw_rate_time_constant < 60,
                   "in (0, 60) s"),
                  ("delay", 0 <= self.delay <= 1, "in [0, 1] s"),
                  ("Ts", 0 < self.Ts <= 1, "in (0, 1] s"),
                  ("odometry_bias_std", 0 <= self.odometry_bias_std <= 5, "in [0, 5] m/s"),
                  ("odometry_bias_tau", 0 < self.odometry_bias_tau <= 600, "in (0, 600] s"),
                  ("accelerometer", isinstance(self.accelerometer, bool), "true or false"),
                  ("attitude_std", 0 < self.attitude_std <= 0.5, "in (0, 0.5] rad"),
                  ("altitude_std", not isinstance(self.altitude_std, bool)
                   and 0 <= self.altitude_std <= 0.5, "in [0, 0.5] m"),
                  ("contact_height", self.contact_height is None or
                   (not isinstance(self.contact_height, bool)
                    and 0 < self.contact_height <= 0.5), "in (0, 0.5] m"),
                  ("touchdown_settle", not isinstance(self.touchdown_settle, bool)
                   and 0 <= self.touchdown_settle <= 5, "in [0, 5] s"))
        for name, ok, what in checks:
            if not ok:
                value = dict(zip(("p0", "p1", "p2", "p3"), p)).get(name, getattr(self, name, None))
                raise ValueError(f"{name} must be {what}, got {value!r}")

    @property
    def speed_per_tilt(self) -> float:
        """Steady forward speed per radian of pitch (m/s / rad)."""
        p0, p1, p2, p3 = self.p
        nav = -p2 * p0 / ((1 - p1) * (1 - p3)) if p3 < 1 else np.inf
        return float(nav * MDEG_PER_RAD / MM_PER_M)

    @property
    def tilt_time_constant(self) -> float:
        return float(-self.Ts / np.log(self.p[1])) if self.p[1] > 0 else 0.0

    @property
    def velocity_time_constant(self) -> float:
        return float(-self.Ts / np.log(self.p[3])) if self.p[3] < 1 else np.inf

    def save(self, path, extra: dict | None = None) -> None:
        """Write the model as TOML (with ``extra``: a table of scalars, e.g. the fits)."""
        from pathlib import Path

        def q(s):
            return '"' + str(s).replace("\\", "\\\\").replace('"', '\\"') + '"'

        lines = ["# A vehicle's identified model (mpc_landing.model.VehicleModel): the thesis's",
                 "# horizontal axis p0..p3 (navdata units at Ts), first-order vertical speed and",
                 "# yaw rate, the command delay.  Fly it: --model THIS_FILE.",
                 f"name = {q(self.name)}", f"source = {q(self.source)}",
                 f"p = [{', '.join(repr(v) for v in self.p)}]",
                 f"Ts = {self.Ts!r}  # s", f"vz_time_constant = {self.vz_time_constant!r}  # s",
                 f"yaw_rate_time_constant = {self.yaw_rate_time_constant!r}  # s",
                 f"delay = {self.delay!r}  # s",
                 f"odometry_bias_std = {self.odometry_bias_std!r}  # m/s",
                 f"odometry_bias_tau = {self.odometry_bias_tau!r}  # s",
                 f"accelerometer = {str(self.accelerometer).lower()}",
                 f"attitude_std = {self.attitude_std!r}  # rad",
                 f"altitude_std = {self.altitude_std!r}  # m",
                 *([] if self.contact_height is None else
                   [f"contact_height = {self.contact_height!r}  # m"]),
                 *([] if not self.touchdown_settle else
                   [f"touchdown_settle = {self.touchdown_settle!r}  # s"]),
                 f"# derived: {self.speed_per_tilt:.2f} m/s per rad of tilt, tilt time constant "
                 f"{self.tilt_time_constant:.3f} s, velocity time constant "
                 f"{self.velocity_time_constant:.2f} s"]
        if extra:
            lines.append("\n[identification]")
            lines += [f"{k} = {q(v) if isinstance(v, str) else repr(float(v))}"
                      for k, v in extra.items()]
        Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")

    @classmethod
    def load(cls, path) -> "VehicleModel":
        """The model in a TOML file (:meth:`save`); a :class:`ModelFileError` naming what is
        wrong."""
        from .tomlfile import read_toml

        data = read_toml(path, ModelFileError)
        known = {"name", "source", "p", "Ts", "vz_time_constant", "yaw_rate_time_constant",
                 "delay", "odometry_bias_std", "odometry_bias_tau", "accelerometer",
                 "attitude_std", "altitude_std", "contact_height", "touchdown_settle"}
        unknown = sorted(set(data) - known - {"identification"})
        if unknown:
            raise ModelFileError(f"{path}: unknown keys {', '.join(unknown)} (known: "
                                 f"{', '.join(sorted(known))})")
        if "p" not in data:
            raise ModelFileError(f"{path}: no p (the horizontal axis p0..p3)")
        kwargs = {k: v for k, v in data.items() if k in known}
        for k, v in kwargs.items():
            if k in ("name", "source"):
                if not isinstance(v, str):
                    raise ModelFileError(f"{path}: {k} must be a string, got {v!r}")
            elif k == "accelerometer":
                if not isinstance(v, bool):
                    raise ModelFileError(f"{path}: accelerometer must be true or false, got "
                                         f"{v!r}")
            elif k == "p":
                if not (isinstance(v, list) and all(isinstance(x, (int, float))
                                                    and not isinstance(x, bool) for x in v)):
                    raise ModelFileError(f"{path}: p must be a list of four numbers, got {v!r}")
            elif isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ModelFileError(f"{path}: {k} must be a number, got {v!r}")
        try:
            return cls(**kwargs)
        except ValueError as exc:
            raise ModelFileError(f"{path}: {exc}") from None


AR_DRONE = VehicleModel()
