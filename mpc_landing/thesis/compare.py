"""Every controller on the same truth plant: the thesis's comparison, extended (issue 3).

Each controller flies the x axis of :class:`~mpc_landing.plant.TruthPlant` (SI, REP-103) and
measures ``[pitch, velocity, position]`` of the drone; its reference is the pad's position
(a fixed set-point for the step scenarios, the driving robot for the tracking ones).  The
thesis's designs (navdata units) are converted to SI at this boundary and fly *without* their
own saturation, as on the real drone: the drone clips the command, and the metrics count the
time the controller asked for more than the tilt limit.

Metrics (per scenario and controller), all SI:

``overshoot_pct``    step scenarios: peak beyond the final set-point, % of the step
``settling_s``       step scenarios: last time |e| > 5 % of the step (inf: never settled)
``iae_m_s``          integral of |e|
``peak_tilt_deg``    largest |pitch| of the drone
``over_limit_s``     time with |commanded pitch| > the tilt limit
``effort_rad2_s``    integral of the commanded pitch squared
``tracking_rms_m``   RMS of e (tracking scenarios: after the first 10 s)
``stable``           nothing diverged and, over the last quarter of the run, |e| stays
                     below |step| + 1 m (tracking: does not grow, at most 1.2x its third-
                     quarter peak + 0.1 m) and the commanded pitch does not keep oscillating
                     (peak to peak < half the tilt limit, plus +-3 sigma of the command that
                     rejecting the gusts takes, their drag acceleration / 5.2 m/s^2 per rad); a steady
                     offset or a tracking lag is allowed (it shows in the other metrics)
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..control.registry import CONTROLLERS
from ..model import THESIS_TS, x_axis_model
from ..world.plant import PlantConfig, TruthPlant
from ..world.platform import accelerate_brake
from ..messages import Command

TS = THESIS_TS


@dataclass(frozen=True)
class Scenario:
    """One comparison case."""

    name: str
    description: str
    duration: float  # s
    step: float = 0.0  # m, set-point step at t = 0 (0 for tracking)
    pad_speed: float = 0.0  # m/s, cruise speed of the driving robot (0: no robot)
    plant: PlantConfig = field(default_factory=PlantConfig)

    @property
    def tracking(self) -> bool:
        return self.pad_speed > 0


def scenarios(seed: int = 0) -> list[Scenario]:
    """The issue's scenarios (a)-(f)."""
    base = PlantConfig(seed=seed)
    # 0.66 m/s of wind and gusts: 0.2 m/s^2 of drag acceleration each on the hovering drone
    gust = replace(base, wind_mean=(0.66, 0.0), gust_std=0.66, gust_tau=2.0)
    return [
        Scenario("a_step_1m", "(a) 1 m step, nominal model", 30.0, step=1.0, plant=base),
        Scenario("b_delay_100ms", "(b) 1 m step, 100 ms command delay", 30.0, step=1.0,
                 plant=replace(base, command_delay=0.1)),
        Scenario("b_delay_250ms", "(b) 1 m step, 250 ms command delay", 30.0, step=1.0,
                 plant=replace(base, command_delay=0.25)),
        Scenario("c_step_5m", "(c) 5 m step (saturation)", 40.0, step=5.0, plant=base),
        Scenario("d_track_0.5", "(d) pad driving at 0.5 m/s", 40.0, pad_speed=0.5, plant=base),
        Scenario("d_track_1.5", "(d) pad driving at 1.5 m/s", 40.0, pad_speed=1.5, plant=base),
        Scenario("e_gain_+30", "(e) 1 m step, +30 % plant gain", 30.0, step=1.0,
                 plant=replace(base, gain_mismatch=1.3)),
        Scenario("e_gain_-30", "(e) 1 m step, -30 % plant gain", 30.0, step=1.0,
                 plant=replace(base, gain_mismatch=0.7)),
        Scenario("f_gusty_wind", "(f) 1 m step in gusty wind", 30.0, step=1.0, plant=gust),
    ]


# --- simulation and metrics --------------------------------------------------------------

@dataclass(frozen=True)
class Run:
    t: np.ndarray
    r: np.ndarray  # reference (pad) position, m
    x: np.ndarray  # drone position, m
    pitch: np.ndarray  # drone pitch, rad
    u: np.ndarray  # commanded pitch, rad
    diverged: bool


def simulate(scenario: Scenario, controller) -> Run:
    plant = TruthPlant(scenario.plant)
    steps = int(round(scenario.duration / scenario.plant.dt))
    profile = accelerate_brake(scenario.pad_speed, 0.5, 10 * scenario.duration) \
        if scenario.tracking else None
    t = np.arange(steps) * scenario.plant.dt
    R, X, P, U = (np.zeros(steps) for _ in range(4))
    controller.reset(0.0, np.zeros(3), 0.0)
    diverged = False
    for k in range(steps):
        s = plant.state
        r = profile.state(t[k]).position[0] if profile else scenario.step
        R[k], X[k], P[k] = r, s.position[0], s.pitch
        try:
            u = float(controller.step(t[k], np.array([s.pitch, s.velocity_body[0],
                                                      s.position[0]]), r))
        except (FloatingPointError, OverflowError):
            u = math.nan
        if not math.isfinite(u) or abs(X[k]) > 1e3:
            diverged = True
            R, X, P, U, t = R[:k + 1], X[:k + 1], P[:k + 1], U[:k + 1], t[:k + 1]
            U[k] = u
            break
        U[k] = u
        plant.step(Command(pitch=u))
    return Run(t, R, X, P, U, diverged)


