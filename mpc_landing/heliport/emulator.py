"""An in-process model of the heliport firmware, for fast simulations.

It mirrors ``firmware/heliport.c`` frame by frame (20 ms): the same commands, the same
motion (36 us of pulse per frame), the same Fig. 21 sequence, the same integer rounding.  A
differential test runs it against the real firmware on the simulated MCU over random
command sequences (``tests/test_heliport_firmware.py``), which keeps it honest.

It speaks bytes like the real thing: ``write(data)`` queues bytes, ``read()`` returns the
replies, ``advance(dt)`` lets simulated time pass.

Revision B's feedback is modelled as well: each servo is where the last frame's pulse sent it,
unless :meth:`FirmwareModel.jam` holds it short; ``F`` reports those measured positions, a
stall (``J``) and a lag (``B``) as the firmware does (``feedback=False``: a board without
potentiometers).
"""

from __future__ import annotations

from .protocol import (PULSE_MAX_US, PULSE_MIN_US, encode_framed, position_to_pulse,
                       pulse_to_position)

FRAME = 0.020  # s
STEP_US = 36
I_TIMEOUT_FRAMES = 5
JAM_TOL_US = 60  # measured - commanded beyond this, settled ...
JAM_FRAMES = 25  # ... for 0.5 s: a stalled flap
IDLE, OPENING, CLOSING, MOVING, SEQUENCE = range(5)
# Closing sequences, phase by phase: 1 = flap closed, 0 = open, None = stays where it is.
FIG21 = ((1, 1, None, None), (0, 0, 1, 1), (1, 1, 1, 1))  # the thesis's sequence (mode 0)
# Ours (mode 1, command M 1): Fig. 21's corner alternation twice, then all close.
CORNER_TWICE = ((1, 1, None, None), (0, 0, 1, 1), (1, 1, 0, 0), (0, 0, 1, 1), (1, 1, 1, 1))
SEQUENCES = {0: FIG21, 1: CORNER_TWICE}


