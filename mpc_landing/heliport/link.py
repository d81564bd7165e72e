"""The heliport link the landing loop talks to: one small protocol, two implementations.

* :class:`ModelHeliport`: the in-process firmware model (:mod:`.emulator`), advanced with the
  simulation; the centering mechanics can :meth:`~ModelHeliport.jam` a flap (its own state).
* :class:`SerialHeliport`: the real driver (:class:`~.client.HeliportClient`, pyserial) to the
  firmware on a real board or on the simulated MCU; the simulated MCU lives in wall time, so
  :meth:`~SerialHeliport.advance` paces the simulation to it.

:func:`serve` carries out a sequencer request and returns the replies the lander sees next.
"""

from __future__ import annotations

import time
from typing import NamedTuple, Protocol

from .client import HeliportError
from .emulator import FirmwareModel

REQUESTS = ("open", "close", "status", "positions")


class HeliportReplies(NamedTuple):
    """The heliport's last answers, as the lander sees them."""

    status: str | None = None  # last S reply (C, O, I, B), None if none since the last change
    positions: tuple[int, ...] | None = None  # last P reply
    error: str | None = None  # the driver's error, if the heliport failed to answer


class HeliportLink(Protocol):
    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds of the heliport's time pass."""

    def status(self) -> str: ...

    def positions(self) -> tuple[int, ...]: ...

    def open(self) -> None: ...

    def close(self) -> None: ...


def serve(link: HeliportLink, request: str | None, replies: HeliportReplies
          ) -> HeliportReplies:
    """Carry out ``request`` (None or one of :data:`REQUESTS`) on ``link``; a command clears
    the replies it makes stale; a driver error is reported, not raised."""
    if request is None:
        return replies
    try:
        if request == "open":
            link.open()
            return replies._replace(status=None)
        if request == "close":
            link.close()
            return replies._replace(status=None, positions=None)
        if request == "status":
            return replies._replace(status=link.status())
        if request == "positions":
            return replies._replace(positions=link.positions())
    except HeliportError as exc:
        return replies._replace(error=str(exc))
    raise ValueError(f"heliport request: unknown {request!r} ({', '.join(REQUESTS)})")


class ModelHeliport:
    """The in-process firmware model behind the driver's interface."""

    def __init__(self):
        self.fw = FirmwareModel()
        self.fw.settle()
        self._stuck: int | None = None
        self.silent = False  # a heliport that never answers (tests)

    def jam(self, flap: int) -> None:
        """Hold ``flap`` (0..3) short of closed from now on: the hull is not centred."""
        if not 0 <= flap < 4:
            raise ValueError(f"flap must be 0..3, got {flap}")
        self._stuck = flap

    def advance(self, dt: float) -> None:
        self.fw.advance(dt)
        if self._stuck is not None:
            i = self._stuck
            self.fw.pos[i] = min(self.fw.pos[i], 1800)

    def _ask(self, data: bytes, n: int) -> bytes:
        if self.silent:
            raise HeliportError(f"heliport did not answer {data.decode()} (silent)")
        self.fw.write(data)
        return self.fw.read()[:n]

    def status(self) -> str:
        return self._ask(b"S", 1).decode()

    def positions(self) -> tuple[int, ...]:
        return tuple(self._ask(b"P", 4))

    def open(self) -> None:
        if not self.silent:
            self.fw.write(b"O")

    def close(self) -> None:
        if not self.silent:
            self.fw.write(b"C")


class SerialHeliport:
    """The firmware through the real driver.  ``speed``: the MCU's time per wall second (the
    simulated MCU's ``--speed``; 1 for a real board): simulated time never runs ahead of
    ``speed`` x the wall time elapsed."""

    def __init__(self, client, speed: float = 1.0):
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.client, self.speed = client, speed
        self._t = 0.0
        self._wall0 = time.monotonic()

    def jam(self, flap: int) -> None:
        """A jam is mechanical: the firmware reports commanded positions and cannot see it."""

    def advance(self, dt: float) -> None:
        self._t += dt
        ahead = self._t / self.speed - (time.monotonic() - self._wall0)
        if ahead > 0:
            time.sleep(ahead)

    def status(self) -> str:
        return self.client.status().letter

    def positions(self) -> tuple[int, ...]:
        return self.client.positions()

    def open(self) -> None:
        self.client.open()

    def close(self) -> None:
        self.client.close()
