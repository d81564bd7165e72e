"""The closed loop: truth plant + ground robot + camera + estimator + controller + sequencer +
heliport + centering physics -- the same short loop whatever is simulated.

Per plant step (``dt`` = 33 ms)::

    pad   = robot.state(t);  contact of the state the last step reached
    fixes = camera(t, truth) -> (late) estimator.update_camera
    estimator.predict(t, navdata velocity, yaw rate)
    out   = sequencer.step(t, inputs from estimator, navdata, heliport replies)
    reply = heliport.<request>()                     (model, or the firmware through pyserial)
    cmd   = controller.step(t, state, reference)     (MPC by default)
    nav   = plant.step(cmd)

At touchdown the centering physics (MuJoCo, :mod:`mpc_landing.heliport.mechanics`) takes the
touchdown pose on the pad; a jam (the hull not centred) holds a flap short of closed in the
heliport model, so ``S`` keeps answering ``B`` -- the sequencer then times out instead of
claiming success.  (The real firmware reports commanded, not measured, flap positions: a
jam cannot be seen through it; see the issue note.)
"""

from __future__ import annotations

import math
import time
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from .control.mpc import LandingMPC, LandingReference, LandingState, MPCSettings
from .onboard.estimation import EstimatorSettings, PadEstimator, fix_to_measurement
from .heliport.client import HeliportError
from .heliport.emulator import FirmwareModel
from .heliport.mechanics import MechanicsParams, centre
from .sim.plant import Command, PlantConfig, TruthPlant
from .sim.platform import ConstantTurn, constant_velocity, standing
from .onboard.sequencer import Inputs, Sequencer, SequencerSettings, State, workspace_half_side
from .units import wrap_angle
from .vision.camera import AR_DRONE2_BOTTOM, Pose
from .vision.fixmodel import CameraFixModel, FixModelParams

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
PAD_HEIGHT = 0.35  # m, the pad's top above the floor (the robot)
PAD_BASE = MechanicsParams().base  # m


class ScenarioError(ValueError):
    """A scenario file that cannot be used."""


