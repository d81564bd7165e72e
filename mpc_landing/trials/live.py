"""Live landing trials: pre-flight checks, the wall clock, the safety stops, one landing.

The lander and the loop are the simulation's (:class:`~mpc_landing.onboard.lander.Lander`,
:func:`~mpc_landing.trials.loop.fly`); here they meet a live vehicle (the AR.Drone link), a live
heliport (the serial driver) and wall time.  Safety stops (``docs/trials.md``):

* navdata silent for 250 ms -> hover, for 2 s -> land: the vehicle's own sender thread
  (:mod:`~mpc_landing.links.ardrone`), whatever the loop does;
* Ctrl-C -> land; a second Ctrl-C (or Enter on the terminal) -> emergency (motors off);
* geofence: higher than ``max_height`` above the pad, or farther than ``max_distance`` from
  the pad's last estimate -> land;
* battery below ``land_battery`` -> land;
* an abort of the sequencer (FAILED) -> hover for ``abort_hover`` s and report, then land;
* after a land request, a vehicle that climbs in its land mode (``land_rise`` above its lowest
  height since) -> hold for ``land_hold`` s, then land afresh (at most ``land_retries``
  times; then it is left holding, for the operator).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field, replace
import numpy as np

from ..heliport.client import HeliportError
from ..heliport.workspace import PAD_HEIGHT
from ..heliport.protocol import Status
from .loop import fly
from ..onboard.lander import MODES, Lander, LanderSettings
from ..onboard.latency import LatencySearch, default_extras
from ..onboard.wind import WindSettings
from ..onboard.sequencer import State
from ..messages import ON_GROUND, ControlState, Limits
from ..model import AR_DRONE, VehicleModel
from .result import LandingResult, dead_reckoned
from .safety import SafetyGuard, install
from .wallclock import loop_clock


class TrialError(RuntimeError):
    """A trial that must not start (a failed pre-flight check) or cannot go on."""


@dataclass(frozen=True)
class TrialSettings:
    """One trial's settings (SI)."""

    controller: str = "mpc"
    mode: str = "offboard"  # "offboard" (the lander flies) or "target" (the autopilot's precision
    # landing flies, the lander streams the pad: a MAVLink vehicle in target mode)
    pad_height: float = PAD_HEIGHT  # m, the pad's top above the floor
    command_delay: float = 0.1  # s, the command latency the controllers model
    limits: Limits = field(default_factory=Limits)
    model: VehicleModel = AR_DRONE  # the vehicle's identified model (mpc-landing identify)
    dt: float = 0.033  # s, the control period (the controllers' sample time)
    duration: float = 120.0  # s, the longest flight
    min_navdata_rate: float = 10.0  # Hz, pre-flight
    min_frames: int = 5  # frames decoded in the pre-flight window
    min_battery: float = 0.3  # fraction, pre-flight
    land_battery: float = 0.2  # fraction: below it in flight, land
    # m above the pad: higher, land (the search climbs to 2.85 m: at 3 m PX4's height loop
    # overshot the fence in 8 of 20 SITL landings, and the PX4 emulator's in 2 of 10)
    max_height: float = 3.5
    max_distance: float = 4.0  # m from the pad's last estimate: farther, land
    abort_hover: float = 5.0  # s of hover after a sequencer abort before landing
    preflight_window: float = 1.0  # s
    heliport_timeout: float = 8.0  # s for the flaps to report O
    takeoff_timeout: float = 10.0  # s to leave the ground
    landed_timeout: float = 15.0  # s to be down after a land command
    # m: a vehicle this far above its lowest height since a land request climbs in its land
    # mode (PX4 1.17 SIH's AUTO.LAND asked for at the impact of a touchdown climbed to 12 m)
    land_rise: float = 0.5
    land_hold: float = 1.0  # s of hold before landing afresh
    land_retries: int = 2  # fresh land requests after a climb
    # m/s, the gusts the lander's wind filter expects (1-sigma of the air velocity's
    # Gauss-Markov motion): the AR.Drone's S1 weather by default; a calm site's is lower
    wind_gust_std: float = WindSettings().gust_std
    # s, the camera's extra latencies the lander chooses among (a link's frame stamps are its
    # arrival less a configured latency; a loaded machine's video pipeline adds more; ()
    # takes the stamps as exact: LanderSettings.latency_search)
    latency_search: tuple[float, ...] = default_extras()

    def __post_init__(self):
        checks = (("pad_height", 0 <= self.pad_height < 5, "in [0, 5) m"),
                  ("command_delay", 0 <= self.command_delay <= 1, "in [0, 1] s"),
                  ("dt", 0.01 <= self.dt <= 0.2, "in [0.01, 0.2] s"),
                  ("duration", 0 < self.duration <= 3600, "in (0, 3600] s"),
                  ("min_navdata_rate", 0 <= self.min_navdata_rate <= 1000, "in [0, 1000] Hz"),
                  ("min_frames", 0 <= self.min_frames <= 1000, "in [0, 1000]"),
                  ("min_battery", 0 <= self.min_battery <= 1, "in [0, 1]"),
                  ("land_battery", 0 <= self.land_battery <= 1, "in [0, 1]"),
                  ("max_height", 0 < self.max_height <= 100, "in (0, 100] m"),
                  ("max_distance", 0 < self.max_distance <= 1000, "in (0, 1000] m"),
                  ("abort_hover", 0 <= self.abort_hover <= 600, "in [0, 600] s"),
                  ("preflight_window", 0.1 <= self.preflight_window <= 60, "in [0.1, 60] s"),
                  ("heliport_timeout", 0 < self.heliport_timeout <= 120, "in (0, 120] s"),
                  ("takeoff_timeout", 0 < self.takeoff_timeout <= 120, "in (0, 120] s"),
                  ("landed_timeout", 0 < self.landed_timeout <= 120, "in (0, 120] s"),
                  ("land_rise", 0.05 <= self.land_rise <= 10, "in [0.05, 10] m"),
                  ("land_hold", 0 <= self.land_hold <= 60, "in [0, 60] s"),
                  ("land_retries", 0 <= self.land_retries <= 10, "in [0, 10]"),
                  ("wind_gust_std", 0 < self.wind_gust_std <= 10, "in (0, 10] m/s"))
        for name, ok, what in checks:
            if not ok:
                raise ValueError(f"{name} must be {what}, got {getattr(self, name)!r}")
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.latency_search:
            LatencySearch(self.latency_search)  # (a ValueError naming what is wrong)


