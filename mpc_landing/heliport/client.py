"""pyserial driver for the heliport (9600 bps 8N1), with deadlines and bounded retries.

Every error is a :class:`HeliportError` saying what the heliport did or did not answer (a
vanished device, an OS or serial failure included)::

    with HeliportClient("/dev/ttyUSB0") as h:
        h.open(); h.wait_for(Status.OPEN, 3.0)
        h.close(); h.wait_for(Status.CLOSED, 5.0); print(h.framed_status())

Desynchronisation: before every request the input is drained -- of what is waiting, and after
a reply that came incomplete or wrong, until the line has been quiet for ``quiet`` s (a late
reply to the last request must not answer this one); an unframed reply (``S``, ``P``) with
more bytes behind it within ``quiet`` is refused as desynchronised.  A one-byte ``S`` reply
still cannot prove where it came from, so :meth:`verified_status` (and :meth:`wait_for`) use
the framed status ``F`` (sync byte, CRC-8) when the heliport has it; with the thesis's ``S``
alone, :meth:`wait_for` wants the same answer twice in a row.
"""

from __future__ import annotations

import time

import serial

from .protocol import (CLOSE, DETACH, FRAME_LEN, FRAMED_QUERY, OPEN, POSITIONS_QUERY,
                       STATUS_QUERY, FramedStatus, ProtocolError, Status, decode_framed,
                       decode_positions, decode_status, encode_set_positions)


class HeliportError(RuntimeError):
    """The heliport answered wrongly, or not at all, or the link failed."""


class HeliportTimeout(HeliportError):
    """No (complete) answer in time."""


# What a vanished or failing device raises from pyserial: SerialException, OSError,
# termios.error (from tcsetattr/tcflush, not an OSError), and TypeError/ValueError from a port
# whose descriptor is already gone.
_LINK_ERRORS: tuple = (serial.SerialException, OSError, ValueError, TypeError)
try:
    import termios

    _LINK_ERRORS += (termios.error,)
except ImportError:  # pragma: no cover - not POSIX
    pass