@dataclass(frozen=True)
class Scenario:
    """A landing scenario (``experiments/*.toml``)."""

    name: str = "static"
    duration: float = 90.0  # s, hard limit of the simulation
    robot: str = "standing"  # "standing", "constant_velocity", "turn"
    robot_speed: float = 0.0  # m/s
    robot_yaw_rate: float = 0.0  # rad/s (turn)
    robot_heading: float = 0.0  # rad
    start: tuple[float, float, float] = (-1.0, 0.6, 0.4)  # m, drone world position (z: floor)
    start_yaw: float = 0.4  # rad
    pad_yaw: float = 0.0  # rad, the robot's initial heading of the pad's x axis
    command_delay: float = 0.1  # s
    measurement_delay: float = 0.033  # s (navdata)
    attitude_noise: float = 0.002  # rad
    velocity_noise: float = 0.03  # m/s
    altitude_noise: float = 0.01  # m
    turbulence: float = 0.05  # m/s^2
    camera_latency: float = 0.075  # s
    camera_outliers: float = 0.01  # probability
    blackout: tuple[float, float] | None = None  # (from, to) heights (m) with no fixes

    @classmethod
    def load(cls, name_or_path: str) -> "Scenario":
        path = Path(name_or_path)
        if not path.suffix:
            path = EXPERIMENTS / f"{name_or_path}.toml"
        if not path.is_file():
            known = ", ".join(sorted(p.stem for p in EXPERIMENTS.glob("*.toml")))
            raise ScenarioError(f"scenario {name_or_path!r} not found (known: {known})")
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
        names = {f.name for f in fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ScenarioError(f"{path}: unknown field(s) {', '.join(sorted(unknown))}")
        for k in ("start", "blackout"):
            if k in data and data[k] is not None:
                data[k] = tuple(float(v) for v in data[k])
        return cls(**data)

    def robot_profile(self):
        if self.robot == "standing":
            return standing((0.0, 0.0), self.pad_yaw)
        if self.robot == "constant_velocity":
            return constant_velocity(self.robot_speed, (0.0, 0.0), self.robot_heading)
        if self.robot == "turn":
            return ConstantTurn(self.robot_speed, self.robot_yaw_rate, (0.0, 0.0),
                                self.robot_heading)
        raise ScenarioError(f"robot: unknown motion {self.robot!r}")


class ModelHeliport:
    """The in-process firmware model behind the driver's interface; time advances with the
    simulation.  ``stuck_flap`` holds one flap (0..3) short of closed (a jam)."""

    def __init__(self):
        self.fw = FirmwareModel()
        self.fw.settle()
        self.stuck_flap: int | None = None
        self.silent = False

    def advance(self, dt: float) -> None:
        self.fw.advance(dt)
        if self.stuck_flap is not None:
            i = self.stuck_flap
            self.fw.pos[i] = min(self.fw.pos[i], 1800)

    def _ask(self, data: bytes, n: int) -> bytes:
        if self.silent:
            raise HeliportError(f"heliport did not answer {data.decode()} (silent)")
        self.fw.write(data)
        return self.fw.read()[:n]

    def status(self) -> str:
        return self._ask(b"S", 1).decode()

    def positions(self) -> tuple[int, ...]:
        return tuple(self._ask(b"P", 4))

    def open(self) -> None:
        if self.silent:
            return
        self.fw.write(b"O")

    def close(self) -> None:
        if self.silent:
            return
        self.fw.write(b"C")


class FirmwareHeliport:
    """The firmware on the simulated MCU through the real driver.  The MCU lives in wall time
    (``speed`` x real time), so the loop is paced to it: simulated time never runs ahead of
    ``speed`` x the wall time elapsed."""

    def __init__(self, client, speed: float):
        self.client, self.speed = client, speed
        self._t = 0.0
        self._wall0 = time.monotonic()

    def advance(self, dt: float) -> None:
        self._t += dt
        ahead = self._t / self.speed - (time.monotonic() - self._wall0)
        if ahead > 0:
            time.sleep(ahead)

    def status(self) -> str:
        return self.client.status().letter

    def positions(self) -> tuple[int, ...]:
        return self.client.positions()

    def open(self) -> None:
        self.client.open()

    def close(self) -> None:
        self.client.close()


@dataclass
class LandingResult:
    """Time series, transitions and outcome of one landing."""

    scenario: str
    controller: str
    t: np.ndarray
    drone: np.ndarray  # (n, 3) world position
    pad: np.ndarray  # (n, 2)
    rel_est: np.ndarray  # (n, 2) estimated drone - pad
    tilt: np.ndarray  # (n, 2) pitch, roll commanded
    height: np.ndarray  # (n,) above the pad
    states: list  # (t, state, reason)
    success: bool
    centered: bool
    touchdown_error_m: float | None
    yaw_offset_deg: float | None
    duration_s: float
    failure: str | None
    tilt_max: float = math.radians(12.0)

    def summary(self) -> dict:
        return {"success": self.success, "centered": self.centered,
                "touchdown_error_m": self.touchdown_error_m,
                "yaw_offset_deg": self.yaw_offset_deg, "duration_s": self.duration_s,
                "failure": self.failure,
                "events": [{"t": round(t, 3), "state": s, "reason": r}
                           for t, s, r in self.states]}

    def to_dataframe(self):
        import pandas as pd

        return pd.DataFrame({"t": self.t, "x": self.drone[:, 0], "y": self.drone[:, 1],
                             "z": self.drone[:, 2], "pad_x": self.pad[:, 0],
                             "pad_y": self.pad[:, 1], "rel_est_x": self.rel_est[:, 0],
                             "rel_est_y": self.rel_est[:, 1], "pitch_cmd": self.tilt[:, 0],
                             "roll_cmd": self.tilt[:, 1], "height": self.height})

    def plot(self, path) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(2, 2, figsize=(11, 8))
        a = ax[0, 0]
        a.plot(self.pad[:, 0], self.pad[:, 1], "k-", label="pad")
        a.plot(self.drone[:, 0], self.drone[:, 1], "-", label="drone")
        a.set_aspect("equal", adjustable="datalim")
        a.set_title("top view (world, m)")
        a.legend(fontsize=8)
        a = ax[0, 1]
        a.plot(self.t, self.height)
        a.set_ylabel("height above the pad [m]")
        a = ax[1, 0]
        a.plot(self.t, np.degrees(self.tilt[:, 0]), label="pitch cmd")
        a.plot(self.t, np.degrees(self.tilt[:, 1]), label="roll cmd")
        for sg in (1, -1):
            a.axhline(sg * math.degrees(self.tilt_max), color="k", ls=":", lw=0.8)
        a.set_ylabel("tilt [deg]")
        a.legend(fontsize=8)
        a = ax[1, 1]
        order = [s.value for s in State]
        ts = [e[0] for e in self.states] + [self.duration_s]
        for i, (t0, s, _) in enumerate(self.states):
            a.barh(order.index(s), ts[i + 1] - t0, left=t0)
        a.set_yticks(range(len(order)), order, fontsize=7)
        a.set_xlabel("t [s]")
        a.set_title("state timeline")
        for a in ax.flat:
            if a is not ax[0, 0]:
                a.set_xlabel("t [s]")
        fig.suptitle(f"{self.scenario} / {self.controller}: "
                     f"{'centered' if self.centered else self.failure or 'not centered'}")
        fig.tight_layout()
        fig.savefig(path, dpi=100)
        plt.close(fig)


class RenderedCamera:
    """Rendered bottom-camera frames through the fiducial detector, for the loop: the same
    ``fix(t, drone, pad_xy, pad_yaw, pad_top)`` as :class:`CameraFixModel` (slow, but every
    fix comes from an image)."""

    def __init__(self, latency: float, rng: np.random.Generator, frame_rate: float = 15.0,
                 noise_std: float = 2.0):
        from .vision.detect import FiducialDetector

        self.params = replace(FixModelParams(), latency=latency, frame_rate=frame_rate)
        self.detector = FiducialDetector(AR_DRONE2_BOTTOM)
        self.rng, self.noise_std = rng, noise_std

    def fix(self, t, drone: Pose, pad_xy, pad_yaw: float, pad_top: float):
        from .vision.render import render

        h = drone.z - pad_top
        if not 0.05 < h < 5.0:
            return None
        # the drone's pose in the pad's frame (the renderer's)
        c, s = math.cos(pad_yaw), math.sin(pad_yaw)
        dx, dy = drone.x - pad_xy[0], drone.y - pad_xy[1]
        pose = Pose(c * dx + s * dy, -s * dx + c * dy, h, drone.roll, drone.pitch,
                    drone.yaw - pad_yaw)
        img = render(pose, pad_world=(float(pad_xy[0]), float(pad_xy[1]), pad_yaw),
                     noise_std=self.noise_std, rng=self.rng)
        fix = self.detector.detect(img, t)
        return None if fix is None else (t + self.params.latency, fix)


class _AxisPair:
    """A single-axis thesis controller on x (pitch) and y (roll), yaw-aligned frame, with P
    loops on height and yaw: the non-MPC controllers in the full loop.  They see the error
    state: the position relative to the pad and the velocity relative to the pad's estimated
    velocity (the thesis's camera gives relative positions; without the relative velocity a
    state feedback lags a pad at 0.5 m/s by ~1.7 m, out of the camera's view)."""

    def __init__(self, make_x, make_y, tilt_max: float):
        self.cx, self.cy = make_x(), make_y()
        self.tilt_max = tilt_max
        self.cx.reset(0.0, np.zeros(3), 0.0)
        self.cy.reset(0.0, np.zeros(3), 0.0)

    def step(self, t, st: LandingState, ref: LandingReference) -> Command:
        c, s = math.cos(st.yaw), math.sin(st.yaw)
        ex, ey = st.rel_position
        vpx, vpy = st.pad_velocity
        px = self.cx.step(t, (st.tilt[0], st.velocity_body[0] - (c * vpx + s * vpy),
                              c * ex + s * ey), 0.0)
        py = self.cy.step(t, (st.tilt[1], st.velocity_body[1] - (-s * vpx + c * vpy),
                              -s * ex + c * ey), 0.0)
        # (conditional expressions: a min/max pair costs 0.2 us, 30x these)
        lim = self.tilt_max
        px = lim if px > lim else -lim if px < -lim else px
        py = lim if py > lim else -lim if py < -lim else py
        vz = 1.2 * (ref.height - st.height)
        vz = 0.7 if vz > 0.7 else -0.7 if vz < -0.7 else vz
        r = 2.0 * wrap_angle(ref.yaw_offset - st.yaw_offset)
        r = 1.7 if r > 1.7 else -1.7 if r < -1.7 else r
        return Command(px, py, vz, r)


def make_controller(name: str, tilt_max: float, command_delay: float):
    """The landing controller by name (mpc, lqr, lqr-k3, pole, pid, adaptive, stc)."""
    from .thesis.compare import controllers
    from .control.lqr import STATE_FEEDBACK, si_controller, thesis_design

    if name == "mpc":
        return LandingMPC(MPCSettings(tilt_max=tilt_max, command_delay=command_delay))
    if name in STATE_FEEDBACK:
        g = thesis_design(name)
        return _AxisPair(lambda: si_controller(g, "x"), lambda: si_controller(g, "y"),
                         tilt_max)
    facs = controllers(tilt_max, command_delay)
    if name not in facs:
        raise ValueError(f"controller: unknown {name!r} (mpc, lqr, lqr-k3, pole, pid, "
                         "adaptive, stc)")
    # SISO controllers: the y axis (roll -> y) has the opposite sign in REP-103.
    return _AxisPair(facs[name], lambda: _mirrored(facs[name]()), tilt_max)


class _mirrored:
    """A SISO controller for the y axis: the same law on the negated axis."""

    def __init__(self, inner):
        self.inner = inner

    def reset(self, t, m, c=0.0):
        self.inner.reset(t, -np.asarray(m), -c)

    def step(self, t, m, r):
        return -self.inner.step(t, -np.asarray(m), -r)


def run_landing(scenario: Scenario, controller: str = "mpc", seed: int = 0,
                heliport=None, mechanics: str = "physics",
                sequencer: SequencerSettings = SequencerSettings(),
                camera: str = "model") -> LandingResult:
    """Fly one landing; ``heliport`` defaults to the in-process model; ``camera`` is the
    calibrated measurement model ("model") or rendered frames through the fiducial detector
    ("render")."""
    sc = scenario
    rng = np.random.default_rng(seed)
    plant_cfg = PlantConfig(command_delay=sc.command_delay,
                            measurement_delay=sc.measurement_delay,
                            attitude_noise=sc.attitude_noise, velocity_noise=sc.velocity_noise,
                            altitude_noise=sc.altitude_noise, turbulence_std=sc.turbulence,
                            seed=int(rng.integers(1 << 31)))
    plant = TruthPlant(plant_cfg, position=sc.start, yaw=sc.start_yaw)
    dt = plant_cfg.dt
    robot = sc.robot_profile()
    cam_rng = np.random.default_rng(int(rng.integers(1 << 31)))
    cam: CameraFixModel | RenderedCamera
    if camera == "model":
        cam = CameraFixModel(replace(FixModelParams(), latency=sc.camera_latency,
                                        outlier_rate=sc.camera_outliers), AR_DRONE2_BOTTOM,
                                cam_rng)
    elif camera == "render":
        cam = RenderedCamera(sc.camera_latency, cam_rng)
    else:
        raise ValueError(f"camera: 'model' or 'render', got {camera!r}")
    est = PadEstimator(EstimatorSettings())
    ctl = make_controller(controller, plant_cfg.tilt_max, sc.command_delay)
    seq = Sequencer(sequencer)
    link = heliport if heliport is not None else ModelHeliport()
    pending: list = []
    frame_period = 1.0 / cam.params.frame_rate
    next_frame = 0.0
    nav = plant.measure()
    replies: dict = {"status": None, "positions": None, "error": None}
    n = int(round(sc.duration / dt))
    T, D, PD, RE, TL, H = [], [], [], [], [], []
    on_ground, crashed = False, False
    touchdown = None
    centering = None
    # Cooperative prior: the robot reports where it is; the drone knows that to ~0.3 m.
    pad0 = robot.state(0.0)
    est.prior(0.0, pad0.position - np.asarray(sc.start[:2]) + rng.normal(0, 0.3, 2),
              pad0.velocity)
    seq.start(0.0)
    for k in range(n):
        t = k * dt
        pad = robot.state(t)
        s = plant.state
        px_, py_, pz_ = s.position
        # --- contact (the state the last step reached) ---------------------------------
        if k and not on_ground and pz_ <= PAD_HEIGHT:
            rx, ry = px_ - pad.position[0], py_ - pad.position[1]
            cp, sp = math.cos(pad.yaw), math.sin(pad.yaw)
            rel_pad = (cp * rx + sp * ry, -sp * rx + cp * ry)
            if max(abs(rel_pad[0]), abs(rel_pad[1])) < PAD_BASE / 2:
                on_ground = True
                yaw_off = wrap_angle(s.yaw - pad.yaw)
                touchdown = (rel_pad[0], rel_pad[1], yaw_off)
                if mechanics == "physics":
                    centering = centre(rel_pad[0], rel_pad[1], yaw_off).success
                else:
                    centering = max(map(abs, rel_pad)) <= workspace_half_side(yaw_off)
                if not centering and isinstance(link, ModelHeliport):
                    link.stuck_flap = 0  # a jammed hull holds a flap short of closed
            elif pz_ <= 0.0:
                crashed = True
                seq.fail(t - dt, "touched down off the pad")
                break
        h_pad = pz_ - PAD_HEIGHT
        # --- camera: frames at 15 fps, fixes arrive late --------------------------------
        if t >= next_frame - 1e-9 and not on_ground:
            next_frame += frame_period
            blocked = sc.blackout is not None and sc.blackout[0] >= h_pad >= sc.blackout[1]
            fx = None if blocked else cam.fix(
                t, Pose(px_, py_, pz_, s.roll, s.pitch, s.yaw), pad.position, pad.yaw,
                PAD_HEIGHT)
            if fx is not None:
                pending.append((fx[0], fx[1], nav))
        # --- estimator: odometry, then the fixes that have arrived ------------------------
        c, sn = math.cos(nav.yaw), math.sin(nav.yaw)
        vb = nav.velocity_body
        est.predict(t, (c * vb[0] - sn * vb[1], sn * vb[0] + c * vb[1]), s.yaw_rate)
        ready = [p for p in pending if p[0] <= t] if pending else ()
        if ready:
            pending = [p for p in pending if p[0] > t]
        for _, fix, nv in ready:
            m = fix_to_measurement(fix, AR_DRONE2_BOTTOM, max(nv.altitude - PAD_HEIGHT, 0.05),
                                   nv.roll, nv.pitch, nv.yaw)
            est.update_camera(m)
        # --- sequencer ---------------------------------------------------------------------
        x_est = est.mean
        a, b, c2 = est.position_cov
        lam = 0.5 * (a + c2) + math.sqrt(0.25 * (a - c2) ** 2 + b * b)  # largest eigenvalue
        inp = Inputs(nav.altitude - PAD_HEIGHT,  # (positional: the loop's hot path)
                     est.status == "tracking" or (seq.state == State.FINAL),  # tracking
                     (-x_est[0], -x_est[1]), math.sqrt(max(lam, 0.0)),  # rel, rel_std
                     wrap_angle(-x_est[4]),  # yaw_offset
                     on_ground, plant.battery_gain(), replies["status"], replies["positions"],
                     replies["error"])
        out = seq.step(t, inp)
        # --- heliport ----------------------------------------------------------------------
        link.advance(dt)
        if out.heliport is not None:
            try:
                if out.heliport == "open":
                    link.open()
                    replies["status"] = None
                elif out.heliport == "close":
                    link.close()
                    replies.update(status=None, positions=None)
                elif out.heliport == "status":
                    replies["status"] = link.status()
                elif out.heliport == "positions":
                    replies["positions"] = link.positions()
            except HeliportError as exc:
                replies["error"] = str(exc)
        # --- record ------------------------------------------------------------------------
        T.append(t)
        D.append(s.position)
        PD.append(pad.position)
        RE.append(inp.rel)
        H.append(h_pad)
        if seq.done:
            TL.append((0.0, 0.0))
            break
        # --- controller and plant ----------------------------------------------------------
        if on_ground:
            TL.append((0.0, 0.0))
            continue
        if out.mode == "track" and (inp.tracking or est.initialised):
            rel = (inp.rel[0] - out.offset[0], inp.rel[1] - out.offset[1])
            # tilt, velocity_body, rel_position, yaw, vz, height, yaw_rate, pad_velocity,
            # pad_yaw_rate, yaw_offset (positional: the hot path)
            st = LandingState((nav.pitch, nav.roll), vb, rel, nav.yaw, nav.vz, inp.height,
                              s.yaw_rate, (x_est[2], x_est[3]), x_est[5], inp.yaw_offset)
            cmd = ctl.step(t, st, LandingReference(out.height_ref, out.yaw_offset_ref,
                                                   out.fov, out.cone))
        elif out.mode == "land":
            cmd = Command(0.0, 0.0, -0.7, 0.0)
        else:  # climb / hover on the drone's own loops
            cmd = Command(0.0, 0.0, min(max(1.2 * (out.height_ref - inp.height), -0.7), 0.7),
                          0.0)
        TL.append((cmd.pitch, cmd.roll))
        nav = plant.step(cmd)
    success = seq.state == State.DONE
    err = yaw_deg = None
    if touchdown is not None:
        err = float(math.hypot(touchdown[0], touchdown[1]))
        q = math.pi / 2
        yaw_deg = float(math.degrees((touchdown[2] + q / 2) % q - q / 2))
    while len(TL) < len(T):
        TL.append((0.0, 0.0))
    return LandingResult(sc.name, controller, np.array(T), np.array(D), np.array(PD),
                         np.array(RE), np.array(TL), np.array(H),
                         [(e.t, e.state.value, e.reason) for e in seq.events], success,
                         bool(success and centering), err, yaw_deg,
                         float(T[-1]) if T else 0.0,
                         None if success else (seq.failure or ("crashed" if crashed else
                                                              "did not finish")),
                         plant_cfg.tilt_max)


def seed_study(scenario: Scenario, controller: str, seeds: int, **kw) -> dict:
    """``seeds`` landings (seeds 0..N-1): success and centering counts, touchdown errors."""
    rs = [run_landing(scenario, controller, seed, **kw) for seed in range(seeds)]
    errs = [r.touchdown_error_m for r in rs if r.touchdown_error_m is not None]
    return {"scenario": scenario.name, "controller": controller, "seeds": seeds,
            "success": sum(r.success for r in rs), "centered": sum(r.centered for r in rs),
            "touchdowns": len(errs),
            "touchdown_error_median_m": float(np.median(errs)) if errs else None,
            "touchdown_error_worst_m": float(np.max(errs)) if errs else None,
            "failures": sorted({r.failure for r in rs if r.failure})}
