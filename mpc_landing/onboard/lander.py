"""The lander: the part that flies, the same in a simulation and in a live trial.

One call per control period, ``Lander.step(t, sensors) -> Decision``.  ``sensors`` holds only
what a real drone has (DESIGN.md): the latest navdata, the camera fixes that arrived, the
robot's odometry messages that arrived, and the heliport's last replies.  The lander keeps a
short navdata history to cast each (late) fix with the attitude and height of its frame, feeds
the pad filter, steps the sequencer and the controller, and returns the command, the heliport
request and the sequencer's new events.  It imports neither the links nor the world.

Two modes (``LanderSettings.mode``): "offboard", the lander's controller flies (the command is
a :class:`~mpc_landing.messages.Command`); "target", the autopilot's own precision landing
flies and the lander tracks the pad and says where it is (a
:class:`~mpc_landing.messages.TargetSetpoint`, sent while the estimate's 1-sigma is below
``target_std``), the sequencer in its target mode judging the touchdown and the centering.
"""

from __future__ import annotations

import math
from math import isfinite
from collections import deque
from dataclasses import dataclass, field, replace

from ..control.base import LandingReference, LandingState
from ..control.registry import landing_controller, spec
from ..heliport.workspace import PAD_HEIGHT
from ..units import body_to_world, wrap_angle
from ..messages import Command, ControlState, Decision, Navdata, Sensors, TargetSetpoint
from ..model import AR_DRONE, VehicleModel
from ..vision.camera import AR_DRONE2_BOTTOM, CameraModel
from .height import HeightFilter
from .estimation import EstimatorSettings, PadEstimator, fix_to_measurement
from .latency import LatencySearch
from .sequencer import Inputs, Sequencer, SequencerSettings, State
from .wind import WindEstimator, WindSettings


_LANDED = ControlState.LANDED  # (an Enum member read costs ~70 ns; every step reads it)
MODES = ("offboard", "target")
# target mode: what the autopilot is asked to do in each sequencer state (else "land")
_TARGET_ACTIONS = {State.IDLE: "hold", State.TAKEOFF: "hold", State.OPEN: "hold",
                   State.ALIGN: "turn"}

@dataclass(frozen=True)
class LanderSettings:
    """The lander's configuration (SI)."""

    controller: str = "mpc"  # a registered controller (control.registry)
    pad_height: float = PAD_HEIGHT  # m, the pad's top above the floor, [0, 5)
    tilt_max: float = math.radians(12.0)  # rad, the drone's configured tilt limit, (0, 0.52]
    command_delay: float = 0.1  # s, the command link's latency the controllers model, [0, 1]
    climb_gain: float = 1.2  # 1/s, vertical speed per m of height error outside "track"
    vz_max: float = 0.7  # m/s, |vertical speed| outside "track"
    land_vz: float = 0.7  # m/s, sink rate of "land" (motors off at contact)
    navdata_history: float = 2.0  # s kept to cast late fixes, > the largest camera latency
    camera: CameraModel = AR_DRONE2_BOTTOM
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    wind: WindSettings = field(default_factory=WindSettings)
    sequencer: SequencerSettings = field(default_factory=SequencerSettings)
    mode: str = "offboard"  # "offboard" (the controller flies) or "target" (the autopilot)
    model: VehicleModel = AR_DRONE  # the vehicle's identified responses (the design model)
    # m, target mode: a pad estimate more uncertain (1-sigma) is not sent (the autopilot closes
    # on the target at altitude and sinks only within its acceptance radius: a coarse one helps)
    target_std: float = 1.5
    # m, target mode: in APPROACH the autopilot is asked to fly over the pad's estimate
    # ("goto") until the camera tracks the pad within this of the vehicle; only then to
    # land (ArduPilot's LAND sinks while it closes on the target: from an estimate that never
    # put the pad in the camera's narrow view it lands beside it)
    target_land_radius: float = 0.3
    # m, target mode: once landing, the autopilot is asked to fly over the estimate again only
    # when the pad is lost or this far off (PX4 starts its precision landing afresh on every
    # mode change: flipping at 0.3 m, it never descended in 120 s)
    target_leave_radius: float = 1.0
    # m above the pad the "goto" flies at: the camera sees +-1.0 x +-0.56 m of floor there, and
    # an autopilot's overshoot stays under the trial's 3 m ceiling (the search height, 2.7 m,
    # did not: 3.01 m)
    target_goto_height: float = 2.2
    # s, the camera's unmodelled extra latencies the lander chooses among, from the fixes
    # (onboard/latency.py; distinct, ascending, in [0, 2); empty: the configured latency is
    # taken as exact, as in a simulation, whose stamps are)
    latency_search: tuple[float, ...] = ()

    def __post_init__(self):
        spec(self.controller)  # a ValueError naming the known ones
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        checks = (("pad_height", 0 <= self.pad_height < 5, "in [0, 5) m"),
                  ("tilt_max", 0 < self.tilt_max <= 0.52, "in (0, 0.52] rad"),
                  ("command_delay", 0 <= self.command_delay <= 1, "in [0, 1] s"),
                  ("climb_gain", 0 < self.climb_gain < math.inf, "> 0 1/s"),
                  ("vz_max", 0 < self.vz_max <= 2, "in (0, 2] m/s"),
                  ("land_vz", 0 < self.land_vz <= 2, "in (0, 2] m/s"),
                  ("navdata_history", 0 < self.navdata_history < 60, "in (0, 60) s"),
                  ("target_std", 0 < self.target_std < math.inf, "finite and > 0 m"),
                  ("target_land_radius", 0 < self.target_land_radius <= 5, "in (0, 5] m"),
                  ("target_leave_radius", self.target_land_radius <= self.target_leave_radius
                   <= 10, "in [target_land_radius, 10] m"),
                  ("target_goto_height", 0.3 <= self.target_goto_height <= 10,
                   "in [0.3, 10] m"))
        for name, ok, what in checks:
            if not ok:
                raise ValueError(f"{name} must be {what}, got {getattr(self, name)!r}")
        if self.latency_search:
            LatencySearch(self.latency_search)  # (a ValueError naming what is wrong)
            if self.latency_search[-1] >= self.navdata_history:
                raise ValueError(f"latency_search must stay below navdata_history "
                                 f"({self.navdata_history} s), got {self.latency_search!r}")


