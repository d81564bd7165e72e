"""Speed benchmarks (figures printed, never asserted in tests: the machine is shared).

``mpc_bench`` flies one closed-loop landing approach -- the truth plant over a pad driving at
0.5 m/s, descending from 2 m to 0.4 m with the field-of-view and cone constraints active -- with
three formulations of the *same* problem (same model, horizon, weights, constraints):

* ``mpc``: ours, the condensed move-blocked QP in one CasADi ``Function`` (daqp) called through
  ``Function.buffer()``; timed per ``LandingMPC.step`` (everything the controller does) and per
  QP call alone;
* ``osqp``: the plain sparse formulation (states and blocked inputs as variables, dynamics as
  equalities) solved by OSQP with warm start, updating only the vectors each step;
* ``do_mpc``: do-mpc (ipopt) on the same linear model and costs, without move blocking (do-mpc
  has none), the FOV and cone rows as soft nonlinear constraints.  Optional: reported missing
  when do-mpc is not installed (``pip install do-mpc``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .control.mpc import NU, NX, LandingMPC, LandingReference, LandingState, MPCSettings
from .world.plant import Command, PlantConfig, TruthPlant
from .world.platform import constant_velocity
from .units import wrap_angle


@dataclass(frozen=True)
class Timing:
    median_ms: float
    p99_ms: float
    steps: int

    @classmethod
    def of(cls, seconds) -> "Timing":
        s = np.asarray(seconds[1:]) * 1e3  # first step excluded
        return cls(float(np.median(s)), float(np.percentile(s, 99)), len(s))


def approach_states(mpc_like, steps: int, seed: int = 0):
    """Closed loop of ``mpc_like(state, reference) -> Command`` on the approach; yields per
    step the wall time of the call.  Returns ``(times, commands)``."""
    plant = TruthPlant(PlantConfig(seed=seed), position=(-1.0, 0.5, 2.0), yaw=0.2)
    pad = constant_velocity(0.5)
    times, cmds = [], []
    for k in range(steps):
        t = k * plant.config.dt
        s, p = plant.state, pad.state(t)
        state = LandingState(tilt=(s.pitch, s.roll), velocity_body=s.velocity_body,
                             rel_position=(s.position[0] - p.position[0],
                                           s.position[1] - p.position[1]), yaw=s.yaw,
                             vz=s.vz, height=s.position[2], yaw_rate=s.yaw_rate,
                             pad_velocity=p.velocity, yaw_offset=s.yaw - p.yaw)
        ref = LandingReference(height=max(0.4, 2.0 - 0.05 * t))
        t0 = time.perf_counter()
        cmd = mpc_like(state, ref)
        times.append(time.perf_counter() - t0)
        cmds.append(np.array(cmd, dtype=float))
        plant.step(cmd)
    return times, np.array(cmds)


class SparseOSQP:
    """The same QP as :class:`LandingMPC`, sparse (states as variables), solved by OSQP."""

    def __init__(self, mpc: LandingMPC):
        import osqp

        self.mpc = mpc
        s = mpc.settings
        N, nb = s.steps, mpc.n_blocks
        F, G = mpc.F, mpc.G
        from .control.mpc_qp import _weights, lq_gains

        Q, R = _weights(s)
        _, P = lq_gains(s, F, G)
        nxv, nuv = N * NX, nb * NU
        n = nxv + nuv + 2
        self.N, self.nb, self.n = N, nb, n
        blocks = s.move_blocks
        blk = np.repeat(np.arange(nb), blocks)  # block index of each step
        Qs = [Q] * (N - 1) + [P]
        Pm = sp.block_diag([sp.csc_matrix(q) for q in Qs] +
                           [sp.csc_matrix(np.kron(np.diag(blocks), R))] +
                           [sp.csc_matrix(s.slack_weight * np.eye(2))], format="csc")
        self.Pm = 2.0 * Pm
        # Dynamics: x_{k+1} - F x_k - G u_blk(k) = E w_k  (k = 0: F x_0 on the right side).
        Aeq = sp.lil_matrix((nxv, n))
        for k in range(N):
            Aeq[k * NX:(k + 1) * NX, k * NX:(k + 1) * NX] = np.eye(NX)
            if k > 0:
                Aeq[k * NX:(k + 1) * NX, (k - 1) * NX:k * NX] = -F
            j = blk[k]
            Aeq[k * NX:(k + 1) * NX, nxv + j * NU:nxv + (j + 1) * NU] = -G
        # FOV / cone rows on the states, as in LandingMPC (same selection S).
        S = mpc._S
        m = S.shape[0]
        Ain = sp.lil_matrix((m, n))
        Ain[:, :nxv] = S
        slack_cols = np.array(mpc._A[:, -2:] != 0)
        for i in range(m):
            Ain[i, nxv + nuv + int(np.argmax(slack_cols[i]))] = -1.0
        Abox = sp.eye(n, format="csc")[nxv:]
        self.A = sp.vstack([Aeq.tocsc(), Ain.tocsc(), Abox], format="csc")
        self.m_eq, self.m_in = nxv, m
        self.lim = np.tile([s.tilt_max, s.tilt_max, s.vz_max, s.yaw_rate_max], nb)
        self.c_row = np.array([-s.fov_margin if mpc._A[i, -2] != 0 else s.cone_radius
                               for i in range(m)])
        self.Q, self.R, self.P = Q, R, P
        self.Ts = s.Ts
        self.kx, self.ky = mpc.steady_tilt_per_speed()
        self.blocks = np.array(blocks)
        self.prob = osqp.OSQP()
        l, u, q = self._vectors(np.zeros(NX), np.zeros(2), 0.0, 1.0, 0.0, (1.0, 1.0))
        self.prob.setup(self.Pm, q, self.A, l, u, verbose=False, warm_start=True,
                        eps_abs=1e-6, eps_rel=1e-6, polish=False)

    def _vectors(self, x0, vp, rp, href, yref, enable):
        N, F, E = self.N, self.mpc.F, self.mpc.E
        k = np.arange(N + 1)
        ang = rp * self.Ts * k
        vx = np.cos(ang) * vp[0] - np.sin(ang) * vp[1]
        vy = np.sin(ang) * vp[0] + np.cos(ang) * vp[1]
        w = np.column_stack([vx[:N], vy[:N], np.full(N, rp)])
        beq = (w @ E.T).ravel()
        beq[:NX] += F @ x0
        xr = np.zeros((N, NX))
        xr[:, 0], xr[:, 1] = self.kx * vx[1:], vx[1:]
        xr[:, 3], xr[:, 4] = self.ky * vy[1:], vy[1:]
        xr[:, 7], xr[:, 8], xr[:, 9] = href, rp, yref
        Qs = [self.Q] * (N - 1) + [self.P]
        qx = -2.0 * np.concatenate([Qs[i] @ xr[i] for i in range(N)])
        ur = np.array([self.kx * vp[0], self.ky * vp[1], 0.0, rp])  # rp = 0 on this run
        qu = -2.0 * np.concatenate([b * (self.R @ ur) for b in self.blocks])
        q = np.concatenate([qx, qu, [self.mpc.settings.slack_linear] * 2])
        fam_fov = self.mpc._A[:, -2] != 0
        relax = np.where(fam_fov, (1 - enable[0]) * 1e6, (1 - enable[1]) * 1e6)
        l = np.concatenate([beq, np.full(self.m_in, -np.inf), -self.lim, [0.0, 0.0]])
        u = np.concatenate([beq, self.c_row + relax, self.lim, [np.inf, np.inf]])
        return l, u, q

    def __call__(self, state: LandingState, ref: LandingReference) -> Command:
        x0 = self.mpc.frame_state(state)
        c, s = math.cos(state.yaw), math.sin(state.yaw)
        vp = (c * state.pad_velocity[0] + s * state.pad_velocity[1],
              -s * state.pad_velocity[0] + c * state.pad_velocity[1])
        yref = x0[9] + float(wrap_angle(ref.yaw_offset - x0[9]))
        l, u, q = self._vectors(x0, vp, state.pad_yaw_rate, ref.height, yref,
                                (float(ref.fov), float(ref.cone)))
        self.prob.update(q=q, l=l, u=u)
        res = self.prob.solve()
        u0 = res.x[self.N * NX:self.N * NX + NU]
        u0 = np.clip(u0, -self.lim[:NU], self.lim[:NU])
        return Command(*map(float, u0))


def _do_mpc_controller(mpc: LandingMPC):
    """do-mpc (ipopt) on the same problem, without move blocking; None if not installed."""
    try:
        import do_mpc
    except ImportError:
        return None
    import casadi as ca

    from .control.mpc_qp import _weights, lq_gains

    s = mpc.settings
    Q, R = _weights(s)
    _, P = lq_gains(s, mpc.F, mpc.G)
    model = do_mpc.model.Model("discrete")
    x = model.set_variable("_x", "x", (NX, 1))
    u = model.set_variable("_u", "u", (NU, 1))
    w = model.set_variable("_tvp", "w", (3, 1))
    xr = model.set_variable("_tvp", "xr", (NX, 1))
    ur = model.set_variable("_tvp", "ur", (NU, 1))
    model.set_rhs("x", ca.mtimes(ca.DM(mpc.F), x) + ca.mtimes(ca.DM(mpc.G), u)
                  + ca.mtimes(ca.DM(mpc.E), w))
    model.setup()
    ctl = do_mpc.controller.MPC(model)
    ctl.settings.n_horizon = s.steps
    ctl.settings.t_step = s.Ts
    ctl.settings.store_full_solution = False
    ctl.settings.supress_ipopt_output()
    dx = x - xr
    du = u - ur
    ctl.set_objective(lterm=ca.mtimes([dx.T, ca.DM(Q), dx]) + ca.mtimes([du.T, ca.DM(R), du]),
                      mterm=ca.mtimes([dx.T, ca.DM(P), dx]))
    ctl.set_rterm(u=np.zeros(NU))
    lim = [s.tilt_max, s.tilt_max, s.vz_max, s.yaw_rate_max]
    ctl.bounds["lower", "_u", "u"] = -np.array(lim)
    ctl.bounds["upper", "_u", "u"] = np.array(lim)
    for ax, half in ((2, s.fov_half_angles[0]), (5, s.fov_half_angles[1])):
        for sign in (1, -1):
            ctl.set_nl_cons(f"fov{ax}{sign}", sign * x[ax] - math.tan(half) * x[7],
                            ub=-s.fov_margin,
                            soft_constraint=True, penalty_term_cons=s.slack_linear)
            ctl.set_nl_cons(f"cone{ax}{sign}", sign * x[ax] - s.cone_slope * x[7],
                            ub=s.cone_radius, soft_constraint=True,
                            penalty_term_cons=s.slack_linear)
    tvp = ctl.get_tvp_template()
    current = {"w": np.zeros(3), "xr": np.zeros(NX), "ur": np.zeros(NU)}

    def tvp_fun(t_now):
        for k in range(s.steps + 1):
            tvp["_tvp", k, "w"] = current["w"]
            tvp["_tvp", k, "xr"] = current["xr"]
            tvp["_tvp", k, "ur"] = current["ur"]
        return tvp

    ctl.set_tvp_fun(tvp_fun)
    ctl.setup()
    kx, ky = mpc.steady_tilt_per_speed()
    initialised = [False]

    def step(state: LandingState, ref: LandingReference) -> Command:
        x0 = mpc.frame_state(state)
        c, sn = math.cos(state.yaw), math.sin(state.yaw)
        vx = c * state.pad_velocity[0] + sn * state.pad_velocity[1]
        vy = -sn * state.pad_velocity[0] + c * state.pad_velocity[1]
        current["w"] = np.array([vx, vy, 0.0])
        current["xr"] = np.array([kx * vx, vx, 0, ky * vy, vy, 0, 0, ref.height, 0,
                                  x0[9] + wrap_angle(ref.yaw_offset - x0[9])])
        current["ur"] = np.array([kx * vx, ky * vy, 0.0, 0.0])
        if not initialised[0]:
            ctl.x0 = x0
            ctl.set_initial_guess()
            initialised[0] = True
        u0 = np.ravel(ctl.make_step(x0.reshape(-1, 1)))
        return Command(*map(float, u0))

    return step


def mpc_bench(steps: int = 1200, do_mpc_steps: int | None = None, seed: int = 0,
              progress=None) -> dict:
    """Closed-loop per-step solve times of the three formulations (see module docstring);
    ``progress(text)`` is told each one as it starts."""
    say = progress or (lambda text: None)
    settings = MPCSettings()
    mpc = LandingMPC(settings)
    qp_times = []

    def ours(state, ref):
        cmd = mpc.step(0.0, state, ref)
        qp_times.append(mpc.diagnostics.solve_time)
        return cmd

    say(f"ours (CasADi, {settings.qp_solver}), {steps} closed-loop steps")
    t_ours, u_ours = approach_states(ours, steps, seed)
    out = {"mpc": Timing.of(t_ours).__dict__, "mpc_qp_call": Timing.of(qp_times).__dict__,
           "problem": {"horizon_s": settings.horizon, "steps": settings.steps,
                       "blocks": list(settings.move_blocks),
                       "variables": mpc._n, "constraint_rows": mpc._m,
                       "solver": settings.qp_solver}}
    try:
        osqp_ctl = SparseOSQP(LandingMPC(settings))
    except ImportError:
        out["osqp"] = {"missing": "osqp is not installed (pip install osqp)"}
    else:
        say(f"OSQP on the same QP, {steps} steps")
        t_osqp, u_osqp = approach_states(osqp_ctl, steps, seed)
        out["osqp"] = Timing.of(t_osqp).__dict__
        out["osqp"]["max_abs_du_first_step"] = float(np.max(np.abs(u_osqp[0] - u_ours[0])))
    dm = _do_mpc_controller(LandingMPC(settings))
    if dm is None:
        out["do_mpc"] = {"missing": "do-mpc is not installed (pip install do-mpc)"}
    else:
        say(f"do-mpc (IPOPT) on the same problem, {do_mpc_steps or steps} steps (the slowest)")
        t_dm, _ = approach_states(dm, do_mpc_steps or steps, seed)
        out["do_mpc"] = Timing.of(t_dm).__dict__
    for key in ("osqp", "do_mpc"):
        if "median_ms" in out[key]:
            out[key]["ratio_to_mpc"] = out[key]["median_ms"] / out["mpc"]["median_ms"]
    return out


def vision_bench(frames: int = 480, seed: int = 0, progress=None) -> dict:
    """Each detector against OpenCV's ArUco detector with its default parameters, side by
    side on the same frames: landings (3 m -> 0.3 m, 40 frames each) over the real
    photographs (:mod:`.vision.photos`).  Each detector keeps its state along a landing (it
    looks first where the pad was); the frames where it searched the whole frame (the first,
    and those after a miss or with a large pad) are reported apart.  Median and p99 ms."""
    import os
    import platform

    import cv2

    from .vision import photos
    from .vision.detect import DETECTORS

    say = progress or (lambda text: None)
    say(f"composing {40 * max(1, -(-frames // 40))} frames over the real photographs")
    landings = [photos.descent(np.random.default_rng([seed, i]), 40,
                               photo=photos.PHOTOS[i % len(photos.PHOTOS)])
                for i in range(max(1, -(-frames // 40)))]
    aruco = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50),
                                    cv2.aruco.DetectorParameters())
    times = {name: [] for name in ("aruco_default", *DETECTORS)}
    whole = {name: [] for name in DETECTORS}
    found = {name: 0 for name in DETECTORS}
    in_view = 0
    say(f"timing OpenCV ArUco and both detectors on {sum(map(len, landings))} frames")
    for frames_ in landings:
        dets = {name: D() for name, D in DETECTORS.items()}
        for f in frames_:  # in turn on each frame, each with the frame in cache (a frame
            # just decoded is), so none pays the others' memory loads
            cv2.mean(f.image)
            t0 = time.perf_counter()
            aruco.detectMarkers(f.image)
            times["aruco_default"].append(time.perf_counter() - t0)
            in_view += f.pad_in_view
            for name, det in dets.items():
                tracked = det.tracking
                cv2.mean(f.image)
                t0 = time.perf_counter()
                fix = det.detect(f.image)
                times[name].append(time.perf_counter() - t0)
                whole[name].append(not tracked)
                found[name] += fix is not None and f.pad_in_view
    ms = {k: np.asarray(v) * 1e3 for k, v in times.items()}
    base = float(np.median(ms["aruco_default"]))
    out = {"aruco_default": {"median_ms": base,
                             "p99_ms": float(np.percentile(ms["aruco_default"], 99))}}
    for name in DETECTORS:
        t, w = ms[name], np.asarray(whole[name])
        out[name] = {"median_ms": float(np.median(t)), "p99_ms": float(np.percentile(t, 99)),
                     "whole_frame_share": float(w.mean()),
                     "whole_frame_median_ms": float(np.median(t[w])) if w.any() else None,
                     "window_median_ms": float(np.median(t[~w])) if (~w).any() else None,
                     "found": found[name] / max(in_view, 1),
                     "speed_vs_aruco_default": base / float(np.median(t))}
    out["frames"] = {"landings": len(landings), "frames": sum(map(len, landings)),
                     "pad_centre_in_view": in_view, "size": "640x360",
                     "machine": f"{platform.machine()}, {os.cpu_count()} cpus, "
                                f"{platform.processor() or platform.platform()}, OpenCV "
                                f"{cv2.__version__} ({cv2.getNumThreads()} threads)"}
    return out


def estimator_bench(steps: int = 5000, seed: int = 0) -> dict:
    """Microseconds per predict and per camera update of :class:`PadEstimator`, and per
    navdata update of the wind filter."""
    from .onboard.estimation import Measurement, PadEstimator

    rng = np.random.default_rng(seed)
    est = PadEstimator()
    tp, tu = [], []
    dt = 1 / 30
    for k in range(1, steps + 1):
        t = k * dt
        v = (0.1 * rng.normal(), 0.1 * rng.normal())
        t0 = time.perf_counter()
        est.predict(t, v, 0.01)
        tp.append(time.perf_counter() - t0)
        m = Measurement(t, np.array([0.2, -0.1]) + 0.02 * rng.normal(size=2),
                        np.eye(2) * 4e-4, 0.1 + 0.01 * rng.normal(), 1e-4)
        t0 = time.perf_counter()
        est.update_camera(m)
        tu.append(time.perf_counter() - t0)
    # late fixes (3 steps = 100 ms) exercise the replay
    tl = []
    for k in range(steps + 1, 2 * steps + 1):
        t = k * dt
        est.predict(t, (0.0, 0.0), 0.0)
        m = Measurement(t - 3 * dt, np.array([0.2, -0.1]) + 0.02 * rng.normal(size=2),
                        np.eye(2) * 4e-4)
        t0 = time.perf_counter()
        est.update_camera(m)
        tl.append(time.perf_counter() - t0)
    # the wind filter (the MPC's lander runs it every step): a turning drone with the
    # accelerometer
    from .onboard.wind import WindEstimator
    from .messages import Navdata

    wind, tw = WindEstimator(), []
    for k in range(steps):
        n = rng.normal(size=4)
        nav = Navdata(k * dt, 0.02 + 0.002 * n[0], -0.01, 0.3 + 0.01 * k,
                      (0.2 + 0.03 * n[1], -0.1 + 0.03 * n[2]), 0.0, 1.0,
                      accel_body=(0.1 * n[3], 0.05))
        t0 = time.perf_counter()
        wind.update(nav)
        tw.append(time.perf_counter() - t0)
    us = lambda ts: {"median_us": float(np.median(ts[1:]) * 1e6),  # noqa: E731
                     "p99_us": float(np.percentile(ts[1:], 99) * 1e6)}
    return {"predict": us(tp), "update": us(tu), "update_late_100ms": us(tl),
            "wind_update": us(tw)}


def loop_bench_setup(seconds: float = 60.0):
    """The benchmark's scenario (the driving robot, ``seconds`` long) and sequencer settings
    (held in APPROACH for the whole time)."""
    from dataclasses import replace as _replace

    from .world.scenario import Scenario
    from .onboard.sequencer import SequencerSettings, State

    base = SequencerSettings()
    return (_replace(Scenario.load("moving"), duration=seconds),
            _replace(base, approach_radius=0.0, max_retries=1000).with_timeout(State.APPROACH,
                                                                               math.inf))


def loop_bench(seconds: float = 60.0, seed: int = 0, repeats: int = 5, progress=None) -> dict:
    """Simulated seconds per wall second of a landing on the driving robot (model camera,
    in-process heliport, the centering surrogate), with the MPC and with LQ (K3 = 1).  The
    sequencer is held in APPROACH (tracking the driving pad at approach height with the camera,
    the filter and the field-of-view constraint: the costliest phase) so that every run
    simulates ``seconds``.  Each controller flies ``repeats`` times (the same seeded run);
    the median and the best wall time are reported (this machine is shared)."""
    from .trials.simulated import run_landing

    say = progress or (lambda text: None)
    sc, hold = loop_bench_setup(seconds)
    out = {}
    for ctl in ("mpc", "lqr-k3"):
        say(f"{ctl}: {repeats + 1} runs of {seconds:g} simulated s (the first a warm-up)")
        # warm up (one untimed run): imports, OpenCV and CasADi start-up, the MPC's problem,
        # the processor's caches and clock
        run_landing(sc, ctl, seed, mechanics="surrogate", sequencer=hold)
        walls = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            r = run_landing(sc, ctl, seed, mechanics="surrogate", sequencer=hold)
            walls.append(time.perf_counter() - t0)
        wall = float(np.median(walls))
        out[ctl] = {"simulated_s": r.duration_s, "steps": len(r.t), "repeats": repeats,
                    "wall_s": wall, "wall_best_s": min(walls),
                    "us_per_step": 1e6 * wall / len(r.t),
                    "realtime_factor": r.duration_s / wall,
                    "realtime_factor_best": r.duration_s / min(walls)}
    return out
