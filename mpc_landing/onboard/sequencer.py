"""The landing state machine: approach, align, descend only when it is safe, touch down,
centre, and verify the centering before reporting success.

States (PX4's precision-land structure, extended with the cooperative heliport)::

    IDLE -> TAKEOFF -> OPEN -> ACQUIRE -> APPROACH -> ALIGN -> DESCEND -> FINAL -> TOUCHDOWN
         -> CENTER -> DONE                      (FAILED from anywhere, with a reason)

Guards, one per transition, are plain functions of :class:`Inputs` (:mod:`.guards`).  The
descent is a go/no-go on the *predicted touchdown error* -- the estimate's 2-sigma horizontal
uncertainty plus the present tracking error -- against the heliport's working space for the
present yaw offset (Table 2, recomputed by the centering physics), not a fixed radius.
Recoveries: a lost target climbs and re-acquires (bounded retries); a pad running away during
the descent triggers a go-around, and so does a blind final descent whose predicted contact
point (the drift extrapolated over the time to contact) leaves the working space; every state
has a timeout; a silent or faulty heliport, or a
centering that does not verify, ends in FAILED.  "Centered" means *measured*: the framed status
``F`` of a heliport with flap feedback says C with the potentiometers at closed; a stalled flap
(``J``, a jam) is a failure.  A heliport without feedback (flags) or without ``F`` (the thesis
firmware: ``S -> C`` and ``P -> 255 255 255 255``) ends DONE with "flaps commanded closed
(unverified)", and :attr:`Sequencer.centering` says "unverified".

Target mode (``Sequencer(settings, target=True)``: the autopilot's own precision landing
flies, the lander streams the pad)::

    IDLE -> TAKEOFF -> OPEN -> APPROACH [-> ALIGN] -> FINAL -> TOUCHDOWN -> CENTER -> DONE

APPROACH and FINAL are the autopilot's landing on the streamed target (no timeout: the
trial's duration bounds them); once the camera tracks the pad at a yaw offset beyond
``align_tolerance``, ALIGN holds and turns to the nearest of the hull's four headings (neither
autopilot turns to the target while it lands, and the square hull centres only within a few
degrees of yaw, Table 2), for at most ``target_align_timeout``.  Touchdown, centering and its
verification are the offboard mode's.

The clock is injected (``t`` of every :meth:`Sequencer.step`); entry times are kept.
"""

from __future__ import annotations

import math
from .states import Event, Inputs, Outputs, SequencerSettings, State
from .guards import (aligned, at_the_pad, descent_holds, go_for_descent, judge_centering,
                     nearest_alignment, pad_ran_away, predicted_touchdown_error,
                     touchdown_would_miss)


# state groups (module constants: the step runs every plant step)
_ENDED = (State.DONE, State.FAILED)
_ON_PAD = (State.TOUCHDOWN, State.CENTER)  # no battery abort: the motors are off
_CONTACT_IS_TOUCHDOWN = (State.OPEN, State.ACQUIRE, State.APPROACH, State.ALIGN)  # (a climb
# that starts low, a retry from the blind zone, may meet the pad first: the centering judges it)
_ACTIVE = frozenset(State) - {State.IDLE, State.DONE, State.FAILED}  # failure checks apply

# --- the machine ----------------------------------------------------------------------------