def lander_settings(s: TrialSettings) -> LanderSettings:
    """The lander a trial with settings ``s`` flies."""
    return LanderSettings(controller=s.controller, pad_height=s.pad_height,
                          tilt_max=s.limits.tilt_max, command_delay=s.command_delay,
                          mode=s.mode, model=s.model,
                          wind=replace(WindSettings(), gust_std=s.wind_gust_std),
                          latency_search=s.latency_search)


# --- the heliport, logged --------------------------------------------------------------------

class LoggedHeliport:
    """A heliport link whose traffic goes into the flight log."""

    def __init__(self, link, log, now):
        self.link, self.log, self.now = link, log, now

    def advance(self, dt: float) -> None:
        self.link.advance(dt)

    def _call(self, name: str, *args):
        try:
            reply = getattr(self.link, name)(*args)
        except HeliportError as exc:
            if self.log is not None:
                self.log.heliport(self.now(), name, f"error: {exc}")
            raise
        if self.log is not None:
            self.log.heliport(self.now(), name, "" if reply is None else str(reply))
        return reply

    def status(self):
        return self._call("status")

    def positions(self):
        return self._call("positions")

    def framed(self):
        return self._call("framed")

    def open(self):
        return self._call("open")

    def close(self):
        return self._call("close")


# --- one trial -------------------------------------------------------------------------------

