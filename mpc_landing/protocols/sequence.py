"""Sequence numbers modulo their width, with a rule for a jump: shared by the links (navdata)
and the emulators (AT commands), which must both take a restarted peer and never let one stray
number stop the stream."""

from __future__ import annotations


class SequenceGate:
    """Sequence numbers modulo ``2**bits``.  A number ahead of the last by at most
    ``max_gap`` is new; one behind it (or equal) is late or repeated and dropped.  A number
    further away is a jump: it is dropped, and taken as the new count only when the next
    number follows it within ``max_gap`` (a restarted drone or autopilot counts from 1 again:
    one packet is lost).  So one stray number is never a wall."""

    def __init__(self, bits: int = 32, max_gap: int = 1000):
        self.modulus, self.max_gap = 1 << bits, max_gap
        self.last: int | None = None
        self._jump: int | None = None  # a far number, waiting for the next to confirm it

    def accept(self, seq: int) -> bool:
        m = self.modulus
        seq %= m
        if self.last is None or 0 < (seq - self.last) % m <= self.max_gap:
            self.last, self._jump = seq, None
            return True
        if self._jump is not None and 0 < (seq - self._jump) % m <= self.max_gap:
            self.last, self._jump = seq, None  # the count restarted (or jumped) there
            return True
        behind = 0 <= (self.last - seq) % m <= self.max_gap
        self._jump = None if behind else seq
        return False