class Sequencer:
    def __init__(self, settings: SequencerSettings = SequencerSettings(), target: bool = False):
        self.s = settings
        self.target = target
        self._timeouts = dict(settings.timeouts)
        if target:  # (the autopilot's landing: the trial's duration bounds it)
            self._timeouts.pop(State.APPROACH, None)
            self._timeouts.pop(State.FINAL, None)
        self._transitions = _TARGET_TRANSITIONS if target else _TRANSITIONS
        self._outputs = _TARGET_OUTPUTS if target else _OUTPUTS
        self.state = State.IDLE
        self.entered = 0.0
        self.events: list[Event] = []
        self.retries = 0
        self.failure: str | None = None
        self._since: dict[str, float | None] = {}
        self._hold_height: float | None = None
        self._yaw_target = 0.0
        self._committed = False
        self._contact, self._contact_how = False, ""  # (this step's contact, and how it came)
        self._sinking = False  # DESCEND: the go came and the error stays within the hold margin
        self._paused_at: float | None = None  # m, DESCEND: the height a pause holds
        self._closest = None
        self._seen = False  # the camera has tracked the pad (a retry searches at once)
        self._now = 0.0
        self.centering: str | None = None  # "measured" or "unverified" once DONE

    @property
    def done(self) -> bool:
        return self.state in _ENDED

    def _go(self, t: float, state: State, reason: str) -> None:
        self.state, self.entered = state, t
        self.events.append(Event(t, state, reason))
        self._since = {}
        self._committed = False  # a committed descent belongs to one DESCEND
        self._sinking = False
        self._paused_at = None
        self._closest = None  # ACQUIRE: (distance, t) of its last progress
        if state == State.FAILED:
            self.failure = reason

    def _clock_from(self, st: State, inp: Inputs) -> float:
        """Where a state's timeout counts from: its entry; for ACQUIRE, the last time the
        estimated distance to the pad shrank by ``acquire_progress`` (a chase that closes is
        not timed out)."""
        if st != State.ACQUIRE:
            return self.entered
        d = math.hypot(*inp.rel)
        if self._closest is None or d < self._closest[0] - self.s.acquire_progress:
            self._closest = (d, self._now)
        return max(self.entered, self._closest[1])

    def _held(self, key: str, cond: bool, t: float, duration: float) -> bool:
        """``cond`` has held continuously for ``duration`` s."""
        if not cond:
            self._since[key] = None
            return False
        since = self._since.get(key)
        if since is None:
            since = self._since[key] = t
        return t - since >= duration

    def _retry(self, t: float, reason: str, inp: Inputs) -> None:
        self.retries += 1
        if self.retries > self.s.max_retries:
            self._go(t, State.FAILED, f"{reason}; {self.s.max_retries} retries used")
        else:
            self._hold_height = min(inp.height + self.s.search_climb, self.s.max_search_height)
            self._go(t, State.ACQUIRE, f"{reason}: climb and re-acquire "
                     f"(retry {self.retries}/{self.s.max_retries})")

    def _search_offset(self, inp: Inputs) -> tuple[tuple[float, float], tuple[float, float]]:
        """The spiral's offset from the pad estimate (m) and its velocity (m/s, the
        controller's feed-forward: the spiral moves on top of the pad)."""
        s = self.s
        if inp.tracking:
            self._since["search"] = None
            self._seen = True
            return (0.0, 0.0), (0.0, 0.0)
        since = self._since.get("search")
        if since is None:  # (before the first fix its clock starts over the expected pad, not
            if not self._seen and math.hypot(*inp.rel) > s.search_near:  # during the chase)
                return (0.0, 0.0), (0.0, 0.0)
            since = self._since["search"] = self._now
        dt = self._now - since - s.search_delay
        if dt <= 0:
            return (0.0, 0.0), (0.0, 0.0)
        g, w = s.search_growth, s.search_rate
        r, a = g * dt, w * dt
        c, sn = math.cos(a), math.sin(a)
        return (r * c, r * sn), (g * c - r * w * sn, g * sn + r * w * c)

    def start(self, t: float) -> None:
        self._go(t, State.TAKEOFF, "start")

    def fail(self, t: float, reason: str) -> None:
        """An outside failure (e.g. the vehicle came down off the pad)."""
        self._go(t, State.FAILED, reason)

    def step(self, t: float, inp: Inputs) -> Outputs:
        s, st = self.s, self.state
        self._now = t
        if st in _ACTIVE:
            if inp.heliport_error is not None:
                self._go(t, State.FAILED, f"heliport: {inp.heliport_error}")
            elif inp.battery < s.min_battery and st not in _ON_PAD:
                self._go(t, State.FAILED, f"battery low ({100 * inp.battery:.0f} %)")
            elif st in self._timeouts and t - self._clock_from(st, inp) > self._timeouts[st]:
                self._go(t, State.FAILED, f"timeout in {st.value} after "
                         f"{self._timeouts[st]:.0f} s" + (" without closing on the pad"
                                                          if st == State.ACQUIRE else ""))
            elif st == State.ACQUIRE and t - self.entered > s.acquire_max:
                self._go(t, State.FAILED, f"still chasing the pad after {s.acquire_max:.0f} s")
        # contact: the vehicle says it landed, or its height stayed at the pad's (PX4's land
        # detector waits for a thrust the sink's hold never reaches: seen on PX4 1.17 SITL)
        held = self._held("contact", at_the_pad(inp, s), t, s.contact_hold)
        self._contact = inp.on_ground or held
        self._contact_how = "" if inp.on_ground or not held else \
            f" ({inp.height:.2f} m above the pad for {s.contact_hold:g} s)"
        if self._contact and self.state in _CONTACT_IS_TOUCHDOWN:
            self._go(t, State.TOUCHDOWN, f"contact in {self.state.value}{self._contact_how}")
        transition = self._transitions.get(self.state)
        req = transition(self, t, inp) if transition is not None else None
        return self._outputs.get(self.state, Sequencer._out_land)(self, inp, req)

    # --- transitions: one per state, each returns the heliport request (or None) -----------
    def _takeoff(self, t: float, inp: Inputs) -> str | None:
        if inp.height >= self.s.takeoff_height - 0.05:
            self._go(t, State.OPEN, f"at {inp.height:.2f} m")
            return "open"
        return None

    def _open(self, t: float, inp: Inputs) -> str | None:
        if inp.heliport_status != "O":
            return "status"
        self._hold_height = None
        self._go(t, State.ACQUIRE, "heliport open")
        return None

    def _acquire(self, t: float, inp: Inputs) -> None:
        if self._held("track", inp.tracking, t, self.s.acquire_fixes_time):
            self._hold_height = None
            self._go(t, State.APPROACH, "target acquired")

    def _approach(self, t: float, inp: Inputs) -> None:
        s = self.s
        if not inp.tracking:
            self._retry(t, "target lost", inp)
        elif self._held("near", math.hypot(*inp.rel) < s.approach_radius, t, s.approach_hold):
            self._yaw_target = nearest_alignment(inp.yaw_offset)
            self._go(t, State.ALIGN, f"within {s.approach_radius} m")

    def _align(self, t: float, inp: Inputs) -> None:
        if not inp.tracking:
            self._retry(t, "target lost", inp)
        elif aligned(inp, self.s):
            self._go(t, State.DESCEND, f"yaw offset "
                     f"{math.degrees(inp.yaw_offset - self._yaw_target):.1f} deg")

    def _descend(self, t: float, inp: Inputs) -> None:
        s = self.s
        if self._contact:  # a committed sink reached the pad
            self._go(t, State.TOUCHDOWN, "contact during the committed descent" +
                     self._contact_how)
        elif not inp.tracking and not (self._committed and inp.height <= s.final_height):
            self._retry(t, "target lost", inp)  # (committed below the camera: blind, as FINAL)
        elif self._held("away", pad_ran_away(inp, s), t, s.go_around_time):
            self._retry(t, "pad ran away: go around", inp)
        elif inp.height <= s.final_height and go_for_descent(inp, s):
            self._go(t, State.FINAL, f"predicted touchdown error "
                     f"{predicted_touchdown_error(inp):.3f} m")

    def _final(self, t: float, inp: Inputs) -> None:
        if self._contact:
            self._go(t, State.TOUCHDOWN, "contact" + self._contact_how)
        elif self._held("miss", touchdown_would_miss(inp, self.s), t, self.s.miss_hold):
            self._retry(t, "touchdown would miss: go around", inp)

    def _touchdown(self, t: float, inp: Inputs) -> str | None:
        if inp.on_ground:
            self._go(t, State.CENTER, "motors off; close the flaps")
            return "close"
        return None

    def _center(self, t: float, inp: Inputs) -> str | None:
        request, verdict, reason = judge_centering(inp)
        if verdict == "failed":
            self._go(t, State.FAILED, reason)
        elif verdict is not None:
            self._done(t, verdict, reason)
        return request

    # --- target mode's transitions (the autopilot flies) ----------------------------------
    def _target_takeoff(self, t: float, inp: Inputs) -> str | None:
        if not inp.on_ground:  # (the trial waited for the autopilot's own take-off)
            self._go(t, State.OPEN, f"airborne at {inp.height:.2f} m")
            # the pre-flight opened the flaps: check them, do not run their sequence again
            # (the vehicle holds meanwhile, and a moving pad would drive off)
            return "status"
        return None

    def _target_open(self, t: float, inp: Inputs) -> str | None:
        if inp.heliport_status != "O":
            return "status"
        self._go(t, State.APPROACH, "heliport open: precision landing on the streamed target")
        return None

    def _target_approach(self, t: float, inp: Inputs) -> None:
        if inp.tracking and not aligned(inp, self.s):
            self._yaw_target = nearest_alignment(inp.yaw_offset)
            self._go(t, State.ALIGN, f"yaw offset {math.degrees(inp.yaw_offset):.1f} deg")

    def _target_align(self, t: float, inp: Inputs) -> None:
        if aligned(inp, self.s) or t - self.entered > self.s.target_align_timeout:
            self._go(t, State.FINAL, f"precision landing (yaw offset "
                     f"{math.degrees(inp.yaw_offset):.1f} deg)")

    def _target_final(self, t: float, inp: Inputs) -> None:
        if inp.on_ground:
            self._go(t, State.TOUCHDOWN, "the autopilot reports it is on the ground")

    def _out_target(self, inp: Inputs, req: str | None) -> Outputs:
        return Outputs("target", 0.0, self._yaw_target, False, False, req)

    def _out_target_approach(self, inp: Inputs, req: str | None) -> Outputs:
        # (the autopilot flies over the estimate; without a fix for search_delay, over the
        # spiral around it, as ACQUIRE searches offboard)
        return Outputs("target", 0.0, self._yaw_target, False, False, req,
                       *self._search_offset(inp))

    def _done(self, t: float, how: str, reason: str) -> None:
        self.centering = how
        self._go(t, State.DONE, reason)

    # --- outputs: what each state (entered or kept this step) asks for ----------------------
    def _out_climb(self, inp: Inputs, req: str | None) -> Outputs:
        return Outputs("climb", self.s.takeoff_height, 0.0, False, False, req)

    def _out_open(self, inp: Inputs, req: str | None) -> Outputs:
        # airborne: keep over the pad's estimate while the flaps open
        return Outputs("track", self.s.takeoff_height, inp.yaw_offset, False, False, req)

    def _out_acquire(self, inp: Inputs, req: str | None) -> Outputs:
        # search high: the bottom camera sees more of the floor (PX4 climbs to search too)
        h = self._hold_height if self._hold_height is not None else self.s.search_height
        # fly to where the pad is expected (the estimate, from a prior until a fix), and when
        # nothing is seen there, spiral out around it
        return Outputs("track", h, inp.yaw_offset, False, False, req, *self._search_offset(inp))

    def _out_approach(self, inp: Inputs, req: str | None) -> Outputs:
        return Outputs("track", self.s.approach_height, inp.yaw_offset, True, False, req)

    def _out_align(self, inp: Inputs, req: str | None) -> Outputs:
        return Outputs("track", self.s.approach_height, self._yaw_target, True, False, req)

    def _out_descend(self, inp: Inputs, req: str | None) -> Outputs:
        s = self.s
        go = go_for_descent(inp, s)
        if go and inp.height < 2.0 * s.final_height:
            self._committed = True  # sink through the blind zone: no stopping halfway
        # (hysteresis: once the go came, the sink goes on while the predicted error stays
        # under the hold margin; a go that flickers on single steps made no progress)
        self._sinking = go or (self._sinking and descent_holds(inp, s))
        if self._committed:
            h = -s.final_sink_depth
        elif not self._sinking:
            # hold until the predicted touchdown error allows, at the height the pause began
            # (the present height held nothing: PX4's EKF-biased vertical speed climbed 0.8 m)
            # (and never above the approach height: an ALIGN ended high goes on down to it)
            if self._paused_at is None:
                self._paused_at = min(inp.height, s.approach_height)
            h = self._paused_at
        else:
            h = max(s.final_height - 0.05, inp.height - 0.5)
        if self._sinking or self._committed:
            self._paused_at = None
        return Outputs("track", h, self._yaw_target, True, True, req)

    def _out_final(self, inp: Inputs, req: str | None) -> Outputs:
        # below the camera: down at the sink limit (short blind time), tracking the estimate;
        # the descent cone stays on, narrowed, down to its floor: the last centimetres come down
        # only as fast as the error shrinks (S1's p95 136 -> 107-119 mm, docs/results.md)
        s = self.s
        return Outputs("track", -s.final_sink_depth, self._yaw_target, False,
                       inp.height > s.final_cone_floor, req, cone_radius=s.final_cone_radius)

    def _out_land(self, inp: Inputs, req: str | None) -> Outputs:
        return Outputs("land", 0.0, self._yaw_target, False, False, req)

    def _out_touchdown(self, inp: Inputs, req: str | None) -> Outputs:
        # (on the pad, the impact's transient settling before the vehicle's own landing)
        if self._now - self.entered < self.s.touchdown_settle:
            return Outputs("sink", 0.0, self._yaw_target, False, False, req)
        return self._out_land(inp, req)