class HeliportClient:
    def __init__(self, port: str, timeout: float = 2.0, retries: int = 2,
                 baudrate: int = 9600, quiet: float = 0.01):
        for name, v in (("timeout", timeout), ("quiet", quiet)):
            if not (isinstance(v, (int, float)) and 0 < v < 3600):
                raise ValueError(f"{name} must be in (0, 3600) s, got {v!r}")
        if not (isinstance(retries, int) and 0 <= retries <= 100):
            raise ValueError(f"retries must be an integer 0..100, got {retries!r}")
        self.timeout, self.retries, self.quiet = float(timeout), retries, float(quiet)
        self.port = port
        self._dirty = False  # the last reply was incomplete or wrong: resynchronise first
        self._framed: bool | None = None  # the heliport answers F (None: not known yet)
        try:
            self._s = serial.Serial(port, baudrate, bytesize=8, parity="N", stopbits=1,
                                    timeout=timeout, write_timeout=timeout, xonxoff=False,
                                    rtscts=False)
        except _LINK_ERRORS as exc:
            raise HeliportError(f"cannot open serial port {port}: {exc}") from None

    def close_port(self) -> None:
        try:
            self._s.close()
        except _LINK_ERRORS:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close_port()

    # --- the line ------------------------------------------------------------------------
    def _lost(self, what: str, exc: BaseException) -> HeliportError:
        return HeliportError(f"heliport link on {self.port} failed while {what}: "
                             f"{type(exc).__name__}: {exc}")

    def _drain(self, deadline: float) -> None:
        """Drop waiting input; after a bad reply, until ``quiet`` s pass without a byte (or
        the deadline)."""
        try:
            self._s.reset_input_buffer()
            if not self._dirty:
                return
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    return
                self._s.timeout = min(self.quiet, left)
                if not self._s.read(256):
                    self._dirty = False
                    return
        except _LINK_ERRORS as exc:
            raise self._lost("draining stale input", exc) from None

    def _write(self, data: bytes) -> None:
        try:
            self._s.write(data)
            self._s.flush()
        except serial.SerialTimeoutException:
            raise HeliportTimeout(f"heliport did not take {data[:1].decode()} within "
                                  f"{self.timeout} s (write timed out)") from None
        except _LINK_ERRORS as exc:
            raise self._lost(f"sending {data[:1].decode()}", exc) from None

    def _read(self, n: int, deadline: float) -> bytes:
        got = b""
        try:
            while len(got) < n:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._s.timeout = left
                chunk = self._s.read(n - len(got))
                if not chunk:
                    break
                got += chunk
        except _LINK_ERRORS as exc:
            raise self._lost("reading a reply", exc) from None
        return got

    def _trailing(self) -> bool:
        """More bytes arrive within ``quiet`` s: the reply just read was not this one's."""
        try:
            self._s.timeout = self.quiet
            return bool(self._s.read(1))
        except _LINK_ERRORS as exc:
            raise self._lost("reading a reply", exc) from None

    def _query(self, request: bytes, n: int, decode, until: float | None = None,
               tries: int | None = None):
        """Ask ``request``, read ``n`` bytes and decode them; up to ``retries`` more tries,
        none of them begun past ``until`` (monotonic s) if given."""
        last = None
        tries = self.retries + 1 if tries is None else tries
        for _ in range(tries):
            now = time.monotonic()
            if until is not None and now >= until and last is not None:
                break
            # the first try always has a full window: a late call still gets one answer
            deadline = now + self.timeout if until is None or last is None else \
                min(now + self.timeout, until)
            self._drain(deadline)
            self._write(request)
            reply = self._read(n, deadline)
            if len(reply) < n:
                self._dirty = True
                last = (f"heliport did not answer {request.decode()} completely within "
                        f"{deadline - now:.3g} s: got {len(reply)} of {n} bytes {reply!r}")
                continue
            if request != FRAMED_QUERY and self._trailing():
                self._dirty = True
                last = (f"heliport answered {request.decode()} wrongly: {reply!r} came with "
                        f"more bytes behind it (desynchronised)")
                continue
            try:
                return decode(reply)
            except ProtocolError as exc:
                self._dirty = True
                last = f"heliport answered {request.decode()} wrongly: {exc}"
        kind = HeliportTimeout if last and "did not answer" in last else HeliportError
        raise kind(f"{last} ({tries} tries at most)")

    # --- queries ---------------------------------------------------------------------------
    def status(self, until: float | None = None) -> Status:
        """The thesis's ``S``: the status of the commanded positions."""
        return self._query(STATUS_QUERY, 1, decode_status, until)

    def positions(self, until: float | None = None) -> tuple[int, int, int, int]:
        return self._query(POSITIONS_QUERY, 4, decode_positions, until)

    def framed_status(self, until: float | None = None) -> FramedStatus:
        """``F`` (revision B firmware): status, measured positions, a jam, with a CRC.
        :class:`HeliportTimeout` from a heliport that does not answer it."""
        f = self._query(FRAMED_QUERY, FRAME_LEN, decode_framed, until)
        self._framed = True
        return f

    def verified_status(self, until: float | None = None) -> Status:
        """The framed status's letter when the heliport answers ``F`` (a reply that proves
        its origin), else ``S``'s.  The first call finds out which (one ``F`` request, not
        counted against ``until``)."""
        if self._framed is None:
            try:
                return self._query(FRAMED_QUERY, FRAME_LEN, decode_framed, None,
                                   tries=1).status
            except HeliportTimeout:
                self._framed = False
            else:
                self._framed = True
        if self._framed:
            return self.framed_status(until).status
        return self.status(until)

    # --- commands (no reply) --------------------------------------------------------------
    def open(self) -> None:
        self._write(OPEN)

    def close(self) -> None:
        self._write(CLOSE)

    def detach(self) -> None:
        self._write(DETACH)

    def set_positions(self, a: int, b: int, c: int, d: int) -> None:
        self._write(encode_set_positions(a, b, c, d))

    def wait_for(self, status: Status, timeout: float, poll: float = 0.05) -> Status:
        """Poll until the heliport answers ``status`` (framed when it can); returns within
        ``timeout`` plus one request (``self.timeout``), else :class:`HeliportTimeout` with
        the last answer."""
        if not (isinstance(timeout, (int, float)) and 0 < timeout < 3600):
            raise ValueError(f"timeout must be in (0, 3600) s, got {timeout!r}")
        until = time.monotonic() + timeout
        last: Status | str = "nothing"
        seen = 0  # the same answer in a row
        while True:
            try:
                now = self.verified_status(until)
            except HeliportTimeout as exc:
                now = f"no answer ({exc})"
            seen = seen + 1 if now == last else 1
            last = now
            if last == status and (self._framed or seen >= 2):
                return last
            if time.monotonic() >= until:
                shown = last.letter if isinstance(last, Status) else last
                raise HeliportTimeout(f"heliport still answers {shown} after {timeout} s, "
                                      f"expected {status.letter}")
            time.sleep(min(poll, max(until - time.monotonic(), 0.0)))