class Lander:
    """Estimator, sequencer and controller behind ``step(t, sensors) -> Decision``."""

    def __init__(self, settings: LanderSettings = LanderSettings()):
        self.settings = s = settings
        est, m = s.estimator, s.model
        if m.odometry_bias_std > 0 and est.odometry_bias_std == 0:  # (the model's, unless
            # the estimator's settings give their own)
            est = replace(est, odometry_bias_std=m.odometry_bias_std,
                          odometry_bias_tau=m.odometry_bias_tau)
        self.estimator = PadEstimator(est)
        self._accelerometer = m.accelerometer  # (else the wind filter goes without it)
        # the air velocity, estimated for the controllers that use it (the offset-free MPC)
        wind = s.wind
        if m.odometry_bias_std > 0:  # (the odometry's own error is in its velocity too: PX4
            # SIH's EKF made a windless SITL's air velocity swing +-0.9 m/s in seconds)
            wind = replace(wind, velocity_std=math.hypot(wind.velocity_std, m.odometry_bias_std))
        self.wind = WindEstimator(wind, m.p) if spec(s.controller).uses_wind else None
        seq = s.sequencer if m.contact_height is None else \
            replace(s.sequencer, contact_height=m.contact_height)
        if m.touchdown_settle:
            seq = replace(seq, touchdown_settle=m.touchdown_settle)
        self.sequencer = Sequencer(seq, target=s.mode == "target")
        self._heading: float | None = None  # rad, target mode: the heading ALIGN turns to
        self._landing = False  # target mode: APPROACH asked the autopilot to land
        self.controller = landing_controller(s.controller, s.tilt_max, s.command_delay,
                                             s.model)
        # (t, navdata, x, y): x, y the drone's dead-reckoned world position (m)
        self._nav: deque[tuple[float, Navdata, float, float]] = deque()
        self.velocity = (0.0, 0.0)  # m/s, the drone's world velocity (the latest navdata)
        self.latency = LatencySearch(s.latency_search) if s.latency_search else None
        self._was_lost = False  # (the pad filter lost after a fix, at the last step)
        self.height = HeightFilter(m.altitude_std, m.vz_time_constant, s.command_delay)

    @property
    def done(self) -> bool:
        return self.sequencer.done

    def start(self, t: float, prior_rel=None, prior_velocity=(0.0, 0.0),
              prior_std: float = 0.3) -> None:
        """Begin the landing at ``t``; ``prior_rel`` (m, world, pad - drone), if the robot
        reported where it is, starts the filter from it (it counts as not yet seen)."""
        if prior_rel is not None:
            self.estimator.prior(t, prior_rel, prior_velocity, r_std=prior_std)
        self.sequencer.start(t)

    def abort(self, t: float, reason: str) -> None:
        """An outside failure (the vehicle came down, the link was lost, the operator)."""
        self.sequencer.fail(t, reason)

    def _record_at(self, t: float) -> tuple:
        """The navdata record received last at or before ``t`` (the oldest kept, if none)."""
        for rec in reversed(self._nav):
            if rec[0] <= t + 1e-9:
                return rec
        return self._nav[0]

    def _cast(self, fix, nv: Navdata):
        s = self.settings
        return fix_to_measurement(fix, s.camera, max(nv.altitude - s.pad_height, 0.05),
                                  nv.roll, nv.pitch, nv.yaw, attitude_std=s.model.attitude_std)

    def _velocity_from_search(self) -> None:
        """The pad filter's velocity from the latency search's best track (0 without one)."""
        self.estimator.forget_velocity(self.latency.track_velocity() or (0.0, 0.0))

    def _cast_searched(self, fix):
        """``fix`` cast at the extra latency the search chooses on it (it scores every
        candidate's cast; the chosen one's is the measurement)."""
        oldest, points, casts = self._nav[0][0], [], []
        for c in self.latency.extras:
            if fix.t - c < oldest:
                points.append(None)
                casts.append(None)
                continue
            _, nv, x, y = self._record_at(fix.t - c)
            m = self._cast(fix, nv)
            r = m.r  # (pad - drone, world)
            points.append((x + r[0], y + r[1]))
            casts.append(m)
        before = self.latency.extra
        c = self.latency.observe(fix.t, points)
        if c != before:  # (the pad's velocity was learnt from fixes cast wrongly)
            self._velocity_from_search()
        m = casts[self.latency.extras.index(c)]
        if m is None:  # (the chosen one reaches back beyond the navdata kept)
            return self._cast(fix._replace(t=fix.t - c), self._record_at(fix.t - c)[1])
        spread = self.latency.spread(points)
        if spread is not None:  # (unsettled: the fix trusted as far as the latency is known)
            (a, b), (_, d) = m.R_r
            xx, xy, yy = spread
            m = m._replace(R_r=((a + xx, b + xy), (b + xy, d + yy)))
        return m._replace(t=fix.t - c) if c else m

    def track(self, t: float, sensors: Sensors) -> None:
        """The estimation half of a step: the navdata history, the wind, the pad filter
        (odometry, then the fixes that arrived, each cast with its frame's navdata, then the
        robot's messages).  :meth:`step` does it first."""
        s, est = self.settings, self.estimator
        nav = sensors.navdata
        hist = self._nav
        if hist:  # (dead reckoning: the last velocity held over the interval)
            t0, _, x, y = hist[-1]
            vx, vy = self.velocity
            hist.append((t, nav, x + (t - t0) * vx, y + (t - t0) * vy))
        else:
            hist.append((t, nav, 0.0, 0.0))
        while hist[0][0] < t - s.navdata_history:
            hist.popleft()
        if self.wind is not None:
            self.wind.update(nav if self._accelerometer or nav.accel_body is None
                             else nav._replace(accel_body=None))
        self.velocity = v = body_to_world(nav.yaw, *nav.velocity_body)  # m/s, world
        est.predict(t, v, nav.yaw_rate)
        for fix in sensors.fixes:
            est.update_camera(self._cast(fix, self._record_at(fix.t)[1]) if self.latency is None
                              else self._cast_searched(fix))
        if self.latency is not None:
            # (the pad lost: the velocity learnt from fixes of a latency not yet found, or
            # found wrong, is the search's best track's, not the filter's; settled on 0 s with
            # the camera 0.4 s late, the filter's carried a standing pad 10 m in 30 s)
            lost = est.initialised and est.lost and est.last_accepted is not None
            if lost and not self._was_lost:
                self._velocity_from_search()
            self._was_lost = lost
        for odo in sensors.robot_odometry:
            est.update_robot_odometry(odo.t, odo.velocity)

    def step(self, t: float, sensors: Sensors) -> Decision:
        self.track(t, sensors)
        s, est, seq = self.settings, self.estimator, self.sequencer
        nav = sensors.navdata
        on_ground = nav.control_state == _LANDED
        x = est.mean
        rep = sensors.heliport
        events = seq.events
        n_events = len(events)
        height = self.height.update(nav.t, nav.altitude, nav.vz) - s.pad_height
        vz = self.height.speed  # (not the navdata's on an AR.Drone: onboard/height.py)
        rel = (-x[0], -x[1])
        tracking = not est.lost  # (below the camera the sequencer knows it flies blind)
        yaw_offset = wrap_angle(-x[4])
        v = self.velocity
        if seq.target and on_ground and s.pad_height > 0 and height < -0.5 * s.pad_height \
                and not seq.done:
            # (an autopilot's altitude is above the floor it rose from)
            seq.fail(t, f"touched down off the pad: {nav.altitude:.2f} m above the floor, "
                        f"the pad's top is at {s.pad_height:.2f} m")
        # (positional: the two per-step records below cost 2 % of a step by keyword)
        pv = est.apparent_velocity  # (the pad's, as the drone's odometry sees it)
        out = seq.step(t, Inputs(height, tracking, rel, est.position_std, yaw_offset,
                                 on_ground, nav.battery, rep.status, rep.positions, rep.error,
                                 rep.framed, rep.framed_unsupported,
                                 (v[0] - pv[0], v[1] - pv[1]), vz))
        new_events = tuple(events[n_events:]) if len(events) > n_events else ()
        if seq.target:
            return Decision(self._target_setpoint(t, nav, x, yaw_offset, out, on_ground),
                            out.heliport, new_events, rel, out.mode)
        if seq.done or on_ground:
            cmd = Command()
        elif out.mode == "track" and (tracking or est.initialised):
            (ox, oy), (ovx, ovy) = out.offset, out.offset_velocity
            st = LandingState((nav.pitch, nav.roll), nav.velocity_body,  # tilt, velocity
                              (rel[0] - ox, rel[1] - oy), nav.yaw, vz, height,
                              nav.yaw_rate, (pv[0] + ovx, pv[1] + ovy), x[5], yaw_offset,
                              *((self.wind.wind, self.wind.gain) if self.wind is not None
                                else ()))
            cmd = self.controller.step(t, st, LandingReference(out.height_ref,
                                                               out.yaw_offset_ref, out.fov,
                                                               out.cone, out.cone_radius))
            if not (isfinite(cmd[0]) and isfinite(cmd[1]) and isfinite(cmd[2])
                    and isfinite(cmd[3])):  # (never sent: the trial holds or lands)
                seq.fail(t, f"the {s.controller} controller commanded a non-finite value "
                            f"{tuple(cmd)}")
                new_events = tuple(events[n_events:])
                cmd = Command()
        elif out.mode in ("land", "sink"):  # (the vehicle's own landing, or before it)
            cmd = Command(0.0, 0.0, -s.land_vz, 0.0)
        else:  # climb / hover on the drone's own loops
            climb = s.climb_gain * (out.height_ref - height)
            cmd = Command(0.0, 0.0, min(max(climb, -s.vz_max), s.vz_max), 0.0)
        self.height.command(t, cmd.vz)
        return Decision(cmd, out.heliport, new_events, rel, out.mode)

    def _target_setpoint(self, t: float, nav: Navdata, x, yaw_offset: float, out,
                         on_ground: bool) -> TargetSetpoint:
        """Target mode: the autopilot's action for the sequencer's state, and the pad (pad -
        drone, world) while the estimate is good to ``target_std`` and the vehicle flies."""
        est, seq = self.estimator, self.sequencer
        action = _TARGET_ACTIONS.get(seq.state, "land")
        if seq.state == State.APPROACH:
            radius = self.settings.target_leave_radius if self._landing else \
                self.settings.target_land_radius
            # (below final_height the camera sees the pad no more: the landing goes on blind;
            # PX4 SITL lost it at 0.1 m, and the goto climbed it back to 2 m)
            blind = self._landing and \
                nav.altitude - self.settings.pad_height <= self.settings.sequencer.final_height
            if (est.lost and not blind) or math.hypot(x[0], x[1]) >= radius:
                action = "goto"
            self._landing = action == "land"
        if action == "turn":
            if self._heading is None:  # (fixed on entering ALIGN: the hull's nearest heading)
                self._heading = wrap_angle(nav.yaw - yaw_offset + out.yaw_offset_ref)
        else:
            self._heading = None
        send = est.initialised and est.position_std <= self.settings.target_std \
            and not on_ground and not seq.done
        return TargetSetpoint(action, (x[0], x[1]) if send else None,
                              0.0 if self._heading is None else self._heading,
                              self.settings.pad_height,
                              self.settings.target_goto_height if action == "goto" else None,
                              out.offset if action == "goto" else (0.0, 0.0))