def preflight(drone, heliport, s: TrialSettings) -> float:
    """Check navdata rate, battery, the drone landed, camera frames, the heliport open (O).
    Returns the navdata rate; raises :class:`TrialError` listing every failed check."""
    frames0 = drone.feed.frames_decoded
    t0 = drone.now()
    time.sleep(s.preflight_window)
    times = [t for t in list(drone.navdata_times) if t >= t0]
    rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 else 0.0
    problems = []
    if rate < s.min_navdata_rate:
        problems.append(f"navdata at {rate:.1f} Hz (need {s.min_navdata_rate:g})")
    nav = drone.navdata()
    if nav.battery < s.min_battery:
        problems.append(f"battery {100 * nav.battery:.0f} % (need {100 * s.min_battery:.0f} %)")
    if nav.control_state != ControlState.LANDED or drone.emergency_state:
        problems.append(f"the drone is {nav.control_state.name.lower()}"
                        f"{' in emergency' if drone.emergency_state else ''}, not landed")
    frames = drone.feed.frames_decoded - frames0
    if frames < s.min_frames:
        problems.append(f"{frames} camera frames in {s.preflight_window:g} s "
                        f"(need {s.min_frames})")
    try:
        heliport.open()
        deadline = time.monotonic() + s.heliport_timeout
        status = None
        while time.monotonic() < deadline:
            status = heliport.status()
            if status == Status.OPEN.value:
                break
            time.sleep(0.1)
            heliport.advance(0.1)
        if status != Status.OPEN.value:
            problems.append(f"the heliport answers {status!r}, not O, after "
                            f"{s.heliport_timeout:g} s")
    except HeliportError as exc:
        problems.append(f"heliport: {exc}")
    if problems:
        raise TrialError("pre-flight: " + "; ".join(problems))
    return rate


# the states that count as taken off, by mode (target: the autopilot's take-off altitude)
_TAKEN_OFF = {"offboard": (ControlState.TAKING_OFF, ControlState.HOVERING, ControlState.FLYING),
              "target": (ControlState.FLYING,)}


def _wait_taken_off(drone, mode: str, timeout: float) -> bool:
    """Wait for the take-off: offboard, the vehicle leaving the ground; target mode, the
    autopilot's own take-off done (FLYING, and at 80 % of its take-off altitude: PX4
    reports IN_AIR as it leaves the ground, and a land request during the climb ends it).
    ``timeout`` is on the vehicle's clock (a SITL's simulated time, which a loaded machine
    slows), within a wall-clock bound of 4 x ``timeout`` (a silent link stops that clock)."""
    clock = _Deadline(drone, timeout)
    while clock.left():
        if drone.control_state in _TAKEN_OFF[mode]:
            break
        time.sleep(0.02)
    else:
        return False
    target = getattr(drone, "takeoff_altitude", None)
    if mode != "target" or target is None:
        return True
    # (in the autopilot's own height, which its take-off flies: PX4 SIH's EKF flew 2 m 0.5 m
    # low; and half of it measured: its EKF said 0.99 m on the ground as the motors spun up)
    own = getattr(drone, "own_altitude", None) or (lambda: drone.navdata().altitude)
    while clock.left():
        if own() >= 0.8 * target and drone.navdata().altitude >= 0.5 * target:
            return True
        time.sleep(0.02)
    return False


class _Deadline:
    """``timeout`` seconds of the vehicle's clock (``drone.now``), at most 4 x ``timeout`` of
    the wall's."""

    def __init__(self, drone, timeout: float):
        self._now = drone.now
        self._end = drone.now() + timeout
        self._wall = time.monotonic() + 4.0 * timeout

    def left(self) -> bool:
        return self._now() < self._end and time.monotonic() < self._wall


def _wait_state(drone, states, timeout: float) -> bool:
    clock = _Deadline(drone, timeout)
    while clock.left():
        if drone.control_state in states:
            return True
        time.sleep(0.02)
    return False


