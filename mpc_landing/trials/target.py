"""Target mode: the autopilot lands; the project tells it where the pad is.

The MAVLink vehicle's own precision landing flies (PX4: ``MAV_CMD_NAV_LAND`` with precision
landing required and ``LTEST_MODE`` = moving; ArduPilot: LAND with ``PLND_ENABLED``,
``PLND_TYPE`` = MAVLink, ``PLND_OPTIONS`` bit 0 = moving).  Each control period the lander's
estimator (:meth:`~mpc_landing.onboard.lander.Lander.track`: the pad's position, velocity and
yaw from the camera fixes and the vehicle's odometry, started from the robot's report) gives
the pad, streamed as ``LANDING_TARGET`` (:meth:`~mpc_landing.links.mavlink.client.
MavlinkVehicle.landing_target`) while its 1-sigma is below ``target_std``.  Neither autopilot
turns to the target while it lands, and the square hull centres only within a few degrees of
yaw (Table 2): so once the camera has seen the pad the vehicle is first turned in its hold
mode to the nearest of the hull's four headings (:meth:`~mpc_landing.links.mavlink.client.
MavlinkVehicle.yaw_to`), and the precision landing resumes within ``align_tolerance`` (or
after ``align_timeout``).  The landing starts on the robot's report (the autopilot closes on
the target at altitude before it sinks) so that the camera comes to see the pad.  After
touchdown the
heliport closes and its status is verified as in the simulated landings
(:func:`~mpc_landing.onboard.guards.judge_centering`).  The safety stops are the offboard
trials' (:class:`~mpc_landing.trials.live.SafetyGuard`, and the link's own).
"""

from __future__ import annotations

import math
import sys

import numpy as np

from ..heliport.link import HeliportReplies, serve
from ..onboard.guards import judge_centering, nearest_alignment
from ..onboard.lander import Decision, Sensors
from ..onboard.sequencer import Inputs
from ..units import fold_quarter, ned_to_enu, wrap_angle
from .live import TrialError, TrialResult, TrialSettings, _wait_state, prepare
from .wallclock import WallClock
from ..messages import Command, ControlState

TARGET_STD = 1.5  # m: a target estimate more uncertain is not sent (the autopilot closes on
# the target at altitude and sinks only within its acceptance radius, so a coarse one helps)


def run_target_trial(drone, heliport, s: TrialSettings, prior=None, log=None,
                     install_signals: bool = True, target_std: float = TARGET_STD,
                     align_timeout: float = 8.0, robot=None) -> TrialResult:
    """Fly one target-mode landing with a connected
    :class:`~mpc_landing.links.mavlink.client.MavlinkVehicle` (``target_mode=True``);
    ``prior`` and ``robot`` as :func:`~mpc_landing.trials.live.run_trial`'s."""
    now, feed = drone.now, drone.feed
    events: list = []

    def event(state, reason):
        events.append((now(), state, reason))

    link, rate, lander, guard, restore, stops = prepare(drone, heliport, s, log,
                                                        install_signals)
    switch = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)
    verdict, failure, sent = None, None, []
    t_start = now()
    report = prior() if callable(prior) else prior  # (as run_trial's)
    rel0, vel, std = report if report is not None else (None, (0.0, 0.0), 0.3)
    lander.start(t_start, rel0, vel, std)
    try:
        drone.takeoff()
        event("takeoff", "armed, taking off")
        if not _wait_state(drone, (ControlState.FLYING,), s.takeoff_timeout):
            drone.land()
            raise TrialError(f"the vehicle did not reach its take-off altitude within "
                             f"{s.takeoff_timeout:g} s")
        feed.fixes(now())
        clock = WallClock(s.dt, now, feed)
        replies, landed, aligning = HeliportReplies(), False, None
        drone.land()  # (precision landing: it closes on the streamed target at altitude first)
        phase = "approach"
        event("land", "precision landing on the streamed target")
        tolerance = lander.sequencer.s.align_tolerance
        for k in range(int(s.duration / s.dt)):
            t = clock.tick(k)
            nav = drone.navdata()
            odometry = robot.messages(t) if robot is not None else ()
            sensors = Sensors(t, nav, feed.fixes(t), odometry, replies)
            lander.track(t, sensors)
            est = lander.estimator
            x = est.mean
            rel = (-x[0], -x[1])
            offset = wrap_angle(-x[4])  # drone - pad yaw
            seen = est.last_accepted is not None and t - est.last_accepted < 1.0
            if phase == "approach" and seen and abs(fold_quarter(offset)) > tolerance:
                # turn (holding) to the nearest of the square hull's four headings
                phase, aligning = "align", t
                drone.yaw_to(nav.yaw - offset + nearest_alignment(offset))
                event("align", f"yaw offset {math.degrees(offset):.1f} deg")
            elif phase == "align" and (abs(fold_quarter(offset)) <= tolerance
                                       or t - aligning > align_timeout):
                phase = "final"
                drone.land()
                event("land", f"precision landing (yaw offset {math.degrees(offset):.1f} deg)")
            position = drone.telemetry.position_ned
            if est.initialised and est.position_std <= target_std and position is not None \
                    and not landed:
                e, n, _ = ned_to_enu(*position)  # (the vehicle's local position, + rel)
                pad = (e + x[0], n + x[1])
                feed.commanded()
                drone.landing_target(t, pad, (x[0], x[1]), s.pad_height)
                sent.append(now())
                feed.sent(sent[-1])
            request = None
            if nav.control_state == ControlState.LANDED:
                if not landed:
                    landed = True
                    if nav.altitude < 0.5 * s.pad_height:  # (on the pad: its top's height)
                        failure = (f"touched down off the pad: {nav.altitude:.2f} m above "
                                   f"the floor, the pad's top is at {s.pad_height:.2f} m")
                        event("failed", failure)
                        break
                    event("touchdown", "the autopilot reports it is on the ground")
                    request = "close"
                else:
                    inp = Inputs(nav.altitude - s.pad_height, True, rel, est.position_std,
                                 0.0, True, nav.battery, replies.status, replies.positions,
                                 replies.error, replies.framed, replies.framed_unsupported)
                    request, verdict, reason = judge_centering(inp)
                    if verdict is not None:
                        event("done" if verdict != "failed" else "failed", reason)
                        failure = reason if verdict == "failed" else None
                        break
            elif guard(t, sensors, Decision(Command(), request, (), rel, "target")) is None:
                failure = stops[-1][2] if stops else "stopped"
                break
            if drone.fault is not None:
                guard.record(now(), "land", drone.fault)
                failure = drone.fault
                break
            link.advance(s.dt)
            replies = serve(link, request, replies)
        else:
            failure = f"not landed and centred within {s.duration:g} s"
            drone.land()
    finally:
        sys.setswitchinterval(switch)
        if restore is not None:
            restore()
    success = verdict in ("measured", "unverified")
    result = TrialResult(success, verdict if success else None, None if success else failure,
                         events, stops, list(feed.latencies),
                         list(np.diff(sent)) if len(sent) > 1 else [], rate,
                         feed.frames_decoded, now() - t_start,
                         (drone.control_state or ControlState.DEFAULT).name)
    if log is not None:  # (a target-mode log has no steps: the autopilot flew, no replay)
        log.put("target_events", [{"t": t, "state": st, "reason": r} for t, st, r in events])
        log.put("outcome", {"success": success, "centering": result.centering,
                            "failure": result.failure})
    return result
