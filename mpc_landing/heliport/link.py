"""The heliport link the landing loop talks to: one small protocol, two implementations.

* :class:`ModelHeliport`: the in-process firmware model (:mod:`.emulator`), advanced with the
  simulation; the centering mechanics can :meth:`~ModelHeliport.jam` a flap (its own state:
  the flap's potentiometer then reads where it stalls).
* :class:`SerialHeliport`: the real driver (:class:`~.client.HeliportClient`, pyserial) to the
  firmware on a real board or on the simulated MCU; the simulated MCU lives in wall time, so
  :meth:`~SerialHeliport.advance` paces the simulation to it, and a jam reaches its servos.

:func:`serve` carries out a sequencer request and returns the replies the lander sees next.
"""

from __future__ import annotations

import time
from typing import Protocol

from ..messages import HeliportReplies
from .client import HeliportError, HeliportTimeout
from .emulator import FirmwareModel
from .protocol import FRAME_LEN, FramedStatus, ProtocolError, decode_framed

REQUESTS = ("open", "close", "status", "positions", "framed")


class HeliportLink(Protocol):
    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds of the heliport's time pass."""

    def status(self) -> str: ...

    def positions(self) -> tuple[int, ...]: ...

    def framed(self) -> FramedStatus:
        """The framed status; :class:`HeliportTimeout` from a heliport without it."""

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
            return replies._replace(status=None, framed=None)
        if request == "close":
            link.close()
            return replies._replace(status=None, positions=None, framed=None)
        if request == "status":
            return replies._replace(status=link.status())
        if request == "positions":
            return replies._replace(positions=link.positions())
        if request == "framed":
            try:
                return replies._replace(framed=link.framed())
            except HeliportTimeout:  # the thesis firmware ignores F
                return replies._replace(framed=None, framed_unsupported=True)
    except HeliportError as exc:
        return replies._replace(error=str(exc))
    raise ValueError(f"heliport request: unknown {request!r} ({', '.join(REQUESTS)})")


class ModelHeliport:
    """The in-process firmware model behind the driver's interface."""

    def __init__(self, feedback: bool = True, framed: bool = True):
        self.fw = FirmwareModel(feedback=feedback)
        self.fw.settle()
        self.has_framed = framed  # False: the thesis firmware (no F command)
        self.silent = False  # a heliport that never answers (tests)

    def jam(self, flap: int) -> None:
        """Hold ``flap`` (0..3) short of closed from now on (at 1800 us): the hull is not
        centred."""
        self.fw.jam(flap, 1800)

    def advance(self, dt: float) -> None:
        self.fw.advance(dt)

    def _ask(self, data: bytes, n: int) -> bytes:
        if self.silent:
            raise HeliportError(f"heliport did not answer {data.decode()} (silent)")
        self.fw.write(data)
        return self.fw.read()[:n]

    def status(self) -> str:
        return self._ask(b"S", 1).decode()

    def positions(self) -> tuple[int, ...]:
        return tuple(self._ask(b"P", 4))

    def framed(self) -> FramedStatus:
        if self.silent or not self.has_framed:  # (the thesis firmware ignores F)
            raise HeliportTimeout("heliport did not answer F")
        try:
            return decode_framed(self._ask(b"F", FRAME_LEN))
        except ProtocolError as exc:
            raise HeliportError(f"heliport answered F wrongly: {exc}") from None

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

    def __init__(self, client, speed: float = 1.0, hardware=None):
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.client, self.speed, self.hardware = client, speed, hardware
        self._t = 0.0
        self._wall0 = time.monotonic()

    def jam(self, flap: int) -> None:
        """A jam is mechanical: on the simulated MCU (``hardware``) it reaches the servo
        model, whose potentiometer then reads where the flap stalls; on a real board it is
        real."""
        if self.hardware is not None:
            self.hardware.jam(flap, 1800.0)

    def advance(self, dt: float) -> None:
        self._t += dt
        ahead = self._t / self.speed - (time.monotonic() - self._wall0)
        if ahead > 0:
            time.sleep(ahead)

    def status(self) -> str:
        return self.client.status().letter

    def positions(self) -> tuple[int, ...]:
        return self.client.positions()

    def framed(self) -> FramedStatus:
        return self.client.framed_status()

    def open(self) -> None:
        self.client.open()

    def close(self) -> None:
        self.client.close()
