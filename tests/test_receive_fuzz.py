"""Every receive path against 1000 hostile datagrams (issue 30): the AR.Drone client's navdata,
the AR.Drone emulator's AT commands, the MAVLink emulator's commands (the MAVLink client's is
in test_mavlink_hostile.py).  Each junk datagram is followed by a valid one: the junk is all
that is lost, no exception escapes, and nothing out of bounds gets past a gate.  In process
(the paths the receive threads run), no sockets."""

import math
import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from strategies import mavlink_junk

from mpc_landing.links.ardrone import ARDroneClient
from mpc_landing.messages import ControlState
from mpc_landing.protocols import ardrone as codec
from mpc_landing.world.emulators.drone import EmulatedDrone
from mpc_landing.world.scenario import Scenario

S0 = Scenario.load("s0_calm")
FUZZ = settings(max_examples=1000, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
ANY_FLOAT = st.floats(width=32, allow_nan=True, allow_infinity=True)


def _demo(seq, state, theta, phi, psi, alt, vx, vy, vz, ctrl=4 << 16, bat=80):
    body = struct.pack("<IIII", codec.NAVDATA_MAGIC, state, seq & 0xFFFFFFFF, 0)
    demo = struct.pack("<IIfffifffI", ctrl, bat, theta, phi, psi, alt, vx, vy, vz, 0)
    body += struct.pack("<HH", codec.TAG_DEMO, 148) + demo + bytes(148 - 4 - len(demo))
    return body + struct.pack("<HHI", codec.TAG_CHECKSUM, 8, sum(body) & 0xFFFFFFFF)


navdata_junk = st.one_of(
    st.binary(max_size=400),
    st.builds(lambda head, rest: struct.pack("<I", codec.NAVDATA_MAGIC) + head + rest,
              st.binary(min_size=12, max_size=12), st.binary(max_size=200)),
    st.builds(_demo, st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1), ANY_FLOAT,
              ANY_FLOAT, ANY_FLOAT, st.integers(-2**31, 2**31 - 1), ANY_FLOAT, ANY_FLOAT,
              ANY_FLOAT, st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1)))


@FUZZ
@given(navdata_junk)
def test_fuzz_the_ardrone_clients_navdata(junk):
    c = ARDroneClient("127.0.0.6", video=False)
    peer = ("127.0.0.6", 5554)
    assert c.take_navdata(_demo(100, 1 << 10, 1000.0, 0.0, 0.0, 1200, 0.0, 0.0, 0.0), peer, 1.0)
    c.take_navdata(junk, peer, 1.01)
    nav = c.navdata()
    assert c.bounds.violation(nav) is None, nav
    nxt = (c._nav_gate.last + 1) % 2**32
    assert c.take_navdata(_demo(nxt, 1 << 10, 2000.0, 0.0, 0.0, 1300, 0.0, 0.0, 0.0), peer,
                          1.05)  # the next valid packet is taken
    assert c.navdata().t == 1.05 and c.bounds.violation(c.navdata()) is None


at_field = st.one_of(st.integers(-2**40, 2**40).map(str), st.text(max_size=8).map(repr),
                     st.sampled_from(["", "-", "9" * 900, '"', "1e9", "nan"]))
at_junk = st.one_of(
    st.binary(max_size=1100),
    st.builds(lambda name, seq, args: f"AT*{name}={seq},{','.join(args)}\r".encode(
        "utf-8", "replace"), st.sampled_from(["PCMD", "REF", "CONFIG", "CTRL", "FTRIM",
                                                "COMWDG", "X"]), at_field,
              st.lists(at_field, max_size=6)))


@FUZZ
@given(at_junk)
def test_fuzz_the_ardrone_emulators_at_commands(junk):
    d = EmulatedDrone(S0, 0)
    seq = 1
    d.receive(codec.decode_at(f"AT*CONFIG={seq},\"control:altitude_max\",\"2000\"\r".encode()),
              d.t)
    try:
        commands = codec.decode_at(junk)
    except codec.CodecError:
        commands = None  # (the receive thread counts it and goes on)
    if commands is not None:
        d.receive(commands, d.t)
    d.step()
    nxt = (d._gate.last or 0) + 1
    d.receive(codec.decode_at(f"AT*CONFIG={nxt},\"control:altitude_max\",\"2500\"\r".encode()),
              d.t)
    assert d.config["control:altitude_max"] == "2500"  # the next valid command is applied
    s = d.world.state
    assert all(math.isfinite(v) for v in (*s.position, s.roll, s.pitch, s.yaw))


@pytest.fixture(scope="module")
def mavlink_emulator():
    pytest.importorskip("pymavlink")
    from mpc_landing.protocols.mavlink import mavlink_module
    from mpc_landing.world.emulators.autopilot import EmulatedAutopilot
    from mpc_landing.world.emulators.mavlink import MavlinkEmulator

    ap = EmulatedAutopilot(S0, 0, "px4")
    em = MavlinkEmulator(ap, "127.0.0.23", 14700, ("127.0.0.1", 14701), video=False)
    gcs = mavlink_module().MAVLink(None, srcSystem=255, srcComponent=190)
    return em, gcs


@FUZZ
@given(data=mavlink_junk, command=st.sampled_from([21, 22, 176, 115, 192, 400, 185, 512]),
       params=st.lists(ANY_FLOAT, min_size=7, max_size=7))
def test_fuzz_the_mavlink_emulators_commands(mavlink_emulator, data, command, params):
    from mpc_landing.protocols.mavlink import parse_datagram

    em, gcs = mavlink_emulator
    replies = []
    try:
        for msg in parse_datagram(em._rx, data):
            replies += em._handle(msg, em.ap.t)
    except ValueError:
        pass  # (the receive thread counts it and goes on)
    # a command with any parameters (NaN: "unused"), then a valid one: both answered
    for cmd, p in ((command, params), (520, [1.0] + [0.0] * 6)):
        frame = gcs.command_long_encode(1, 1, cmd, 0, *p).pack(gcs)
        out = [m for msg in parse_datagram(em._rx, frame) for m in em._handle(msg, em.ap.t)]
        assert any(m.get_type() == "COMMAND_ACK" and m.command == cmd for m in out)
    em.ap.step()
    s = em.ap.world.state
    assert all(math.isfinite(v) for v in (*s.position, s.roll, s.pitch, s.yaw))
    assert em.ap.control_state in tuple(ControlState)