class FirmwareModel:
    def __init__(self, sequences: dict | None = None, feedback: bool = True):
        self.sequences = dict(SEQUENCES if sequences is None else sequences)
        self.seq_mode = 0
        self.pos = [PULSE_MIN_US] * 4  # us
        self.target = list(self.pos)
        self.attached = True
        self.mode = IDLE
        self.phase = 0
        self.i_count = 0
        self.i_frames = 0
        self.i_bytes: list[int] = []
        self.m_wait = False
        self.feedback = feedback
        self.servo = list(self.pos)  # us, where each flap is (its potentiometer)
        self.limit = [PULSE_MAX_US + 1] * 4  # us, how far each flap can close (a jam)
        self.stall = [0] * 4  # settled frames away from the command
        self._out = bytearray()
        self._time = 0.0
        self._start_sequence()  # power-up: the Fig. 21 sequence

    # --- byte interface -----------------------------------------------------------------
    def write(self, data: bytes) -> None:
        for c in data:
            self._handle(c)

    def read(self) -> bytes:
        out, self._out = bytes(self._out), bytearray()
        return out

    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds pass (whole 20 ms frames)."""
        self._time += dt
        while self._time >= FRAME - 1e-12:
            self._time -= FRAME
            if (self.mode != IDLE or self.i_count or self.m_wait or self.pos != self.target
                    or self.servo != self.pos):
                self._frame()  # (an idle frame with the flaps where sent changes nothing)

    def jam(self, flap: int, at_us: int = 1800) -> None:
        """The mechanics: flap ``flap`` cannot close past ``at_us`` (a hull in its way)."""
        if not 0 <= flap < 4:
            raise ValueError(f"flap must be 0..3, got {flap}")
        self.limit[flap] = at_us
        self.servo[flap] = min(self.servo[flap], at_us)

    def free(self, flap: int) -> None:
        self.limit[flap] = PULSE_MAX_US + 1

    def settle(self, max_frames: int = 1000) -> int:
        """Run frames until nothing moves; returns the frames it took."""
        n = 0
        while self._status() == "B" and n < max_frames:
            self._frame()
            n += 1
        return n

    # --- what the firmware shows -----------------------------------------------------------
    @property
    def status(self) -> str:
        return self._status()

    @property
    def positions(self) -> tuple[int, int, int, int]:
        return tuple(pulse_to_position(p) for p in self.pos)  # type: ignore[return-value]

    @property
    def measured(self) -> tuple[int, ...] | None:
        """us per flap from the potentiometers, or None without feedback."""
        return tuple(self.servo) if self.feedback else None

    @property
    def jammed(self) -> tuple[int, ...]:
        return tuple(i for i in range(4) if self.stall[i] >= JAM_FRAMES)

    def framed(self) -> bytes:
        """The reply to ``F``."""
        jam = self.jammed
        if jam:
            status = "J"
        elif self.feedback and any(abs(m - p) > JAM_TOL_US for m, p in zip(self.servo, self.pos)):
            status = "B"  # a flap not yet where it was sent
        else:
            status = self._status()
        shown = self.servo if self.feedback else self.pos
        return encode_framed(status, [pulse_to_position(p) for p in shown], self.feedback,
                             self.attached, jam)

    @property
    def pulse_widths(self) -> tuple[int, ...] | None:
        """us per flap, or None while detached (no pulses)."""
        return tuple(min(PULSE_MAX_US, max(PULSE_MIN_US, p)) for p in self.pos) \
            if self.attached else None

    # --- firmware logic (see heliport.c) --------------------------------------------------
    def _at_targets(self) -> bool:
        return self.pos == self.target

    def _status(self) -> str:
        if self.mode != IDLE or not self._at_targets():
            return "B"
        if all(p == PULSE_MAX_US for p in self.pos):
            return "C"
        if all(p == PULSE_MIN_US for p in self.pos):
            return "O"
        return "I"

    def _phase_targets(self) -> list[int]:
        phase = self.sequences[self.seq_mode][self.phase]
        return [self.pos[i] if v is None else (PULSE_MAX_US if v else PULSE_MIN_US)
                for i, v in enumerate(phase)]

    def _start_sequence(self) -> None:
        self.mode, self.phase = SEQUENCE, 0
        self.target = self._phase_targets()

    def _pulsed(self) -> list[int]:
        """Where the pulses send the servos (a jam holds one short)."""
        if not self.attached:
            return list(self.servo)
        return [min(min(PULSE_MAX_US, max(PULSE_MIN_US, p)), lim)
                for p, lim in zip(self.pos, self.limit)]

    def _frame(self) -> None:
        self.servo = self._pulsed()  # the servos follow the last frame's pulses
        if self.i_count or self.m_wait:
            self.i_frames += 1
            if self.i_frames > I_TIMEOUT_FRAMES:
                self.i_count, self.m_wait = 0, False
        for i in range(4):
            p, t = self.pos[i], self.target[i]
            if p < t:
                p = p + STEP_US if t - p > STEP_US else t
            elif p > t:
                p = p - STEP_US if p - t > STEP_US else t
            self.pos[i] = p
        if self._at_targets():
            if (self.mode == SEQUENCE
                    and self.phase + 1 < len(self.sequences[self.seq_mode])):
                self.phase += 1
                self.target = self._phase_targets()
            else:
                self.mode = IDLE
        for i in range(4):
            settled = self.attached and self.pos[i] == self.target[i]
            away = abs(self.servo[i] - self.pos[i]) > JAM_TOL_US
            self.stall[i] = min(self.stall[i] + 1, 255) if (
                self.feedback and settled and away) else 0

    def _handle(self, c: int) -> None:
        if self.m_wait:
            self.m_wait = False
            if c in self.sequences:
                self.seq_mode = c
            return
        if self.i_count:
            self.i_bytes.append(c)
            self.i_count += 1
            if self.i_count > 4:
                self.i_count = 0
                self.target = [position_to_pulse(x) for x in self.i_bytes]
                self.mode = MOVING
                self.attached = True
            return
        ch = chr(c)
        if ch == "S":
            self._out += self._status().encode()
        elif ch == "P":
            self._out += bytes(self.positions)
        elif ch == "F":
            self._out += self.framed()
        elif ch == "O":
            self.target = [PULSE_MIN_US] * 4
            self.mode = OPENING
            self.attached = True
        elif ch == "C":
            if self.mode in (OPENING, SEQUENCE, CLOSING) or self._status() == "C":
                return
            self.attached = True
            if self._status() == "O":
                self._start_sequence()
            else:
                self.target = [PULSE_MAX_US] * 4
                self.mode = CLOSING
        elif ch == "I":
            self.i_count, self.i_frames, self.i_bytes = 1, 0, []
        elif ch == "D":
            self.attached = False
        elif ch == "M":
            self.m_wait, self.i_frames = True, 0
