"""The heliport's serial protocol (thesis Sect. 5.2.3) as a pure codec: bytes in, bytes out.

Host -> heliport, one ASCII letter: ``S`` (status), ``P`` (positions), ``O`` (open),
``C`` (close), ``I`` + four bytes (move to positions); ours: ``D`` (detach the servos, as the
thesis's conclusion proposes), ``M`` + mode byte (centering sequence), ``F`` (framed status).
Replies: ``S`` -> one of ``C O I B``; ``P`` -> four bytes 0 (open) .. 255 (closed); ``F`` ->
eight bytes ``A5 status p1 p2 p3 p4 flags crc`` (:func:`decode_framed`).  See
``firmware/heliport.c`` for the behaviour.
"""

from __future__ import annotations

from enum import Enum
from typing import NamedTuple

STATUS_QUERY = b"S"
POSITIONS_QUERY = b"P"
OPEN = b"O"
CLOSE = b"C"
DETACH = b"D"
SET_POSITIONS = b"I"
FRAMED_QUERY = b"F"
FRAME_SYNC = 0xA5
FRAME_LEN = 8
PULSE_MIN_US = 600  # flap open
PULSE_MAX_US = 2400  # flap closed


class ProtocolError(ValueError):
    """A reply that does not follow the protocol."""


class Status(Enum):
    CLOSED = "C"  # all flaps closed
    OPEN = "O"  # all flaps open
    AT_POSITIONS = "I"  # all flaps at the commanded positions
    BUSY = "B"  # some flap moving
    JAMMED = "J"  # a flap stalled short of its target (framed status only)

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


_S_LETTERS = "COIB"


def decode_status(reply: bytes) -> Status:
    """The reply to ``S``: one of ``C O I B``."""
    if len(reply) != 1:
        raise ProtocolError(f"status reply must be one byte, got {len(reply)} ({reply!r})")
    letter = chr(reply[0])
    if letter not in _S_LETTERS:
        raise ProtocolError(f"status reply {reply!r} is not one of C, O, I, B")
    return Status(letter)


class FramedStatus(NamedTuple):
    """The reply to ``F``."""

    status: Status  # the S letter, or JAMMED
    positions: tuple[int, int, int, int]  # 0..255: measured if ``feedback``, else commanded
    feedback: bool  # the potentiometers read inside their calibrated band
    attached: bool  # pulses are going out
    jammed: tuple[int, ...]  # the stalled flaps (0..3)


def crc8(data: bytes) -> int:
    """CRC-8, polynomial 0x07, initial value 0 (the firmware's)."""
    crc = 0
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def encode_framed(status: str, positions, feedback: bool, attached: bool,
                  jammed=()) -> bytes:
    """The ``F`` reply the firmware sends (for the in-process model and fake devices)."""
    flags = int(feedback) | (2 if attached else 0)
    for i in jammed:
        flags |= 1 << (4 + i)
    body = bytes([ord(status), *positions, flags])
    return bytes([FRAME_SYNC]) + body + bytes([crc8(body)])


def decode_framed(reply: bytes) -> FramedStatus:
    if len(reply) != FRAME_LEN:
        raise ProtocolError(f"framed status must be {FRAME_LEN} bytes, got {len(reply)} "
                            f"({reply!r})")
    if reply[0] != FRAME_SYNC:
        raise ProtocolError(f"framed status must start with 0xA5, got {reply!r}")
    if crc8(reply[1:7]) != reply[7]:
        raise ProtocolError(f"framed status fails its CRC ({reply!r}): desynchronised")
    try:
        status = Status(chr(reply[1]))
    except ValueError:
        raise ProtocolError(f"framed status letter {reply[1:2]!r} is not one of "
                            f"{', '.join(s.value for s in Status)}") from None
    flags = reply[6]
    if flags & 0x0C:
        raise ProtocolError(f"framed status flags {flags:#04x} set reserved bits")
    return FramedStatus(status, tuple(reply[2:6]), bool(flags & 1), bool(flags & 2),
                        tuple(i for i in range(4) if flags & (1 << (4 + i))))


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
