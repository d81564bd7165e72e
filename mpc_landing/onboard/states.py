"""The sequencer's vocabulary: its states, settings, inputs, outputs and events (the guards
(:mod:`.guards`) and the machine (:mod:`.sequencer`) both build on them)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum
from typing import NamedTuple


class State(Enum):
    IDLE = "idle"
    TAKEOFF = "takeoff"
    OPEN = "open"
    ACQUIRE = "acquire"
    APPROACH = "approach"
    ALIGN = "align"
    DESCEND = "descend"
    FINAL = "final"
    TOUCHDOWN = "touchdown"
    CENTER = "center"
    DONE = "done"
    FAILED = "failed"

    # Members are singletons compared by identity: hash them so too (Enum's own hash is a
    # Python-level call; the timeouts are looked up by state every step).
    __hash__ = object.__hash__


# (TOUCHDOWN: an autopilot's land detector, after its LAND took over at contact, PX4 1.17 SITL)
_TIMEOUTS = ((State.TAKEOFF, 10.0), (State.OPEN, 10.0), (State.ACQUIRE, 30.0),
             (State.APPROACH, 30.0), (State.ALIGN, 10.0), (State.DESCEND, 30.0),
             (State.FINAL, 8.0), (State.TOUCHDOWN, 15.0), (State.CENTER, 12.0))


@dataclass(frozen=True)
class SequencerSettings:
    """Heights, times and tolerances of the landing (SI); checked on construction."""

    approach_height: float = 1.5  # m above the pad, > 0
    search_height: float = 2.7  # m above the pad, where ACQUIRE looks for it (camera: 3 m), > 0
    search_delay: float = 3.0  # s in ACQUIRE without a fix before the spiral search, >= 0,
    search_near: float = 1.0  # m, ... counted, before the first fix, from when the drone is this
    # near the expected pad (a chase to a far or fast pad is no search)
    search_growth: float = 0.08  # m/s, growth of the search spiral's radius, >= 0
    search_rate: float = 0.4  # rad/s, angular rate around the spiral
    search_climb: float = 0.7  # m, climb on target loss, >= 0 ...
    max_search_height: float = 2.85  # m ... up to this (below the camera's 3 m), >= search
    takeoff_height: float = 1.0  # m above the pad, > 0
    final_height: float = 0.35  # m: below it the camera no longer sees the pad, > 0
    final_sink_depth: float = 1.0  # m below the pad the FINAL height reference sits (a
    # reference that far keeps the sink at the drone's limit: blind for ~0.6 s, not ~1.5 s)
    acquire_fixes_time: float = 1.0  # s of continuous tracking to call the target acquired
    acquire_progress: float = 0.5  # m: ACQUIRE's timeout counts from the last time the estimated
    # distance to the pad shrank by this much (a fast pad or a head wind: a chase closing at
    # 0.5 m/s is progress, not a timeout), >= 0 ...
    acquire_max: float = 120.0  # s, ... but no ACQUIRE lasts longer than this, > 0
    approach_radius: float = 0.25  # m, horizontal error to leave APPROACH ... (>= 0)
    approach_hold: float = 1.0  # s ... held that long, >= 0
    align_tolerance: float = math.radians(8.0)  # rad, yaw offset to leave ALIGN, (0, pi/4]
    go_margin: float = 0.7  # descend while predicted error < margin x working space, (0, 1]
    # ... and, once descending, while below this, [go_margin, 1]: hysteresis (at 0.9 s of
    # camera latency the go flickered on single steps and the MPC held at 1.7 m, issue 34)
    go_hold_margin: float = 0.85
    go_around_factor: float = 2.0  # go around when the error exceeds this x working space ...
    go_around_time: float = 1.5  # s ... that long
    miss_margin: float = 1.0  # FINAL (blind): go around when the predicted contact point is
    # off this x working space ...
    miss_hold: float = 0.1  # s ... that long ...
    miss_floor: float = 0.12  # m ... above this height (below it, contact comes first)
    final_sink: float = 0.6  # m/s, the sink the final descent reaches (time to contact), > 0
    # m, FINAL keeps the descent cone with this radius at the pad: the last centimetres come
    # down only as fast as the error shrinks (DESCEND's is the controller's own, the MPC's 0.1
    # m: 0.03 there too cost the moving pad in 1.5 m/s gusts 65 -> 48 % of landings; 0.03 in
    # FINAL until the twenty-second session, 0 then cut S1's p95 117 -> 108.5 mm), >= 0
    final_cone_radius: float = 0.0
    # m: below this height FINAL's last centimetres are a plain sink.  A drone does not hover
    # 1-3 cm over a pad (ground effect, a sonar's near range), and the simulated one skimming
    # there overshot its corrections (S1 seed 2248: touched down off the pad), >= 0
    final_cone_floor: float = 0.05
    # FINAL: contact when the height stays at most contact_height for contact_hold, before
    # the vehicle says it landed: PX4's land detector waits for a thrust the sink's hold
    # never reaches, and on the ground PX4 SIH's EKF then drifts at +-0.25-0.7 m/s (a
    # go-around from the pad, seen; its vertical speed is no evidence of contact).  At rest
    # the AR.Drone's sonar reads the pad within its 1 cm noise; a hover 3-5 cm over the pad
    # (FINAL's cone correcting) is no contact.  An autopilot's model gives its own (its
    # EKF's height: 0.06 m, experiments/models/)
    contact_height: float = 0.02  # m
    contact_hold: float = 0.2  # s
    # s: after the contact, sink this long before the vehicle is told to land.  An autopilot's
    # land mode starts its trajectory from the estimated acceleration: PX4 1.17 SIH, switched
    # at the touchdown's impact, took its upward spike (-38 m/s^2, NED) as the start and
    # climbed to 11-12 m (4 of 56 landings, docs/results.md).  The model gives it (0: none)
    touchdown_settle: float = 0.0
    # target-lost climbs and go-arounds together, >= 0.  (4: on S1's 1000 seeds 3 of the 6
    # failures at 3 had used them up by 42-55 s of 90 and land at the 4th; 6: FINAL's cone
    # goes around where a plain sink landed far off, ~156 times in S1's 1000 landings, and at
    # 4 the unluckiest 0.7 % used them up; the battery's min_battery bounds them too)
    max_retries: int = 6
    timeouts: tuple[tuple[State, float], ...] = _TIMEOUTS  # (state, s > 0 or inf)
    min_battery: float = 0.15  # fraction: below it, fail safe (land where it is), [0, 1)
    target_align_timeout: float = 8.0  # s, target mode: turning longer, land as it is, > 0

    def __post_init__(self):
        def need(name, ok, what):
            if not ok:
                raise ValueError(f"{name} must be {what}, got {getattr(self, name)!r}")

        for name in ("approach_height", "search_height", "takeoff_height", "final_height",
                     "max_search_height", "final_sink_depth"):
            v = getattr(self, name)
            need(name, isinstance(v, (int, float)) and 0 < v < 10, "in (0, 10) m")
        for name in ("search_delay", "search_near", "search_growth", "search_climb",
                     "acquire_fixes_time",
                     "approach_radius", "approach_hold", "go_around_time", "miss_hold",
                     "miss_floor", "contact_height", "contact_hold", "final_cone_radius",
                     "final_cone_floor", "touchdown_settle"):
            v = getattr(self, name)
            need(name, isinstance(v, (int, float)) and 0 <= v < math.inf, "finite and >= 0")
        need("search_rate", math.isfinite(self.search_rate), "finite (rad/s)")
        need("max_search_height", self.max_search_height >= self.search_height,
             f">= search_height ({self.search_height} m)")
        need("align_tolerance", 0 < self.align_tolerance <= math.pi / 4, "in (0, pi/4] rad")
        need("go_margin", 0 < self.go_margin <= 1, "in (0, 1]")
        need("go_hold_margin", self.go_margin <= self.go_hold_margin <= 1,
             f"in [go_margin ({self.go_margin}), 1]")
        need("miss_margin", 0 < self.miss_margin < math.inf, "finite and > 0")
        need("final_sink", 0 < self.final_sink <= 2, "in (0, 2] m/s")
        need("go_around_factor", 1 <= self.go_around_factor < math.inf, "finite and >= 1")
        need("max_retries", isinstance(self.max_retries, int) and self.max_retries >= 0,
             "an integer >= 0")
        need("min_battery", 0 <= self.min_battery < 1, "in [0, 1)")
        need("target_align_timeout", 0 < self.target_align_timeout < math.inf, "finite and > 0")
        need("acquire_progress", 0 <= self.acquire_progress < math.inf, "finite and >= 0")
        need("acquire_max", 0 < self.acquire_max <= math.inf, "> 0 s (inf: none)")
        need("timeouts", isinstance(self.timeouts, tuple) and all(
            isinstance(st, State) and v > 0 for st, v in self.timeouts),
            "a tuple of (State, seconds > 0) pairs")

    def with_timeout(self, state: State, seconds: float) -> "SequencerSettings":
        """A copy with ``state``'s timeout set to ``seconds`` (``math.inf``: none)."""
        rest = tuple(p for p in self.timeouts if p[0] != state)
        return replace(self, timeouts=rest + ((state, float(seconds)),))