# Dispatch by state (dicts of the methods: the step runs every plant step).
_TRANSITIONS = {State.TAKEOFF: Sequencer._takeoff, State.OPEN: Sequencer._open,
                State.ACQUIRE: Sequencer._acquire, State.APPROACH: Sequencer._approach,
                State.ALIGN: Sequencer._align, State.DESCEND: Sequencer._descend,
                State.FINAL: Sequencer._final, State.TOUCHDOWN: Sequencer._touchdown,
                State.CENTER: Sequencer._center}
_OUTPUTS = {State.IDLE: Sequencer._out_climb, State.TAKEOFF: Sequencer._out_climb,
            State.OPEN: Sequencer._out_open, State.ACQUIRE: Sequencer._out_acquire,
            State.APPROACH: Sequencer._out_approach, State.ALIGN: Sequencer._out_align,
            State.DESCEND: Sequencer._out_descend, State.FINAL: Sequencer._out_final,
            State.TOUCHDOWN: Sequencer._out_touchdown}
_TARGET_TRANSITIONS = {State.TAKEOFF: Sequencer._target_takeoff,
                       State.OPEN: Sequencer._target_open,
                       State.APPROACH: Sequencer._target_approach,
                       State.ALIGN: Sequencer._target_align, State.FINAL: Sequencer._target_final,
                       State.TOUCHDOWN: Sequencer._touchdown, State.CENTER: Sequencer._center}
_TARGET_OUTPUTS = {**dict.fromkeys((State.IDLE, State.TAKEOFF, State.OPEN, State.ALIGN,
                                    State.FINAL), Sequencer._out_target),
                   State.APPROACH: Sequencer._out_target_approach}
