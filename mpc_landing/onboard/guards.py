"""The sequencer's guards: plain functions of its :class:`~.states.Inputs` (unit-tested),
judging a descent against the heliport's working space (:mod:`mpc_landing.heliport.workspace`)."""

from __future__ import annotations

import math

from ..heliport.workspace import workspace_half_side
from ..units import fold_quarter
from .states import Inputs, SequencerSettings

def predicted_touchdown_error(inp: Inputs) -> float:
    """2-sigma of the estimate plus the present horizontal error (m).  (Adding the drift an
    air-velocity error could cause in the blind descent cost landings: docs/results.md.)"""
    return 2.0 * inp.rel_std + math.hypot(*inp.rel)


def _within(inp: Inputs, margin: float) -> bool:
    return predicted_touchdown_error(inp) < margin * workspace_half_side(inp.yaw_offset)


def go_for_descent(inp: Inputs, s: SequencerSettings) -> bool:
    return _within(inp, s.go_margin)


def descent_holds(inp: Inputs, s: SequencerSettings) -> bool:
    """A descent under way goes on: the predicted error within the (wider) hold margin."""
    return _within(inp, s.go_hold_margin)


def predicted_contact_error(inp: Inputs, s: SequencerSettings) -> float:
    """Where the drone meets the pad if drone and pad keep their velocities (m from its
    centre): the time to contact is the height over the sink (at least ``final_sink``)."""
    tc = max(inp.height, 0.0) / max(-inp.vz, s.final_sink)
    return math.hypot(inp.rel[0] + tc * inp.rel_velocity[0],
                      inp.rel[1] + tc * inp.rel_velocity[1])


def touchdown_would_miss(inp: Inputs, s: SequencerSettings) -> bool:
    """The sink under way would put the hull outside the working space (a gust the tilt
    limit cannot hold, docs/results.md), and there is height left to climb away."""
    return inp.height > s.miss_floor and predicted_contact_error(inp, s) > \
        s.miss_margin * workspace_half_side(inp.yaw_offset)


def at_the_pad(inp: Inputs, s: SequencerSettings) -> bool:
    """The height is the pad's (a contact when it holds)."""
    return inp.height <= s.contact_height


def pad_ran_away(inp: Inputs, s: SequencerSettings) -> bool:
    return math.hypot(*inp.rel) > s.go_around_factor * max(
        workspace_half_side(inp.yaw_offset), 0.1)


def aligned(inp: Inputs, s: SequencerSettings) -> bool:
    a = fold_quarter(inp.yaw_offset)
    return abs(a) <= s.align_tolerance


CLOSED_MEASURED = 247  # a measured flap at or above this is closed (60 us of 1800, as F's B)


def centering_verified(inp: Inputs) -> bool:
    return inp.heliport_status == "C" and inp.heliport_positions == (255, 255, 255, 255)


def judge_centering(inp: Inputs) -> tuple[str | None, str | None, str]:
    """After the close request: ``(request, verdict, reason)``.  ``request`` is the heliport
    query still needed (``framed``, or ``status`` / ``positions`` from the thesis firmware,
    which has no F), ``verdict`` None (not yet), "measured", "unverified" or "failed"."""
    if inp.heliport_framed_unsupported:  # the thesis firmware: only commanded positions
        if inp.heliport_status != "C":
            return "status", None, ""
        if inp.heliport_positions is None:
            return "positions", None, ""
        if centering_verified(inp):
            return None, "unverified", ("flaps commanded closed (unverified): S = C, "
                                        "P = 255 255 255 255")
        return None, "failed", f"centering not verified: P = {inp.heliport_positions}"
    f = inp.heliport_framed
    if f is None or f.status.value == "B":
        return "framed", None, ""
    if f.status.value == "J":
        flaps = ", ".join(f"{i + 1} at {f.positions[i]}" for i in f.jammed)
        return None, "failed", (f"flap stalled short of closed ({flaps}): the hull is not "
                                f"centred")
    if f.status.value != "C":
        return "framed", None, ""
    if not f.feedback:
        return None, "unverified", ("flaps commanded closed (unverified): the heliport has "
                                    "no flap feedback")
    if min(f.positions) >= CLOSED_MEASURED:
        return None, "measured", f"centered: measured positions {f.positions}"
    return None, "failed", f"centering not verified: measured positions {f.positions}"


def nearest_alignment(yaw_offset: float) -> float:
    """The yaw offset (multiple of 90 deg) the square hull aligns to with the least turn."""
    q = math.pi / 2
    return round(yaw_offset / q) * q