class Inputs(NamedTuple):
    """What the sequencer sees at one step."""

    height: float  # m above the pad
    tracking: bool  # the estimator tracks the pad
    rel: tuple[float, float]  # m, drone - pad, estimated
    rel_std: float  # m, horizontal 1-sigma of the estimate (sqrt of the largest eigenvalue)
    yaw_offset: float  # rad, drone - pad, estimated
    on_ground: bool = False  # touched down
    battery: float = 1.0  # fraction
    heliport_status: str | None = None  # last S reply (C, O, I, B), None if none yet
    heliport_positions: tuple[int, ...] | None = None  # last P reply
    heliport_error: str | None = None  # the driver's error, if the heliport failed to answer
    heliport_framed: object | None = None  # last F reply (heliport.protocol.FramedStatus)
    heliport_framed_unsupported: bool = False  # the heliport does not answer F
    rel_velocity: tuple[float, float] = (0.0, 0.0)  # m/s, drone - pad, estimated (world)
    vz: float = 0.0  # m/s, the drone's vertical speed, up > 0


class Outputs(NamedTuple):
    """What the sequencer asks for."""

    mode: str  # "climb" (vertical only), "track" (MPC over the pad), "land" (motors off),
    # "sink" (on the pad: level, sinking, the vehicle not yet told to land), "target"
    # (target mode: the autopilot's precision landing flies)
    height_ref: float  # m above the pad
    yaw_offset_ref: float  # rad
    fov: bool  # impose the field-of-view constraint
    cone: bool  # impose the descent cone
    heliport: str | None = None  # request: "open", "close", "status", "positions"
    offset: tuple[float, float] = (0.0, 0.0)  # m, fly this far from the pad estimate (search)
    offset_velocity: tuple[float, float] = (0.0, 0.0)  # m/s, how fast that offset moves
    cone_radius: float | None = None  # m, the cone's radius at the pad (None: the controller's)


class Event(NamedTuple):
    t: float
    state: State
    reason: str