def metrics(scenario: Scenario, run: Run, tilt_max: float) -> dict:
    dt = float(run.t[1] - run.t[0]) if len(run.t) > 1 else scenario.plant.dt
    e = run.x - run.r
    n = len(e)
    tail = e[int(0.75 * n):]
    u_tail = run.u[int(0.75 * n):]
    F = x_axis_model().F
    accel_per_rad = F[1, 0] / scenario.plant.dt  # m/s^2 per rad of tilt
    gust_accel = (1.0 - F[1, 1]) / scenario.plant.dt * scenario.plant.gust_std  # m/s^2, std
    u_band = 0.5 * tilt_max + 6.0 * gust_accel / accel_per_rad
    if scenario.tracking:
        bounded = np.max(np.abs(tail)) <= 1.2 * np.max(np.abs(e[n // 2:int(0.75 * n)])) + 0.1
    else:
        bounded = np.max(np.abs(tail)) < abs(scenario.step) + 1.0
    ok = bool(bounded and np.ptp(u_tail) < u_band)
    if scenario.tracking:
        track = e[run.t >= 10.0]
        overshoot = settling = None
    else:
        track = e
        sgn = math.copysign(1.0, scenario.step)
        overshoot = max(0.0, float(np.max(sgn * e)) / abs(scenario.step) * 100.0)
        outside = np.nonzero(np.abs(e) > 0.05 * abs(scenario.step))[0]
        settling = (float(run.t[outside[-1]] + dt) if len(outside) else 0.0)
        if run.diverged or (len(outside) and outside[-1] == n - 1):
            settling = math.inf
    u = np.nan_to_num(run.u, nan=0.0)
    return {
        "overshoot_pct": overshoot,
        "settling_s": settling,
        "iae_m_s": float(np.sum(np.abs(e)) * dt),
        "peak_tilt_deg": float(np.degrees(np.max(np.abs(run.pitch)))),
        "over_limit_s": float(np.sum(np.abs(u) > tilt_max + 1e-9) * dt),
        "effort_rad2_s": float(np.sum(u ** 2) * dt),
        "tracking_rms_m": float(np.sqrt(np.mean(track ** 2))) if len(track) else None,
        "stable": bool(ok and not run.diverged),
    }


def compare(names: list[str] | None = None, scenario_names: list[str] | None = None,
            seed: int = 0):
    """Run the comparison.  Returns ``(results, runs)``: results[scenario][controller] is the
    metrics dict; runs[scenario][controller] the time series."""
    results, runs = {}, {}
    for sc in scenarios(seed):
        if scenario_names and sc.name not in scenario_names:
            continue
        results[sc.name], runs[sc.name] = {}, {}
        for name, spec in CONTROLLERS.items():
            if names and name not in names:
                continue
            run = simulate(sc, spec.axis(sc.plant.tilt_max, sc.plant.command_delay))
            results[sc.name][name] = metrics(sc, run, sc.plant.tilt_max)
            runs[sc.name][name] = run
    return results, runs


def format_table(results: dict) -> str:
    cols = ("overshoot_pct", "settling_s", "iae_m_s", "peak_tilt_deg", "over_limit_s",
            "effort_rad2_s", "tracking_rms_m", "stable")
    head = ("overshoot%", "settle s", "IAE m.s", "tilt deg", ">limit s", "effort",
            "track RMS m", "stable")

    def fmt(v):
        if v is None:
            return "-"
        if isinstance(v, bool):
            return "yes" if v else "NO"
        if math.isinf(v):
            return "inf"
        return f"{v:.3g}"

    lines = []
    for sc, rows in results.items():
        lines.append(f"{sc}")
        lines.append("  " + f"{'controller':<10}" + "".join(f"{h:>12}" for h in head))
        for name, m in rows.items():
            lines.append("  " + f"{name:<10}" + "".join(f"{fmt(m[c]):>12}" for c in cols))
    return "\n".join(lines)


def to_json(results: dict) -> str:
    def clean(v):
        if isinstance(v, float) and math.isinf(v):
            return None  # JSON has no infinity: never settled
        return v

    return json.dumps({sc: {c: {k: clean(v) for k, v in m.items()} for c, m in rows.items()}
                       for sc, rows in results.items()})


def plot(runs: dict, out: Path, tilt_max: float) -> list[Path]:
    """Figures in the thesis's style: steps and tilts (Figs. 18-19), tracking (Fig. 27)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for sc, by_ctl in runs.items():
        fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        first = next(iter(by_ctl.values()))
        ax[0].plot(first.t, first.r, "k--", lw=1, label="reference / pad")
        for name, run in by_ctl.items():
            ax[0].plot(run.t, run.x, label=name)
            ax[1].plot(run.t, np.degrees(run.u), label=name)
        for sgn in (1, -1):
            ax[1].axhline(sgn * math.degrees(tilt_max), color="k", lw=0.8, ls=":")
        ax[0].set_ylabel("x [m]")
        ax[1].set_ylabel("commanded pitch [deg]")
        ax[1].set_xlabel("t [s]")
        ax[0].legend(fontsize=7, ncol=2)
        ax[0].set_title(sc)
        fig.tight_layout()
        path = out / f"compare_{sc}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths
