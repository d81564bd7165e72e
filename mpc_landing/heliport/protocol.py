"""The heliport's serial protocol (thesis Sect. 5.2.3) as a pure codec: bytes in, bytes out.

Host -> heliport, one ASCII letter: ``S`` (status), ``P`` (positions), ``O`` (open),
``C`` (close), ``I`` + four bytes (move to positions), ``D`` (detach the servos; our addition,
the thesis's conclusion proposes it).  Replies: ``S`` -> one of ``C O I B``; ``P`` -> four
bytes 0 (open) .. 255 (closed).  See ``firmware/heliport.c`` for the behaviour.
"""

from __future__ import annotations

from enum import Enum

STATUS_QUERY = b"S"
POSITIONS_QUERY = b"P"
OPEN = b"O"
CLOSE = b"C"
DETACH = b"D"
SET_POSITIONS = b"I"
PULSE_MIN_US = 600  # flap open
PULSE_MAX_US = 2400  # flap closed


class ProtocolError(ValueError):
    """A reply that does not follow the protocol."""


class Status(Enum):
    CLOSED = "C"  # all flaps closed
    OPEN = "O"  # all flaps open
    AT_POSITIONS = "I"  # all flaps at the commanded positions
    BUSY = "B"  # some flap moving

    @property
    def letter(self) -> str:
        return self.value


def encode_set_positions(a: int, b: int, c: int, d: int) -> bytes:
    """``I`` followed by four positions 0 (open) .. 255 (closed)."""
    vals = (a, b, c, d)
    for i, v in enumerate(vals, start=1):
        if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v <= 255:
            raise ValueError(f"flap {i} position must be an integer 0..255, got {v!r}")
    return SET_POSITIONS + bytes(vals)


def decode_status(reply: bytes) -> Status:
    if len(reply) != 1:
        raise ProtocolError(f"status reply must be one byte, got {len(reply)} ({reply!r})")
    try:
        return Status(reply.decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        raise ProtocolError(f"status reply {reply!r} is not one of C, O, I, B") from None


def decode_positions(reply: bytes) -> tuple[int, int, int, int]:
    if len(reply) != 4:
        raise ProtocolError(f"positions reply must be four bytes, got {len(reply)} "
                            f"({reply!r})")
    return tuple(reply)  # type: ignore[return-value]


def position_to_pulse(x: int) -> int:
    """wp = round(120/17 x + 600) us (the firmware's integer rounding)."""
    return PULSE_MIN_US + (120 * x + 8) // 17


def pulse_to_position(wp: int) -> int:
    """p = round(17/120 wp - 85), clipped to 0..255 (the firmware's integer rounding)."""
    return max(0, min(255, (17 * wp - 10200 + 60) // 120))