def come_down(drone, guard, s: TrialSettings) -> bool:
    """After a land request (or the guard's hold of a climb): wait ``s.landed_timeout`` s of
    the vehicle's clock for it to be down.  One that climbs in its land mode
    (:meth:`SafetyGuard.climbing`) is held for ``s.land_hold`` s, then told to land afresh, at
    most ``s.land_retries`` times; then it is left holding, for the operator.  Every step goes
    into the guard's stops.  Returns whether it climbed.  (A vehicle whose motors are off,
    the guard's emergency, is only waited for.)"""
    climbed, fresh = guard.stop == "hold", 0
    while guard.stop != "emergency":
        if guard.stop == "hold":
            if fresh == s.land_retries:
                guard.record(drone.now(), "warning", f"climbed after {fresh} fresh land "
                                                     "requests: left holding, for the operator")
                return climbed
            hold = _Deadline(drone, s.land_hold)
            while hold.left() and guard.stop != "emergency":
                time.sleep(0.02)
            if guard.stop == "emergency":
                break
            guard.land_afresh(drone.now())
            fresh += 1
        clock = _Deadline(drone, s.landed_timeout)
        while clock.left() and guard.stop != "emergency":
            if drone.control_state == ControlState.LANDED:
                return climbed
            altitude = drone.navdata().altitude
            if guard.climbing(altitude):
                guard.hold(drone.now(), altitude)
                climbed = True
                break
            time.sleep(0.02)
        else:
            if guard.stop == "emergency":
                break
            guard.record(drone.now(), "warning", f"not landed {s.landed_timeout:g} s after "
                                                 "landing")
            return climbed
    if not _wait_state(drone, (ControlState.LANDED,), s.landed_timeout):
        guard.record(drone.now(), "warning", f"not landed {s.landed_timeout:g} s after the "
                                             "emergency")
    return climbed


def prepare(drone, heliport, s: TrialSettings, log, install_signals: bool):
    """What every trial does before it takes off: the vehicle's set-up, the logged heliport,
    the pre-flight checks, a lander, the safety guard (and, on the main thread, its signal
    handler).  Returns ``(link, navdata rate, lander, guard, restore, stops)``; the guard's
    stops go into ``stops`` and the log.  The caller then hands the GIL over within 0.5 ms,
    not Python's default 5 ms (the link's threads and the loop share it: a waiting thread's
    jitter), and restores both at the end."""
    stops: list = []

    def record(t, kind, detail):
        stops.append((t, kind, detail))
        if log is not None:
            log.stop(t, kind, detail)

    drone.setup(s.limits)
    link = LoggedHeliport(heliport, log, drone.now)
    rate = preflight(drone, link, s)
    lander = Lander(lander_settings(s))
    guard = SafetyGuard(drone, s, record)
    restore = install(guard) if install_signals else None
    return link, rate, lander, guard, restore, stops


