"""The thesis's tables and figures, recomputed, side by side with the thesis.

:func:`reproduce` returns a list of :class:`Entry` (one per number the thesis prints, plus a
few derived numbers marked ``thesis=None``) and writes the figures, ``reproduction.json`` and
``REPORT.md`` when given an output folder.  Where ours differs from the thesis the entry says
so and why; nothing is tuned to agree.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np

from identification.rls import RLS
from identification.arx import regressor
from identification.stepfit import fit_axis_step

from .. import DATA
from .axis_sim import simulate_arx, simulate_state_space
from .report import Entry, figures, report
from ..control.adaptive import AdaptivePID, AdaptivePIDSettings
from ..control.lqr import StateFeedback, ThesisGains, thesis_baseline_gains, thesis_lq_gains
from ..control.pid import PID, PIDSettings
from ..control.stc import SelfTuningRegulator, STCSettings
from ..control.tuning import (critical_parameters, critical_parameters_alg3, delay_margin,
                             takahashi_gains)
from ..model import (THESIS_P, THESIS_TS, AxisModel, arx_polynomials, plant32,
                    thesis_axis_model, x_axis_model)
from ..world.plant import Command, PlantConfig, TruthPlant
from ..units import MDEG_PER_RAD, pitch_to_navdata

TABLES_5_6 = DATA / "tables_5_6.csv"  # the thesis's Tables 5-6 (data/README.md)
TABLE1 = {"QR1": ((1, 1, 1), 10), "QR2": ((1, 1, 1), 10), "QR3": ((10, 10, 10), 10),
          "QR4": ((1, 50, 50), 10)}
STEP_MM = 1000.0  # the thesis's 1 m step (Figs. 17-19), navdata units


def _printed(thesis: float, ours: float, decimals: int) -> bool:
    """Ours agrees with a value printed to ``decimals`` places (half a unit of the last)."""
    return abs(ours - thesis) <= 0.5 * 10.0 ** (-decimals) + 1e-12


def _relative(thesis: float, ours: float, tol: float) -> bool:
    return abs(ours - thesis) <= tol * abs(thesis)


# --- sections ----------------------------------------------------------------------------

def identification_section(seed: int = 1):
    """Fig. 15: identify p0..p3 from a noisy simulated pitch step of the truth plant."""
    att_sigma, vel_sigma = math.radians(0.2), 0.03  # rad, m/s
    cfg = PlantConfig(attitude_noise=att_sigma, velocity_noise=vel_sigma, seed=seed)
    plant = TruthPlant(cfg)
    steps = 300  # 9.9 s
    u = np.full(steps, math.radians(5.0))  # rad, 5 deg nose-down step
    first = plant.measure()
    pitch, vel = [first.pitch], [first.velocity_body[0]]
    for k in range(steps - 1):
        nd = plant.step(Command(pitch=float(u[k])))
        pitch.append(nd.pitch)
        vel.append(nd.velocity_body[0])
    # To navdata units at the boundary, where the thesis's numbers live.
    un, thn, vn = pitch_to_navdata(u), pitch_to_navdata(np.array(pitch)), np.array(vel) * 1e3
    fit = fit_axis_step(un, thn, vn, att_sigma * MDEG_PER_RAD, vel_sigma * 1e3)
    entries = []
    for i, name in enumerate(("p0", "p1", "p2", "p3")):
        z = (fit.p[i] - THESIS_P[i]) / fit.p_std[i]
        entries.append(Entry(
            f"model {name} (Sect. 4.2, identified from a noisy pitch step)", THESIS_P[i],
            round(float(fit.p[i]), 6), "-", bool(abs(z) <= 4.0),
            f"output-error fit, std {fit.p_std[i]:.2g}, {z:+.2f} std from the thesis; "
            f"equation-error LS gives {fit.p_equation_error[i]:.4g} (biased by noisy "
            "regressors). Tolerance: 4 standard errors."))
    entries.append(Entry("model fit, velocity (NRMSE, Fig. 15)", None,
                         round(fit.fit_velocity, 1), "%", None,
                         f"pitch fit {fit.fit_pitch:.1f} % (5 deg step, 0.2 deg noise)"))
    si = x_axis_model()
    gain = si.F[1, 0] / (1.0 - si.F[1, 1])
    entries.append(Entry("steady speed per radian of pitch (Sect. 4.3 digest)", 17.0,
                         round(float(gain), 2), "m/s/rad", _relative(17.0, gain, 0.05),
                         "0.003/(1-0.99) mm/s per mdeg in SI; Engel et al. 2012 give c2=17.8"))
    t = np.arange(steps) * THESIS_TS
    return entries, {"t": t, "pitch": thn, "vel": vn, "pitch_sim": fit.pitch_sim,
                     "vel_sim": fit.velocity_sim}


def lq_section():
    """Table 1 with Figs. 18-19, and the Sect. 6.2 gains (Q = 100 I, R = 1)."""
    model = thesis_axis_model()
    entries = []
    g = thesis_lq_gains((100, 100, 100), 1.0, model)
    for name, thesis, ours, dec in (("K1", 8.7, g.K1, 1), ("K2", 22.1, g.K2, 1),
                                    ("K3", 8.0, g.K3, 0)):
        entries.append(Entry(f"LQ {name}, Q = 100 I, R = 1 (Sect. 6.2)", thesis,
                             round(ours, 4), "navdata", _printed(thesis, ours, dec),
                             "scipy's DARE on the thesis model; equals python-control's "
                             "dlqr and the eq. (30) iteration (tests/test_tuning.py)"))
    base = thesis_baseline_gains(10.0, model)
    steps = int(round(20.0 / THESIS_TS))
    responses = {}
    designs = {"existing (K1=10)": base}
    for name, (q, r) in TABLE1.items():
        designs[name] = thesis_lq_gains(q, r, model)
    designs["Q=100I, R=1 (Sect. 6.2)"] = g
    for name, gains in designs.items():
        responses[name] = simulate_state_space(model, StateFeedback(gains.as_K()), STEP_MM,
                                               steps)
        if name in TABLE1:
            entries.append(Entry(f"Table 1 {name}: K1, K2, K3", None,
                                 f"{gains.K1:.4g}, {gains.K2:.4g}, {gains.K3:.4g}", "navdata",
                                 None, "the thesis prints Q and R but no gains" +
                                 ("; QR2 is printed identical to QR1" if name == "QR2" else "")))
    u_peak = float(min(responses["existing (K1=10)"].u))
    entries.append(Entry("existing controller: peak action for the 1 m step (Fig. 19)", -1e4,
                         round(u_peak, 1), "mdeg", _relative(-1e4, u_peak, 0.01),
                         f"pole placement with K1 = 10: triple pole, K2 = {base.K2:.3g}, "
                         f"K3 = {base.K3:.3g}; the peak is the first action -K1 * 1000 mm"))
    return entries, responses, designs


def takahashi_section():
    """Alg. 3 on the second-order sub-model and the robust method on the full model."""
    model = thesis_axis_model()
    sub = AxisModel(model.F[:2, :2], model.G[:2], [[0.0, 1.0]], [[0.0]], model.Ts, "navdata")
    A2, B2 = arx_polynomials(sub)
    B2 = -B2  # the drone's gain is negative in navdata units: tune the reverse-acting loop
    cp2 = critical_parameters_alg3(A2[1], A2[2], B2[1], B2[2], model.Ts)
    t2 = takahashi_gains(cp2.K_PK, cp2.T_K, model.Ts)
    A3, B3 = arx_polynomials(model)
    cp3 = critical_parameters(A3, -B3, model.Ts)
    t3 = takahashi_gains(cp3.K_PK, cp3.T_K, model.Ts)
    entries = []
    for name, thesis, ours, dec in (("K_P", 256.2, t2.K_P, 1), ("T_I", 0.5, t2.T_I, 1),
                                    ("T_D", 0.1336, t2.T_D, 4)):
        entries.append(Entry(f"Takahashi {name}, Alg. 3 on the 2nd-order sub-model (Sect. 4.2)",
                             thesis, round(ours, 5), "s" if name != "K_P" else "mdeg/(mm/s)",
                             _printed(thesis, ours, dec),
                             f"K_PK = {cp2.K_PK:.4g}, T_K = {cp2.T_K:.4g} s from Alg. 3 on "
                             "pitch -> velocity"))
    for name, thesis, ours in (("K_P", 2.31, t3.K_P), ("T_I", 6.08, t3.T_I),
                               ("T_D", 1.529, t3.T_D)):
        entries.append(Entry(
            f"Takahashi {name}, critical parameters of the full 3rd-order model (Sect. 4.2)",
            thesis, round(ours, 5), "s" if name != "K_P" else "mdeg/mm",
            _relative(thesis, ours, 0.005),
            f"ours: K_PK = {cp3.K_PK:.5g}, T_K = {cp3.T_K:.5g} s, exact (frequency crossing "
            "verified by the closed-loop roots); the thesis found them by simulation, and its "
            "values imply K_PK = 3.861, T_K = 12.195 s: within 0.1 %. Tolerance 0.5 %."))
    entries.append(Entry("critical gain of the full model, closed-form 3rd-order formula",
                         "failed numerically", f"{cp3.K_PK:.5g} (robust method)", "mdeg/mm",
                         None, "we do not have the book's formula; the robust method needs no "
                         "closed form"))
    # Fig. 17: Takahashi (2.31, 6.08, 1.529) and Alg. 3's gains against the existing controller.
    steps = int(round(60.0 / THESIS_TS))
    base = thesis_baseline_gains(10.0, model)
    lim = math.degrees(math.radians(12.0)) * 1000.0  # mdeg, the drone's 12 deg tilt limit
    fig17 = {
        "existing (K1=10)": simulate_state_space(model, StateFeedback(base.as_K()), STEP_MM,
                                                 steps),
        "Takahashi 2.31/6.08/1.529": simulate_state_space(
            model, PID(PIDSettings(t3.K_P, t3.T_I, t3.T_D, model.Ts, form="takahashi",
                                   action=-1)), STEP_MM, steps),
        "Takahashi Alg. 3 (256/0.5/0.13), 12 deg limit": simulate_state_space(
            model, PID(PIDSettings(t2.K_P, t2.T_I, t2.T_D, model.Ts, form="takahashi",
                                   action=-1, u_min=-lim, u_max=lim)), STEP_MM,
            steps, u_limits=(-lim, lim)),
    }
    r = fig17["Takahashi Alg. 3 (256/0.5/0.13), 12 deg limit"]
    sat_frac = float(np.mean(np.abs(r.u) >= lim - 1e-9))
    entries.append(Entry("Alg. 3 gains on the drone: behaviour (Sect. 4.2)",
                         "constant saturation, oscillation",
                         f"saturated {100 * sat_frac:.0f} % of 60 s, |y - r| at 60 s = "
                         f"{abs(r.y[-1] - STEP_MM):.0f} mm", "-", None,
                         "the position loop with K_P = 256 mdeg per mm/s used as mdeg per mm"))
    return entries, fig17, {"alg3": (cp2, t2), "full": (cp3, t3)}


def adaptive_section():
    """Figs. 11-12: Alg. 1 on the plant (32) with the thesis's initial settings."""
    A, B = plant32()
    steps = 4000
    ref = lambda k: np.where((k // 1000) % 2 == 0, 1.0, 2.0)  # noqa: E731
    ctl = AdaptivePID(AdaptivePIDSettings(u_min=-20.0, u_max=20.0))
    log = {"k": [], "g": [], "T0": []}

    class Logged:
        def reset(self, *a):
            ctl.reset(*a)

        def step(self, t, y, r):
            u = ctl.step(t, y, r)
            d = ctl.diagnostics
            log["k"].append(t)
            log["g"].append(d.g)
            log["T0"].append(d.T0_steps)
            return u

    res = simulate_arx(A, B, Logged(), ref, steps)
    return res, {k: np.array(v) for k, v in log.items()}


def stc_section():
    """Fig. 13 (STC on the plant 32) and Fig. 14 (RLS tracking a parameter step)."""
    A, B = plant32()
    steps = 3000
    ref = lambda k: np.where((k // 750) % 2 == 0, 1.0, 2.0)  # noqa: E731
    theta0 = (-2.0, 1.0, -0.3, 0.01, 0.02, 0.01)  # a rough initial guess
    stc = SelfTuningRegulator(STCSettings(T0=1.0, theta0=theta0, lam=0.998))
    res = simulate_arx(A, B, stc, ref, steps)
    # Fig. 14: open-loop RLS with and without forgetting, b-parameters x1.5 at k = 1500.
    rng = np.random.default_rng(14)
    n, steps14 = 3, 3000
    u = rng.choice([-1.0, 1.0], size=steps14)
    B_of = lambda k: B * (1.5 if k >= 1500 else 1.0)  # noqa: E731
    y = np.zeros(steps14)
    for k in range(steps14):
        phi = regressor(y, u, k, n, n)
        y[k] = phi @ np.concatenate([A[1:], B_of(k)[1:]]) + 1e-3 * rng.standard_normal()
    tracks = {}
    for lam in (1.0, 0.995):
        rls = RLS(2 * n, lam, np.zeros(2 * n), 1e3)
        est = np.zeros((steps14, 2 * n))
        for k in range(steps14):
            rls.update(regressor(y, u, k, n, n), y[k])
            est[k] = rls.theta
        tracks[lam] = est
    true_b2 = np.array([B_of(k)[2] for k in range(steps14)])
    return res, stc, tracks, true_b2


def table3_section(path: Path = TABLES_5_6):
    """Table 3 from Tables 5-6: statistics of the feet after centering."""
    from ..heliport.study import read_tables_5_6  # (MuJoCo: imported when needed)

    thesis = {  # Table 3: min, max, mean, median, variance, std
        "foot 1 x": (-20, 10, 5, -5, 71, 8), "foot 1 y": (-20, 10, -8, -10, 108, 10),
        "foot 2 x": (-20, 15, 1, 0, 107, 10), "foot 2 y": (-22, 10, -8, -10, 112, 11)}
    after = np.array([np.concatenate(rec["after"]) for _, rec in
                      sorted(read_tables_5_6(path).items())]) * 1000  # mm, (32, 4)
    cols = {"foot 1 x": (0, 0.0), "foot 1 y": (1, 0.0), "foot 2 x": (2, 0.0),
            "foot 2 y": (3, 225.0)}
    entries = []
    names = ("minimum", "maximum", "mean", "median", "variance", "std")
    for key, (col, ref) in cols.items():
        a = after[:, col] - ref
        ours = (a.min(), a.max(), a.mean(), np.median(a), a.var(ddof=1), a.std(ddof=1))
        for stat, th, us in zip(names, thesis[key], ours):
            ok = _printed(th, us, 0)
            note = "sample variance (n - 1)" if stat in ("variance", "std") else ""
            if not ok and stat == "mean" and _printed(-th, us, 0):
                note = ("the thesis prints +5; the 32 values of Tables 5-6 give -5.03 "
                        "(a lost minus sign: the median is -5 and 20 of 32 values are < 0)")
            entries.append(Entry(f"Table 3 {key} {stat}", th, round(float(us), 2),
                                 "mm²" if stat == "variance" else "mm", ok, note))
    return entries


def delay_section():
    """Sect. 6.2 as a transport-delay study: when do K3 = 8 and K3 = 1 lose stability?"""
    model = thesis_axis_model()
    A_c, B_c = model.continuous()
    lq = thesis_lq_gains((100, 100, 100), 1.0, model)
    variants = {"LQ K3 = 8": lq, "LQ K3 = 1": ThesisGains(lq.K1, lq.K2, 1.0),
                "existing (K1=10)": thesis_baseline_gains(10.0, model)}
    margins = {name: delay_margin(A_c, B_c, model.Ts, g.as_K()) for name, g in variants.items()}
    entries = [
        Entry("LQ K3 = 8: command delay at which it loses stability (Sect. 6.2)",
              "oscillated in flight", round(1e3 * margins["LQ K3 = 8"], 1), "ms", None,
              "exact fractional-delay discretisation of the thesis model; the AR.Drone's "
              "control latency is about 100 ms (docs/ardrone.md), plus video/Wi-Fi latency"),
        Entry("LQ K3 = 1: command delay at which it loses stability (Sect. 6.2)",
              "flown successfully", round(1e3 * margins["LQ K3 = 1"], 1), "ms", None,
              f"{margins['LQ K3 = 1'] / margins['LQ K3 = 8']:.1f}x the margin of K3 = 8"),
        Entry("existing controller: command delay at which it loses stability", None,
              round(1e3 * margins["existing (K1=10)"], 1), "ms", None, ""),
    ]
    delays = np.linspace(0.0, 1.0, 121)
    from ..control.tuning import delayed_closed_loop

    rho = {name: [float(np.max(np.abs(np.linalg.eigvals(
        delayed_closed_loop(A_c, B_c, model.Ts, g.as_K(), d))))) for d in delays]
        for name, g in variants.items()}
    return entries, margins, delays, rho


def glitch_section(seed: int = 0):
    """Sect. 6.2, Fig. 27: a lighting step (passing a window) makes the detector jump.

    The drone hovers 2 m above the pad while the robot drives at 0.3 m/s; the light brightens
    by 70 % at t = 4 s and returns at t = 7 s.  The thesis-style blob finding (the largest blob
    of each colour, the centre of the blobs found) adapts its brightness threshold with a lag,
    so for a few frames a dull floor patch passes as a disc and the fix jumps; our strict
    detector (pattern fit) does not; the Kalman filter's chi^2 gate rejects the jumps.
    """
    from ..onboard.estimation import EstimatorSettings, PadEstimator, fix_to_measurement
    from ..vision.camera import AR_DRONE2_BOTTOM, Pose
    from ..vision.detect import BlobDetector, BlobSettings
    from ..vision.render import Lighting, render

    cam = AR_DRONE2_BOTTOM
    # the thesis's adaptive threshold: brighter than the scene's level (Sect. 6.2)
    thesis = BlobDetector(cam, settings=BlobSettings(strict=False, value_factor=1.05,
                                                     min_value=0))
    strict = BlobDetector(cam)
    gated, open_ = PadEstimator(), PadEstimator(EstimatorSettings(gate=False))
    rows = []
    y_floor = -0.8  # m, the robot's lane on the seeded floor
    for k in range(180):  # 12 s at 15 fps
        t = k / 15.0
        off = np.array([0.05 * math.sin(t), 0.03 * math.cos(0.7 * t)])  # drone - pad, m
        v_drone = np.array([0.3 + 0.05 * math.cos(t), -0.021 * math.sin(0.7 * t)])
        att = (0.01 * math.sin(2 * t), 0.01 * math.cos(2 * t))
        pose = Pose(off[0], off[1], 2.0, att[0], att[1], 0.0)
        gain = 1.7 if 4.0 <= t < 7.0 else 1.0
        img = render(pose, pad_world=(-1.8 + 0.3 * t, y_floor, 0.0),
                     lighting=Lighting(gain=gain), noise_std=2.0,
                     rng=np.random.default_rng(seed + k))
        raw = thesis.detect(img, t)
        ours = strict.detect(img, t)
        for est in (gated, open_):
            est.predict(t, v_drone, 0.0)
        row = {"t": t, "truth": -off[0], "raw": math.nan, "strict": math.nan,
               "gated": math.nan, "open": math.nan, "accepted": True}
        if raw is not None:
            m = fix_to_measurement(raw, cam, 2.0, att[0], att[1], 0.0)
            row["raw"] = m.r[0]
            row["accepted"] = gated.update_camera(m).accepted
            open_.update_camera(m)
        if ours is not None:
            row["strict"] = fix_to_measurement(ours, cam, 2.0, att[0], att[1], 0.0).r[0]
        row["gated"], row["open"] = gated.x[0], open_.x[0]
        rows.append(row)
    cols = {key: np.array([r[key] for r in rows]) for key in rows[0]}
    err = lambda a: float(np.nanmax(np.abs(a - cols["truth"])))  # noqa: E731
    after = cols["t"] > 1.0  # after the filter has converged
    summary = {"raw_max_error_m": err(cols["raw"]), "strict_max_error_m": err(cols["strict"]),
               "gated_max_error_m": float(np.max(np.abs(cols["gated"] - cols["truth"])[after])),
               "ungated_max_error_m": float(np.max(np.abs(cols["open"] - cols["truth"])[after])),
               "rejected": int(np.sum(~cols["accepted"]))}
    entries = [
        Entry("lighting step: largest jump of the thesis-style detector (Fig. 27)",
              "two large deviations", round(summary["raw_max_error_m"], 3), "m", None,
              "70 % brighter at t = 4 s: the lagging threshold passes a floor patch as a disc"),
        Entry("lighting step: largest error of our pattern-fit detector", None,
              round(summary["strict_max_error_m"], 4), "m", None, ""),
        Entry("lighting step: largest error of the gated Kalman estimate", None,
              round(summary["gated_max_error_m"], 4), "m", None,
              f"{summary['rejected']} fixes rejected by the chi2 gate; without the gate "
              f"{summary['ungated_max_error_m']:.3f} m"),
    ]
    return entries, cols, summary


def heliport_section(tables: Path = TABLES_5_6, cache: Path | None = None):
    """Table 2 (working space) and Tables 5-6 / 3 (precision) in the MuJoCo simulation;
    ``cache``: where the working-space tables of the same code are kept
    (:func:`~mpc_landing.heliport.study.workspace_table`)."""
    from ..heliport.mechanics import MechanicsParams
    from ..heliport.study import simulate_tables_5_6, table3, workspace_table

    params = MechanicsParams()
    ws = workspace_table(params, cache=cache)
    improved = workspace_table(params, sequence="improved", cache=cache)
    entries = [Entry(f"Table 2 working space at {r['yaw_deg']} deg (simulated)", r["thesis_mm"],
                     r["side_mm"], "mm", _relative(r["thesis_mm"], r["side_mm"], 0.10),
                     "MuJoCo, dimensions and frictions calibrated to Table 2 "
                     "(heliport/study.calibrate); tolerance 10 %") for r in ws]
    entries += [Entry(f"working space at {r['yaw_deg']} deg, our improved sequence (M 1)",
                      None, r["side_mm"], "mm", None,
                      f"thesis sequence: {w['side_mm']:.0f} mm")
                for r, w in zip(improved, ws)]
    placements = simulate_tables_5_6(tables, params)
    n_ok = sum(p.success for p in placements)
    entries.append(Entry("Tables 5-6: placements centred at the first attempt (simulated)",
                         32.0, float(n_ok), "of 32", n_ok == 32,
                         "the thesis lists 32 successful placements"))
    sim3 = table3(placements, simulated=True)
    thesis_std = {"foot 1 x": 8.0, "foot 1 y": 10.0, "foot 2 x": 10.0, "foot 2 y": 11.0}
    for key, st in sim3.items():
        entries.append(Entry(
            f"Table 3 {key} std (simulated centering)", thesis_std[key], round(st["std"], 1),
            "mm", abs(st["std"] - thesis_std[key]) <= 3.0,
            f"mean {st['mean']:.1f}, min {st['minimum']:.0f}, max {st['maximum']:.0f} mm; "
            "tolerance 3 mm (the sample std of 32 values scatters by ~1.3 mm); the spread "
            "is the base's clearance around the hull; servo backlash is not modelled"))
    return entries, ws, placements


STAGES = 9  # the sections below and the figures, for a progress display


def reproduce(out: Path | None = None, tables: Path = TABLES_5_6, progress=None,
              cache: Path | None = None) -> list[Entry]:
    """Recompute everything; write figures, ``reproduction.json`` and ``REPORT.md`` to
    ``out`` if given.  Returns the entries.  ``progress(text)`` is told each stage; ``cache``:
    a folder for the working-space tables of the same code (None: always recomputed)."""
    say = progress or (lambda text: None)
    say("identification (Sect. 4.2, Figs. 13-15)")
    ident_entries, ident = identification_section()
    say("LQ designs (Sect. 6.2, Figs. 18-19)")
    lq_entries, lq_resp, designs = lq_section()
    say("critical parameters and Takahashi PID (eq. 24-25, Fig. 17)")
    tk_entries, fig17, _ = takahashi_section()
    say("heuristic adaptive PID (Alg. 1)")
    adaptive = adaptive_section()
    say("self-tuning regulator (Alg. 2)")
    stc = stc_section()
    say("delay margins")
    delay = delay_section()
    say("lighting step (Fig. 27)")
    glitch_entries, glitch, _ = glitch_section()
    say("heliport: working space (Table 2) and Tables 5-6 in MuJoCo (the longest stage)")
    heli_entries, ws, placements = heliport_section(tables, cache)
    entries = (ident_entries + lq_entries + tk_entries + table3_section(tables) + delay[0]
               + glitch_entries + heli_entries)
    if out is not None:
        say("figures and REPORT.md")
        out.mkdir(parents=True, exist_ok=True)
        figs = figures(out, ident, lq_resp, fig17, adaptive, stc, delay, glitch,
                        (ws, placements))
        (out / "reproduction.json").write_text(json.dumps([asdict(e) for e in entries],
                                                          indent=1) + "\n")
        (out / "REPORT.md").write_text(report(entries, figs, designs))
    return entries
