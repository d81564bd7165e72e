"""Identify a MAVLink vehicle's responses from step commands, as the thesis identified the
AR.Drone (Sect. 4.2, Fig. 15): the horizontal axes in the thesis's form (``p0..p3`` by
:func:`identification.stepfit.fit_axis_step`, pitch and roll each, navdata units), the vertical
speed and the yaw rate as first-order responses (least squares on ``y(k+1) = a y(k) + b u(k-d)``),
and the command delay ``d`` (the one that fits the tilt best).  The result is a
:class:`~mpc_landing.model.VehicleModel` the controllers fly (``--model``).

The flight (offboard, :class:`IdentifySettings`): take off to ``altitude``, hold level, then
per axis a step and its opposite (so the vehicle comes back to rest), level in between:
pitch, roll, vertical speed, yaw rate.  On a real vehicle fly it with room around it.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from ..messages import ON_GROUND, Command, Limits
from ..model import THESIS_TS, VehicleModel
from ..units import MM_PER_M, pitch_to_navdata, roll_to_navdata
from .wallclock import loop_clock


class IdentifyError(RuntimeError):
    pass


TAKEOFF_ATTEMPTS = 3


@dataclass(frozen=True)
class IdentifySettings:
    altitude: float = 2.0  # m, where the steps are flown, (0.5, 10]
    tilt: float = math.radians(6.0)  # rad, the tilt steps, (0, 0.3]
    tilt_time: float = 1.5  # s each way, (0, 10]
    vz: float = 0.4  # m/s, the vertical-speed steps, (0, 2]
    vz_time: float = 1.5  # s each way
    yaw_rate: float = 0.6  # rad/s, the yaw-rate steps, (0, 3]
    yaw_time: float = 1.0  # s each way
    settle: float = 2.0  # s level before and between steps
    dt: float = THESIS_TS  # s, the command period (the model's Ts)
    max_delay: float = 0.3  # s, the longest command delay tried

    def __post_init__(self):
        checks = (("altitude", 0.5 < self.altitude <= 10), ("tilt", 0 < self.tilt <= 0.3),
                  ("tilt_time", 0 < self.tilt_time <= 10), ("vz", 0 < self.vz <= 2),
                  ("vz_time", 0 < self.vz_time <= 10), ("yaw_rate", 0 < self.yaw_rate <= 3),
                  ("yaw_time", 0 < self.yaw_time <= 10), ("settle", 0.5 <= self.settle <= 30),
                  ("dt", 0.01 <= self.dt <= 0.2), ("max_delay", 0 <= self.max_delay <= 1))
        for name, ok in checks:
            if not ok:
                raise ValueError(f"{name}: out of range, got {getattr(self, name)!r}")

    def plan(self) -> list[tuple[str, float, Command]]:
        """The flight: (axis, duration s, command) segments."""
        level = Command(0.0, 0.0, 0.0, 0.0)
        segs = [("level", self.settle, level)]
        for axis, make, size, dur in (
                ("pitch", lambda a: Command(a, 0.0, 0.0, 0.0), self.tilt, self.tilt_time),
                ("roll", lambda a: Command(0.0, a, 0.0, 0.0), self.tilt, self.tilt_time),
                ("vz", lambda a: Command(0.0, 0.0, a, 0.0), self.vz, self.vz_time),
                ("yaw", lambda a: Command(0.0, 0.0, 0.0, a), self.yaw_rate, self.yaw_time)):
            segs += [(axis, dur, make(size)), (axis, dur, make(-size)),
                     (axis, self.settle, level)]
        return segs


class StepRecord(NamedTuple):
    """Samples at the command period: the command and the navdata (SI, REP-103)."""

    t: np.ndarray
    axis: np.ndarray  # the plan segment's axis name per sample
    command: np.ndarray  # (n, 4) pitch, roll, vz, yaw rate
    attitude: np.ndarray  # (n, 2) pitch, roll
    velocity: np.ndarray  # (n, 2) body x, y
    vz: np.ndarray
    yaw_rate: np.ndarray
    yaw: np.ndarray | None = None  # rad, ENU (the navdata's)


def climb_to(vehicle, altitude: float, deadline: float,
             attempts: int = TAKEOFF_ATTEMPTS) -> int:
    """Take off to ``altitude`` (m) and wait for 90 % of it, by ``deadline`` (monotonic s).
    A take-off that ends disarmed (PX4 1.17 SIH once hopped and disarmed on a loaded CI
    machine: "Landing detected", "Disarmed by landing") is flown again, ``attempts`` in all;
    an arming refused on a retry (its pre-arm checks failing again) is asked for again each
    second.  Returns the attempts taken."""
    from ..protocols.mavlink import MavlinkError

    vehicle.takeoff_altitude = altitude
    for attempt in range(1, attempts + 1):
        while True:
            try:
                vehicle.takeoff()
                break
            except MavlinkError:
                if attempt == 1 or time.monotonic() > deadline:
                    raise
                time.sleep(1.0)
        armed = False
        while vehicle.navdata().altitude < 0.9 * altitude:
            if time.monotonic() > deadline or vehicle.fault is not None:
                vehicle.land()
                raise IdentifyError(f"the vehicle did not climb to {altitude:g} m "
                                    f"({vehicle.fault or 'timeout'})")
            now_armed = getattr(vehicle, "armed", True)
            if armed and not now_armed and vehicle.control_state in ON_GROUND:
                break  # (disarmed on the ground: its take-off ended)
            armed = armed or now_armed
            time.sleep(0.02)
        else:
            return attempt
        print(f"identify: the vehicle disarmed on the ground during take-off {attempt} of "
              f"{attempts}", file=sys.stderr, flush=True)
    raise IdentifyError(f"the vehicle disarmed on the ground in each of its {attempts} "
                        f"take-offs")


def fly_steps(vehicle, s: IdentifySettings = IdentifySettings(), timeout: float = 120.0
              ) -> StepRecord:
    """Take off, fly :meth:`IdentifySettings.plan` offboard, land; the record.  ``vehicle``:
    a connected, set-up :class:`~mpc_landing.links.mavlink.client.MavlinkVehicle`."""
    deadline = time.monotonic() + timeout
    climb_to(vehicle, s.altitude, deadline)
    clock = loop_clock(s.dt, vehicle)
    rows, k = [], 0
    try:
        for axis, duration, cmd in s.plan():
            for _ in range(int(round(duration / s.dt))):
                t = clock.tick(k)
                k += 1
                nav = vehicle.navdata()
                hold = Command(cmd.pitch, cmd.roll,
                               cmd.vz + (0.0 if axis == "vz" else
                                         0.8 * (s.altitude - nav.altitude)), cmd.yaw_rate)
                vehicle.send(hold)
                rows.append((t, axis, cmd.pitch, cmd.roll, cmd.vz, cmd.yaw_rate, nav.pitch,
                             nav.roll, *nav.velocity_body, nav.vz, nav.yaw_rate, nav.yaw))
                if vehicle.fault is not None:
                    raise IdentifyError(f"the link stopped the flight: {vehicle.fault}")
                if time.monotonic() > deadline:
                    raise IdentifyError(f"the step flight took longer than {timeout:g} s")
    finally:
        vehicle.land()
    a = np.array([r[2:] for r in rows], dtype=float)
    return StepRecord(np.array([r[0] for r in rows]), np.array([r[1] for r in rows]),
                      a[:, 0:4], a[:, 4:6], a[:, 6:8], a[:, 8], a[:, 9], a[:, 10])


def _first_order(u, y, max_lag: int):
    """``y(k+1) = a y(k) + b u(k - d)``: the best d (least squares), a, b, the NRMSE fit %."""
    from identification.stepfit import nrmse_fit

    best = None
    for d in range(max_lag + 1):
        ud = np.concatenate([np.full(d, u[0]), u[:len(u) - d]])
        (a, b), *_ = np.linalg.lstsq(np.column_stack([y[:-1], ud[:-1]]), y[1:], rcond=None)
        sim = np.empty_like(y)
        sim[0] = y[0]
        for k in range(len(y) - 1):
            sim[k + 1] = a * sim[k] + b * ud[k]
        fit = nrmse_fit(y, sim)
        if best is None or fit > best[3]:
            best = (d, float(a), float(b), fit)
    return best


def fit_model(rec: StepRecord, s: IdentifySettings = IdentifySettings(),
              name: str = "vehicle", source: str = "mpc-landing identify") -> tuple:
    """The :class:`VehicleModel` of a step record and the fits (a dict of scalars)."""
    from identification.stepfit import fit_axis_step

    lags = int(round(s.max_delay / s.dt))
    fits, axes = {}, []
    for axis, col, to_nav, vsign in (("pitch", 0, pitch_to_navdata, 1.0),
                                     ("roll", 1, roll_to_navdata, -1.0)):
        sel = rec.axis == axis
        if sel.sum() < 20:
            raise IdentifyError(f"{axis}: too few samples ({int(sel.sum())})")
        u = to_nav(rec.command[sel, col])
        th = to_nav(rec.attitude[sel, col])
        v = vsign * rec.velocity[sel, col] * MM_PER_M  # navdata: forward / right, mm/s
        best = None
        for d in range(lags + 1):
            ud = np.concatenate([np.full(d, u[0]), u[:len(u) - d]])
            try:
                with np.errstate(over="ignore", invalid="ignore"):  # (a diverging delay)
                    f = fit_axis_step(ud, th, v)
            except (ValueError, np.linalg.LinAlgError):
                continue
            score = f.fit_pitch + f.fit_velocity
            if not np.isfinite(score):
                continue
            if best is None or score > best[0]:
                best = (score, d, f)
        if best is None:
            raise IdentifyError(f"{axis}: no fit")
        _, d, f = best
        p = np.array(f.p)
        if axis == "roll":
            p[2] = -p[2]  # (the roll model is the pitch model with +|p2|, navdata signs)
        axes.append((p, d))
        fits.update({f"{axis}_fit_tilt_pct": f.fit_pitch, f"{axis}_fit_velocity_pct":
                     f.fit_velocity, f"{axis}_delay_s": d * s.dt,
                     **{f"{axis}_p{i}": float(p[i]) for i in range(4)}})
    p = np.mean([a[0] for a in axes], axis=0)
    delay = float(np.mean([a[1] for a in axes])) * s.dt
    out = {}
    for axis, u, y in (("vz", rec.command[:, 2], rec.vz), ("yaw", rec.command[:, 3],
                                                           rec.yaw_rate)):
        sel = rec.axis == axis
        d, a, b, fit = _first_order(u[sel], y[sel], lags)
        if not 0 < a < 1:
            raise IdentifyError(f"{axis}: not a stable first-order response (a = {a:.3f})")
        out[axis] = -s.dt / math.log(a)
        fits.update({f"{axis}_time_constant_s": out[axis], f"{axis}_gain": b / (1 - a),
                     f"{axis}_delay_s": d * s.dt, f"{axis}_fit_pct": fit})
    try:
        model = VehicleModel(name, tuple(float(v) for v in p), out["vz"], out["yaw"],
                             min(1.0, delay), s.dt, source)
    except ValueError as exc:
        raise IdentifyError(f"the fitted model is not a valid one: {exc}") from None
    return model, fits


ODOMETRY_WHITE = 0.1  # m/s: an odometry error below this the pad filter's white noise covers


def odometry_error(rec: StepRecord, truth: np.ndarray) -> tuple[float, float]:
    """The navdata's world velocity against the truth's (``truth`` rows ``t, vx, vy``, ENU,
    the same clock) over the step flight: the error's rms per axis (m/s) and its correlation
    time (s: the lag where its autocorrelation falls to 1/e, from 0.1 s up to a third of the
    flight)."""
    if rec.yaw is None or len(truth) < 2:
        raise IdentifyError("no truth to measure the odometry against")
    c, s = np.cos(rec.yaw), np.sin(rec.yaw)
    vb = rec.velocity
    e = np.stack([c * vb[:, 0] - s * vb[:, 1] - np.interp(rec.t, truth[:, 0], truth[:, 1]),
                  s * vb[:, 0] + c * vb[:, 1] - np.interp(rec.t, truth[:, 0], truth[:, 2])])
    rms = float(np.sqrt(np.mean(e ** 2)))
    dt = float(np.median(np.diff(rec.t)))
    n = e.shape[1]
    var = np.mean(e ** 2)
    tau = n // 3 * dt
    for lag in range(1, n // 3):
        if np.mean(e[:, lag:] * e[:, :-lag]) < var / math.e:
            tau = lag * dt
            break
    return rms, max(0.1, float(tau))


ATTITUDE_STD = VehicleModel.attitude_std  # rad: what a fix assumes unless measured more


def attitude_error(rec: StepRecord, truth: np.ndarray) -> float:
    """The navdata's pitch and roll against the truth's (``truth`` rows ``t, pitch, roll``,
    the same clock) over the step flight: the error's rms per axis (rad, its mean included: a
    fix cast with a biased attitude is off by it too)."""
    if len(truth) < 2:
        raise IdentifyError("no truth to measure the attitude against")
    e = np.stack([rec.attitude[:, 0] - np.interp(rec.t, truth[:, 0], truth[:, 1]),
                  rec.attitude[:, 1] - np.interp(rec.t, truth[:, 0], truth[:, 2])])
    return float(np.sqrt(np.mean(e ** 2)))


def identify(vehicle, s: IdentifySettings = IdentifySettings(), name: str = "vehicle",
             source: str = "mpc-landing identify") -> tuple:
    """Set up ``vehicle``, fly the steps, fit: ``(model, fits, record)``."""
    if vehicle.control_state not in ON_GROUND:
        raise IdentifyError(f"the vehicle is {vehicle.control_state.name.lower()}, not landed")
    vehicle.setup(Limits(tilt_max=max(Limits().tilt_max, 1.5 * s.tilt),
                         vz_max=max(Limits().vz_max, 1.5 * s.vz),
                         yaw_rate_max=max(Limits().yaw_rate_max, 1.5 * s.yaw_rate),
                         altitude_max=s.altitude + 2.0))
    rec = fly_steps(vehicle, s)
    model, fits = fit_model(rec, s, name, source)
    model = replace(model, contact_height=getattr(vehicle, "contact_height", None),
                    touchdown_settle=getattr(vehicle, "touchdown_settle", 0.0),
                    altitude_std=getattr(vehicle, "altitude_std", model.altitude_std))
    return model, fits, rec


def identify_sitl(kind: str, sitl=None, speedup: float = 5.0, s: IdentifySettings =
                  IdentifySettings(), instance: int = 0, velocity_tau: float | None = None
                  ) -> tuple:
    """:func:`identify` on a SITL autopilot (``kind``: "ardupilot-sitl" or "px4-sitl");
    ``velocity_tau``: the link's velocity aid (None: its default; 0: the EKF's velocity as it
    comes, :mod:`..links.mavlink.telemetry`)."""
    from ..links.mavlink.client import MavlinkVehicle
    from ..links.mavlink.telemetry import VELOCITY_TAU
    from ..world.scenario import Scenario
    from ..world.sitl import SitlProcess, kind_of
    from ..world.sitl_world import SitlTruth
    from .sitl import booted, sitl_params

    proc = SitlProcess(kind, sitl, speedup, instance, sitl_params(kind, Scenario()))
    drone = MavlinkVehicle(proc.lander_endpoint, clock="autopilot",
                           velocity_tau=VELOCITY_TAU if velocity_tau is None else velocity_tau)
    samples: list = []
    truth = SitlTruth(proc.truth_endpoint, kind_of(kind).autopilot,
                      lambda x: samples.append((x.t, x.vx, x.vy, x.pitch, x.roll)),
                      proc.truth_peer)
    with booted(proc, drone, truth):
        model, fits, rec = identify(drone, s, name=f"{kind} (SITL, quadrotor)",
                                    source=f"mpc-landing identify --vehicle {kind}, speed-up "
                                           f"{speedup:g}")
    # (SITL has the truth: the odometry's own error, which the pad filter then carries as
    # states when white noise would not cover it -- PX4 SIH's EKF)
    truth_rows = np.array(sorted(samples), dtype=float)
    rms, tau = odometry_error(rec, truth_rows[:, :3])
    fits.update(odometry_error_rms_m_s=rms, odometry_error_tau_s=tau)
    if rms > ODOMETRY_WHITE:
        model = replace(model, odometry_bias_std=rms, odometry_bias_tau=tau)
    # (and the attitude's: a camera fix is cast with it, off by height x its error)
    att = attitude_error(rec, truth_rows[:, [0, 3, 4]])
    fits.update(attitude_error_rms_rad=att)
    if att > ATTITUDE_STD:
        model = replace(model, attitude_std=att)
    return model, fits, rec
