"""The MAVLink boundary: pymavlink's MAVLink 2 codec (the optional extra ``[mavlink]``) and the
endpoint addresses the CLI takes."""

from __future__ import annotations

import math
import re
import threading

from ..messages import ControlState

# EXTENDED_SYS_STATE.landed_state -> the vehicle interface's control state
LANDED_STATES = {1: ControlState.LANDED, 2: ControlState.FLYING, 3: ControlState.TAKING_OFF,
                 4: ControlState.LANDING}


class MavlinkError(RuntimeError):
    """The vehicle did not answer as MAVLink says, or the backend cannot run."""


def mavlink_module():
    """pymavlink's MAVLink 2 ``common`` dialect (``LANDING_TARGET`` with its position fields)."""
    try:
        from pymavlink.dialects.v20 import common
    except ImportError:
        raise MavlinkError("the MAVLink backend needs pymavlink: "
                           "pip install 'mpc-landing[mavlink]'") from None
    return common


class Encoder:
    """pymavlink's MAVLink 2 encoder for one (system, component): :attr:`mav` builds the
    messages (``mav.heartbeat_encode(...)``), :meth:`pack` turns them into bytes with the
    link's sequence number, from any thread."""

    def __init__(self, system: int, component: int):
        self.mav = mavlink_module().MAVLink(None, srcSystem=system, srcComponent=component)
        self._lock = threading.Lock()

    def pack(self, msg) -> bytes:
        with self._lock:
            buf = msg.pack(self.mav)
            self.mav.seq = (self.mav.seq + 1) % 256
        return buf


# messages that are no telemetry stream and stay on: HEARTBEAT, PARAM_VALUE, COMMAND_ACK,
# TIMESYNC, STATUSTEXT (and the other answers a request gets: they come once)
NOT_STREAMS = frozenset({0, 22, 77, 111, 253, 39, 40, 44, 47, 51, 148, 245, 300})
PRUNE_TRIES, PRUNE_EVERY = 3, 2.0  # asks per message id, and s between them
PRUNE_SPACING = 0.1  # s between any two asks (21 asks within 0.3 s froze PX4 SITL's link)


class StreamPruner:
    """The telemetry streams a link does not read, turned off
    (``MAV_CMD_SET_MESSAGE_INTERVAL``, interval -1): PX4 SITL at speed-up 5 sent ~2000
    messages a second on each of its links, and parsing what nobody read starved the lander
    of the CPU (its 30 Hz step came 0.1-0.4 s late).  :meth:`unread` takes each message that
    no reader took and returns its id when it is time to ask again (up to
    :data:`PRUNE_TRIES` times, :data:`PRUNE_EVERY` s apart, and no two asks closer than
    :data:`PRUNE_SPACING`, wall clock); None otherwise."""

    def __init__(self, clock=None):
        import time

        self._clock = clock or time.monotonic
        self._asked: dict[int, tuple[int, float]] = {}  # id -> (asks, when last)
        self._last = -math.inf  # the latest ask, of any id

    def unread(self, msg) -> int | None:
        mid = msg.get_msgId()
        if mid in NOT_STREAMS or mid < 0:
            return None
        n, last = self._asked.get(mid, (0, -math.inf))
        now = self._clock()
        if n >= PRUNE_TRIES or now - last < PRUNE_EVERY or now - self._last < PRUNE_SPACING:
            return None
        self._asked[mid] = (n + 1, now)
        self._last = now
        return mid


def param_int(value: float, default: int) -> int:
    """A command parameter that holds an integer; NaN (MAVLink: "unused", as MAVSDK sends
    it) or an infinity is ``default``."""
    return round(value) if math.isfinite(value) and abs(value) < 2**53 else default


def parse_datagram(mav, data: bytes) -> list:
    """The messages of one UDP datagram, parsed by ``mav`` (a pymavlink ``MAVLink``) from a
    clean state: a datagram holds whole frames, so nothing carries over from the one before
    (a junk header announcing 200 bytes would swallow the next datagrams).  Bad bytes are
    skipped (robust parsing, ``BAD_DATA``); a ValueError if pymavlink raises anyway."""
    mav.buf, mav.buf_index = bytearray(), 0
    mav.expected_length = mavlink_module().HEADER_LEN_V1 + 2
    mav.have_prefix_error = False
    mav.robust_parsing = True
    try:
        return [m for m in (mav.parse_buffer(bytes(data)) or []) if m.get_type() != "BAD_DATA"]
    except Exception as exc:  # noqa: BLE001 - pymavlink raises its own and struct errors
        raise ValueError(f"MAVLink datagram: {type(exc).__name__}: {exc}") from None


_ENDPOINT = re.compile(r"^(udp|udpin|udpout):([0-9.]+):([0-9]{1,5})$")


def parse_endpoint(text: str) -> tuple[str, str, int]:
    """``udp:HOST:PORT`` (as ``udpin``: listen there), ``udpin:HOST:PORT`` or
    ``udpout:HOST:PORT`` (send there) -> ``(kind, host, port)``; ValueError naming the text."""
    m = _ENDPOINT.match(text.strip())
    if m is None:
        raise ValueError(f"MAVLink endpoint {text!r}: want udp:HOST:PORT, udpin:HOST:PORT or "
                         f"udpout:HOST:PORT")
    kind, host, port = m.group(1), m.group(2), int(m.group(3))
    if not 0 < port < 65536:
        raise ValueError(f"MAVLink endpoint {text!r}: port {port} outside 1-65535")
    parts = host.split(".")
    if len(parts) != 4 or any(int(p) > 255 for p in parts):
        raise ValueError(f"MAVLink endpoint {text!r}: {host} is not an IPv4 address")
    return ("udpin" if kind == "udp" else kind), host, port
