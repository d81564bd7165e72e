"""The AR.Drone 2.0 SDK protocol as pure codecs: bytes in, values out (no sockets).

Facts in ``docs/ardrone.md``:

* AT commands (UDP 5556): ``AT*NAME=seq[,arg...]\\r``; integers in decimal, strings quoted,
  floats as their IEEE-754 bit pattern printed as a signed 32-bit integer; several commands per
  datagram, none split, at most 1024 bytes.
* Navdata (UDP 5554, little-endian): header (magic 0x55667788, state, sequence, vision flag),
  options (uint16 tag, uint16 size including its 4-byte header), the last one the checksum
  (tag 0xFFFF, size 8, the sum of all preceding bytes).  Options are skipped by their size;
  the demo option (tag 0) is decoded to SI/REP-103 through :mod:`mpc_landing.units`, and the
  phys_measures option (tag 3), when the client asked for it, gives the accelerometer.
* PaVE video headers (TCP 5555): 64 or 68 bytes before each H.264 frame, frames split across
  reads reassembled by :class:`PaVEStream`.

Every malformed input is a :class:`CodecError`, never another exception.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

from .. import units
from ..messages import ControlState

NAVDATA_PORT, VIDEO_PORT, AT_PORT = 5554, 5555, 5556  # UDP navdata, TCP video, UDP AT
# state bits
FLYING_BIT, VIDEO_BIT, CONTROL_BIT, ALTITUDE_BIT = 1 << 0, 1 << 1, 1 << 3, 1 << 4
ACK_BIT, CAMERA_BIT, DEMO_BIT, BOOTSTRAP_BIT = 1 << 6, 1 << 7, 1 << 10, 1 << 11
MOTORS_BIT, COM_LOST_BIT, BATTERY_LOW_BIT = 1 << 12, 1 << 13, 1 << 15
COM_WATCHDOG_BIT, EMERGENCY_BIT = 1 << 30, 1 << 31

MAX_DATAGRAM = 1024
NAVDATA_MAGIC = 0x55667788
TAG_DEMO, TAG_PHYS_MEASURES, TAG_CHECKSUM = 0, 3, 0xFFFF
REF_BASE = (1 << 18) | (1 << 20) | (1 << 22) | (1 << 24) | (1 << 28)  # 290717696: land
REF_TAKEOFF, REF_EMERGENCY = 1 << 9, 1 << 8


class CodecError(ValueError):
    """Bytes or values the protocol cannot carry."""


# --- AT commands ---------------------------------------------------------------------------

def float_arg(x: float) -> int:
    """A float argument: its IEEE-754 single bit pattern as a signed 32-bit integer."""
    if not isinstance(x, (int, float)) or isinstance(x, bool) or not math.isfinite(x):
        raise CodecError(f"AT float argument must be a finite number, got {x!r}")
    return struct.unpack("<i", struct.pack("<f", x))[0]


def arg_float(i: int) -> float:
    """The float a 32-bit argument carries (signed as sent, or its unsigned reading)."""
    if not -2**31 <= i < 2**32:
        raise CodecError(f"AT float argument {i} is not 32 bits")
    return struct.unpack("<f", struct.pack("<I", i & 0xFFFFFFFF))[0]


class ATCommand(NamedTuple):
    name: str  # REF, PCMD, FTRIM, CONFIG, CONFIG_IDS, CTRL, COMWDG, ...
    seq: int
    args: tuple = ()  # ints and strings, as sent

    def encode(self) -> bytes:
        if not self.name.isalnum() and not self.name.replace("_", "").isalnum():
            raise CodecError(f"AT command name {self.name!r}")
        if not (isinstance(self.seq, int) and 0 <= self.seq < 2**32):
            raise CodecError(f"AT sequence number must be 0 .. 2^32-1, got {self.seq!r}")
        parts = [str(self.seq)]
        for a in self.args:
            if isinstance(a, bool) or not isinstance(a, (int, str)):
                raise CodecError(f"AT argument must be an int or a str, got {a!r}")
            if isinstance(a, str):
                if '"' in a or "\r" in a or "\n" in a or not a.isascii():
                    raise CodecError(f"AT string argument {a!r} cannot be quoted")
                parts.append(f'"{a}"')
            else:
                if not -2**31 <= a < 2**32:
                    raise CodecError(f"AT integer argument {a} out of 32 bits")
                parts.append(str(a))
        return f"AT*{self.name}={','.join(parts)}\r".encode("ascii")


def ref(seq: int, takeoff: bool = False, emergency: bool = False) -> ATCommand:
    return ATCommand("REF", seq, (REF_BASE | (REF_TAKEOFF if takeoff else 0)
                                  | (REF_EMERGENCY if emergency else 0),))


def pcmd(seq: int, roll: float, pitch: float, gaz: float, yaw: float,
         progressive: bool = True) -> ATCommand:
    """Fractions of the configured limits in [-1, 1] (SDK signs: pitch < 0 forward, roll < 0
    left, gaz > 0 up, yaw > 0 clockwise); ``progressive=False`` is hover."""
    for n, v in (("roll", roll), ("pitch", pitch), ("gaz", gaz), ("yaw", yaw)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and -1.0 <= v <= 1.0):
            raise CodecError(f"PCMD {n} must be a fraction in [-1, 1], got {v!r}")
    return ATCommand("PCMD", seq, (1 if progressive else 0, float_arg(roll), float_arg(pitch),
                                   float_arg(gaz), float_arg(yaw)))


def config(seq: int, key: str, value: str) -> ATCommand:
    return ATCommand("CONFIG", seq, (key, value))


def config_ids(seq: int, session: str, profile: str, app: str) -> ATCommand:
    return ATCommand("CONFIG_IDS", seq, (session, profile, app))


def ctrl(seq: int, mode: int) -> ATCommand:
    return ATCommand("CTRL", seq, (mode, 0))


def ftrim(seq: int) -> ATCommand:
    return ATCommand("FTRIM", seq)


def comwdg(seq: int) -> ATCommand:
    return ATCommand("COMWDG", seq)


def pack_datagrams(commands) -> list[bytes]:
    """Commands into datagrams of at most 1024 bytes, none split."""
    out, cur = [], b""
    for c in commands:
        b = c.encode()
        if len(b) > MAX_DATAGRAM:
            raise CodecError(f"AT*{c.name} is {len(b)} bytes, over one datagram")
        if len(cur) + len(b) > MAX_DATAGRAM:
            out.append(cur)
            cur = b""
        cur += b
    if cur:
        out.append(cur)
    return out


def _arg(text: str):
    if len(text) >= 2 and text[0] == text[-1] == '"':
        return text[1:-1]
    if len(text) > 11 or not text.lstrip("-").isdigit():  # (32 bits: at most 10 digits)
        raise CodecError(f"AT argument {text[:20]!r} is neither a 32-bit integer nor a string")
    value = int(text)
    if not -2**31 <= value < 2**32:
        raise CodecError(f"AT integer argument {value} out of 32 bits")
    return value


def decode_at(datagram: bytes) -> list[ATCommand]:
    """The commands of one datagram (``\\r`` or ``\\n`` ends each)."""
    if len(datagram) > MAX_DATAGRAM:
        raise CodecError(f"AT datagram of {len(datagram)} bytes (at most {MAX_DATAGRAM})")
    try:
        text = datagram.decode("ascii")
    except UnicodeDecodeError:
        raise CodecError("AT datagram is not ASCII") from None
    out = []
    for line in text.replace("\n", "\r").split("\r"):
        if not line:
            continue
        if not line.startswith("AT*") or "=" not in line:
            raise CodecError(f"not an AT command: {line[:40]!r}")
        name, _, rest = line[3:].partition("=")
        # split on commas outside quotes
        fields_, cur, quoted = [], "", False
        for ch in rest:
            if ch == '"':
                quoted = not quoted
            if ch == "," and not quoted:
                fields_.append(cur)
                cur = ""
            else:
                cur += ch
        if quoted:
            raise CodecError(f"AT*{name}: an unclosed string")
        fields_.append(cur)
        seq_text = fields_[0]
        if not (0 < len(seq_text) <= 10 and seq_text.isdigit()) or int(seq_text) >= 2**32:
            raise CodecError(f"AT*{name}: sequence number {seq_text[:20]!r} (0 .. 2^32-1)")
        seq = int(seq_text)
        out.append(ATCommand(name, seq, tuple(_arg(f) for f in fields_[1:])))
    return out


# --- navdata -------------------------------------------------------------------------------

class Demo(NamedTuple):
    """The demo option in SI/REP-103."""

    control_state: ControlState
    battery: float  # fraction 0..1
    pitch: float  # rad
    roll: float  # rad
    yaw: float  # rad
    altitude: float  # m
    velocity_body: tuple[float, float]  # m/s, FLU
    vz: float  # m/s, up
    num_frames: int


class NavdataPacket(NamedTuple):
    state: int  # the drone's state bits
    sequence: int
    vision: int
    options: dict  # tag -> raw option bytes (after its 4-byte header); the checksum excluded
    demo: Demo | None
    accel: tuple[float, float] | None = None  # m/s^2, phys_measures' x, y in REP-103 body


# the demo option's first fields: ctrl_state, battery %, theta, phi, psi (mdeg), altitude
# (mm), vx, vy, vz (mm/s), num_frames (then camera matrices, not read)
_DEMO = struct.Struct("<IIfffifffI")


def encode_demo(d: Demo, size: int = 148) -> bytes:
    """A demo option (with its header) of ``size`` bytes (148 on SDK 2; zero-padded)."""
    if size < 4 + _DEMO.size:
        raise CodecError(f"demo option size {size} is below {4 + _DEMO.size}")
    theta = float(units.pitch_to_navdata(d.pitch))
    phi = float(units.roll_to_navdata(d.roll))
    psi = float(units.yaw_to_navdata(d.yaw))
    vx, vy, vz = (float(v) for v in units.velocity_to_navdata((*d.velocity_body, d.vz)))
    body = _DEMO.pack(int(d.control_state) << 16, int(round(100 * d.battery)), theta, phi,
                      psi, int(round(1000 * d.altitude)), vx, vy, vz, d.num_frames)
    return struct.pack("<HH", TAG_DEMO, size) + body + bytes(size - 4 - len(body))


def _decode_demo(data: bytes) -> Demo:
    if len(data) < _DEMO.size:
        raise CodecError(f"demo option of {len(data) + 4} bytes is too short")
    ctrl_state, bat, theta, phi, psi, alt, vx, vy, vz, frames = _DEMO.unpack_from(data)
    major = ctrl_state >> 16
    try:
        cs = ControlState(major)
    except ValueError:
        raise CodecError(f"demo control state {major} is not a known state") from None
    if not all(math.isfinite(v) for v in (theta, phi, psi, vx, vy, vz)):
        raise CodecError("demo option carries a non-finite angle or velocity")
    v = units.velocity_from_navdata(vx, vy, vz)
    return Demo(cs, min(bat, 100) / 100.0, float(units.pitch_from_navdata(theta)),
                float(units.roll_from_navdata(phi)), float(units.yaw_from_navdata(psi)),
                float(units.altitude_from_navdata(alt)), (float(v[0]), float(v[1])),
                float(v[2]), frames)


# navdata_phys_measures_t (packed, 46 bytes with the header): accs_temp (float), gyro_temp
# (uint16), phys_accs[3] (mg), phys_gyros[3] (deg/s), alim3V3, vrefEpson, vrefIDG (uint32).
# The accelerometer's axes are the drone's x forward, y right, z down (ardrone_autonomy
# negates y and z for ROS): converted through :mod:`mpc_landing.units`.
_PHYS = struct.Struct("<fH3f3fIII")


def encode_phys_measures(accel_body: tuple[float, float]) -> bytes:
    """A phys_measures option (with its header) carrying the horizontal specific force
    ``accel_body`` (m/s^2, REP-103 body); z reads gravity (-1000 mg), the rest zero."""
    ax, ay = units.accel_to_navdata(*accel_body)
    body = _PHYS.pack(0.0, 0, ax, ay, -1000.0, 0.0, 0.0, 0.0, 0, 0, 0)
    return struct.pack("<HH", TAG_PHYS_MEASURES, 4 + len(body)) + body


def _decode_phys(data: bytes) -> tuple[float, float]:
    if len(data) < _PHYS.size:
        raise CodecError(f"phys_measures option of {len(data) + 4} bytes is too short "
                         f"({4 + _PHYS.size})")
    ax, ay = _PHYS.unpack_from(data)[2:4]
    if not (math.isfinite(ax) and math.isfinite(ay)):
        raise CodecError("phys_measures option carries a non-finite acceleration")
    return units.accel_from_navdata(ax, ay)


def encode_navdata(state: int, sequence: int, options=(), vision: int = 0) -> bytes:
    """Header, the given options (``(tag, data)`` or already-encoded bytes with header), and
    the checksum."""
    body = struct.pack("<IIII", NAVDATA_MAGIC, state & 0xFFFFFFFF, sequence & 0xFFFFFFFF,
                       vision & 0xFFFFFFFF)
    for opt in options:
        if isinstance(opt, (bytes, bytearray)):
            body += bytes(opt)
        else:
            tag, data = opt
            if not 0 <= tag < 0xFFFF or len(data) + 4 > 0xFFFF:
                raise CodecError(f"navdata option tag {tag} or size {len(data) + 4}")
            body += struct.pack("<HH", tag, len(data) + 4) + bytes(data)
    return body + struct.pack("<HHI", TAG_CHECKSUM, 8, sum(body) & 0xFFFFFFFF)


def decode_navdata(packet: bytes) -> NavdataPacket:
    if len(packet) < 24:
        raise CodecError(f"navdata of {len(packet)} bytes: shorter than header + checksum")
    magic, state, seq, vision = struct.unpack_from("<IIII", packet)
    if magic != NAVDATA_MAGIC:
        raise CodecError(f"navdata magic {magic:#010x}, not 0x55667788")
    options, i, checked = {}, 16, False
    while i < len(packet):
        if i + 4 > len(packet):
            raise CodecError(f"navdata option header cut at byte {i}")
        tag, size = struct.unpack_from("<HH", packet, i)
        if size < 4 or i + size > len(packet):
            raise CodecError(f"navdata option {tag} of size {size} at byte {i} does not fit")
        if tag == TAG_CHECKSUM:
            if size != 8:
                raise CodecError(f"navdata checksum option of size {size}, not 8")
            (want,) = struct.unpack_from("<I", packet, i + 4)
            if sum(packet[:i]) & 0xFFFFFFFF != want:
                raise CodecError("navdata checksum does not match")
            if i + 8 != len(packet):
                raise CodecError("navdata continues after its checksum")
            checked = True
            break
        options[tag] = bytes(packet[i + 4:i + size])  # (unknown tags are kept, not read)
        i += size
    if not checked:
        raise CodecError("navdata without its checksum option")
    demo = _decode_demo(options[TAG_DEMO]) if TAG_DEMO in options else None
    phys = options.get(TAG_PHYS_MEASURES)
    return NavdataPacket(state, seq, vision, options, demo,
                         _decode_phys(phys) if phys is not None else None)


# --- PaVE video frames -----------------------------------------------------------------------

class PaVE(NamedTuple):
    version: int
    codec: int
    header_size: int
    payload_size: int
    encoded_width: int
    encoded_height: int
    display_width: int
    display_height: int
    frame_number: int
    timestamp_ms: int
    frame_type: int  # 1 IDR, 2 I, 3 P, 4 headers


_PAVE = struct.Struct("<4sBBHIHHHHII")  # the first 28 bytes


def encode_pave(h: PaVE, payload: bytes) -> bytes:
    if h.header_size not in (64, 68) or len(payload) != h.payload_size:
        raise CodecError("PaVE header size must be 64 or 68 and match the payload")
    head = _PAVE.pack(b"PaVE", h.version, h.codec, h.header_size, h.payload_size,
                      h.encoded_width, h.encoded_height, h.display_width, h.display_height,
                      h.frame_number, h.timestamp_ms)
    head += bytes([1, 0, h.frame_type, 0])
    return head + bytes(h.header_size - len(head)) + payload


class PaVEStream:
    """Reassembles PaVE frames from TCP reads: ``feed(data)`` returns the complete
    ``(header, payload)`` frames."""

    MAX_PAYLOAD = 4 << 20

    def __init__(self):
        self._buf = bytearray()

    def feed(self, data: bytes) -> list[tuple[PaVE, bytes]]:
        self._buf += data
        out = []
        while len(self._buf) >= _PAVE.size + 4:
            sig, ver, codec, hsize, psize, ew, eh, dw, dh, fno, ts = _PAVE.unpack_from(
                self._buf)
            if sig != b"PaVE":
                raise CodecError(f"video stream out of sync: {bytes(self._buf[:4])!r}, not PaVE")
            if hsize < _PAVE.size + 4 or psize > self.MAX_PAYLOAD:
                raise CodecError(f"PaVE header size {hsize} or payload {psize} is implausible")
            if len(self._buf) < hsize + psize:
                break
            ftype = self._buf[_PAVE.size + 2]
            out.append((PaVE(ver, codec, hsize, psize, ew, eh, dw, dh, fno, ts, ftype),
                        bytes(self._buf[hsize:hsize + psize])))
            del self._buf[:hsize + psize]
        return out
