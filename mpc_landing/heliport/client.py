"""pyserial driver for the heliport (9600 bps 8N1), with timeouts and bounded retries.

Every error says what the heliport did or did not answer::

    with HeliportClient("/dev/ttyUSB0") as h:
        h.open(); h.wait_for(Status.OPEN, 3.0)
        h.close(); h.wait_for(Status.CLOSED, 5.0); print(h.positions())
"""

from __future__ import annotations

import time

import serial

from .protocol import (CLOSE, DETACH, OPEN, POSITIONS_QUERY, STATUS_QUERY, ProtocolError,
                       Status, decode_positions, decode_status, encode_set_positions)


class HeliportError(RuntimeError):
    """The heliport answered wrongly, or not at all."""


class HeliportTimeout(HeliportError):
    """No (complete) answer in time."""


class HeliportClient:
    def __init__(self, port: str, timeout: float = 2.0, retries: int = 2,
                 baudrate: int = 9600):
        if not timeout > 0:
            raise ValueError(f"timeout must be > 0 s, got {timeout}")
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries}")
        self.timeout, self.retries = timeout, retries
        try:
            self._s = serial.Serial(port, baudrate, bytesize=8, parity="N", stopbits=1,
                                    timeout=timeout, xonxoff=False, rtscts=False)
        except (serial.SerialException, OSError) as exc:
            raise HeliportError(f"cannot open serial port {port}: {exc}") from None
        self.port = port

    def close_port(self) -> None:
        self._s.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close_port()

    # --- queries ------------------------------------------------------------------------
    def _query(self, request: bytes, n: int, decode):
        last = None
        for attempt in range(self.retries + 1):
            self._s.reset_input_buffer()  # drop stale or garbage bytes
            self._s.write(request)
            self._s.flush()
            reply = self._s.read(n)
            if len(reply) < n:
                last = (f"heliport did not answer {request.decode()} completely within "
                        f"{self.timeout} s: got {len(reply)} of {n} bytes {reply!r}")
                continue
            try:
                return decode(reply)
            except ProtocolError as exc:
                last = f"heliport answered {request.decode()} wrongly: {exc}"
        kind = HeliportTimeout if last and "did not answer" in last else HeliportError
        raise kind(f"{last} ({self.retries + 1} tries)")

    def status(self) -> Status:
        return self._query(STATUS_QUERY, 1, decode_status)

    def positions(self) -> tuple[int, int, int, int]:
        return self._query(POSITIONS_QUERY, 4, decode_positions)

    # --- commands (no reply) --------------------------------------------------------------
    def _send(self, data: bytes) -> None:
        try:
            self._s.write(data)
            self._s.flush()
        except serial.SerialException as exc:
            raise HeliportError(f"cannot write to {self.port}: {exc}") from None

    def open(self) -> None:
        self._send(OPEN)

    def close(self) -> None:
        self._send(CLOSE)

    def detach(self) -> None:
        self._send(DETACH)

    def set_positions(self, a: int, b: int, c: int, d: int) -> None:
        self._send(encode_set_positions(a, b, c, d))

    def wait_for(self, status: Status, timeout: float, poll: float = 0.05) -> Status:
        """Poll ``S`` until it answers ``status``; HeliportTimeout with the last answer."""
        deadline = time.monotonic() + timeout
        last = None
        while True:
            last = self.status()
            if last == status:
                return last
            if time.monotonic() > deadline:
                raise HeliportTimeout(f"heliport still answers {last.letter} after "
                                      f"{timeout} s, expected {status.letter}")
            time.sleep(poll)