def run_trial(drone, heliport, s: TrialSettings, prior=None, log=None,
              install_signals: bool = True, robot=None) -> LandingResult:
    """Fly one landing: set-up, pre-flight, take-off, the lander in the loop, the stops.

    ``drone``: a connected :class:`~mpc_landing.links.ardrone.ARDroneClient` or
    :class:`~mpc_landing.links.mavlink.client.MavlinkVehicle`;
    ``heliport``: a heliport link (:class:`~mpc_landing.heliport.link.SerialHeliport`);
    ``prior``: (rel, velocity, std) from the robot (pad - drone, m; m/s; m), or a function
    returning it when the landing starts (a moving pad's report must be fresh), or None;
    ``log``: a :class:`~mpc_landing.trials.flightlog.FlightLog` or None; ``robot``: the ground
    robot's odometry link (:class:`~mpc_landing.links.robot.RobotLink`) or None.

    In target mode (``s.mode``) the vehicle is a MAVLink one made with ``target_mode=True``;
    the take-off waits for its own take-off altitude (FLYING: a land request during its climb
    would end it), and the log has no steps (the autopilot flew: nothing to replay)."""
    now, feed = drone.now, drone.feed
    target = s.mode == "target"
    if target and not getattr(drone, "target_mode", False):
        raise TrialError("target mode: the vehicle must be a MAVLink one in target mode "
                         "(fly --mavlink ... --mode target)")
    link, rate, lander, guard, restore, stops = prepare(drone, heliport, s, log,
                                                        install_signals)
    switch = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)
    try:
        drone.flat_trim()
        t_start = now()
        drone.takeoff()
        if not _wait_taken_off(drone, s.mode, s.takeoff_timeout):
            drone.land()
            raise TrialError(f"the vehicle did not take off within {s.takeoff_timeout:g} s")
        report = prior() if callable(prior) else prior
        t_prior = now()  # (the report's time: in target mode the climb takes seconds, and a
        # moving pad's report stamped at the take-off would be seconds stale)
        rel, vel, std = report if report is not None else (None, (0.0, 0.0), 0.3)
        lander.start(t_prior, rel, vel, std)
        if log is not None:
            log.put("lander", {"controller": s.controller, "pad_height": s.pad_height,
                               "tilt_max": s.limits.tilt_max,
                               "command_delay": s.command_delay, "mode": s.mode,
                               "wind_gust_std": s.wind_gust_std,
                               "latency_search": list(s.latency_search)})
            log.put("start", {"t": t_prior, "prior_rel": None if rel is None else list(rel),
                              "prior_velocity": list(vel), "prior_std": std})
        sent_from = len(drone.sent)

        track: list = []  # (t, yaw, vbx, vby, altitude, pitch cmd, roll cmd, rel x, rel y)

        def step_log(t, sensors, decision):
            n, c = sensors.navdata, decision.command
            tilt = (c.pitch, c.roll) if not target else (n.pitch, n.roll)
            track.append((t, n.yaw, *n.velocity_body, n.altitude, *tilt, *decision.rel))
            if log is not None and not target:  # (target mode: the autopilot flew, no replay)
                log.step(t, sensors, decision, arrivals=feed.last_arrivals)

        feed.fixes(now())  # (the frames before the lander's start are not its own)
        clock = loop_clock(s.dt, drone, feed)
        fly(lander, drone, feed, link, s.dt, int(s.duration / s.dt), step_log, robot=robot,
            clock=clock, guard=guard)
        sent = [t for t, _ in list(drone.sent)[sent_from:]]
        seq = lander.sequencer
        if drone.fault is not None:  # (the link's own stop: it lands by itself)
            guard.record(now(), "land", drone.fault)
        elif guard.stop is not None:
            pass  # (landing or in emergency already)
        elif seq.state == State.FAILED and drone.control_state not in ON_GROUND:
            drone.hover()
            guard.record(now(), "hover", f"sequencer abort: {seq.failure}")
            deadline = time.monotonic() + s.abort_hover
            while time.monotonic() < deadline and guard.interrupts == 0:
                time.sleep(0.05)
            if guard.stop != "emergency":
                drone.land()
                guard.record(now(), "land", "after the abort's hover")
        else:  # done (on the pad), or out of time
            drone.land()
        climbed = False
        if drone.fault is None:
            climbed = come_down(drone, guard, s)
    finally:
        sys.setswitchinterval(switch)
        if restore is not None:
            restore()
    seq = lander.sequencer
    success = seq.state == State.DONE and not climbed
    events = [(e.t, e.state.value, e.reason) for e in seq.events]
    a = np.array(track, dtype=float).reshape(-1, 9)
    result = LandingResult(
        scenario="live", scenario_values={}, controller=s.controller, seed=0, t=a[:, 0],
        drone=dead_reckoned(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4]),
        pad=dead_reckoned(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4])[:, :2] - a[:, 7:9],
        rel_est=a[:, 7:9], tilt=a[:, 5:7], height=a[:, 4] - s.pad_height, states=events,
        success=success, centered=success, touchdown_error_m=None, yaw_offset_deg=None,
        duration_s=now() - t_start, failure=None if success else
        "climbed in its land mode" if climbed else seq.failure or
        (stops[-1][2] if stops else "did not finish"), tilt_max=s.limits.tilt_max,
        centering=seq.centering, stops=tuple(stops), latencies_s=tuple(feed.latencies),
        command_periods_s=tuple(np.diff(sent)) if len(sent) > 1 else (),
        navdata_rate_hz=rate, frames=feed.frames_decoded,
        control_state=(drone.control_state or ControlState.DEFAULT).name)
    if log is not None:
        if target:
            log.put("target_events", [{"t": t, "state": st, "reason": r} for t, st, r in events])
        log.put("outcome", {"success": success, "centering": seq.centering,
                            "failure": result.failure})
    return result
