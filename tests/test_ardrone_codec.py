"""AR.Drone SDK codecs: the protocol notes' worked examples, round trips (hypothesis), and
random bytes that never raise anything but CodecError."""

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpc_landing import units
from mpc_landing.protocols.ardrone import (
    MAX_DATAGRAM, ATCommand, CodecError, Demo, PaVE, PaVEStream, arg_float, comwdg, config,
    ctrl, decode_at, decode_navdata, encode_demo, encode_navdata, encode_pave,
    encode_phys_measures, float_arg, pcmd, pack_datagrams, ref)
from mpc_landing.messages import ControlState
from mpc_landing.protocols import ardrone as codec


def test_the_notes_examples():
    assert float_arg(-0.8) == -1085485875 and float_arg(0.75) == 1061158912
    assert ref(1).encode() == b"AT*REF=1,290717696\r"
    assert ref(2, takeoff=True).encode() == b"AT*REF=2,290718208\r"
    assert ref(3, emergency=True).encode() == b"AT*REF=3,290717952\r"
    assert config(4, "general:navdata_demo", "TRUE").encode() == \
        b'AT*CONFIG=4,"general:navdata_demo","TRUE"\r'
    assert ctrl(5, 5).encode() == b"AT*CTRL=5,5,0\r" and comwdg(6).encode() == b"AT*COMWDG=6\r"
    boot = bytes.fromhex("887766551" "00c804f" "01000000" "00000000" "ffff0800" "a6020000")
    p = decode_navdata(boot)
    assert p.sequence == 1 and p.state & (1 << 11) and p.demo is None  # bootstrap mode


def test_pcmd_signs_and_hover():
    (c,) = decode_at(pcmd(7, -0.5, 0.25, 1.0, -1.0).encode())
    assert c.name == "PCMD" and c.seq == 7 and c.args[0] == 1
    assert [arg_float(a) for a in c.args[1:]] == [-0.5, 0.25, 1.0, -1.0]
    assert decode_at(pcmd(8, 0, 0, 0, 0, progressive=False).encode())[0].args[0] == 0
    with pytest.raises(CodecError, match="roll"):
        pcmd(9, 1.5, 0, 0, 0)
    with pytest.raises(CodecError, match="finite"):
        float_arg(math.nan)


def test_terminators_and_a_client_that_starts_at_zero():
    cmds = decode_at(b"AT*REF=0,512\nAT*PCMD=1,0,0,0,0,0\r")
    assert [(c.name, c.seq) for c in cmds] == [("REF", 0), ("PCMD", 1)]


def test_navdata_skips_unknown_options_by_size_and_checks_the_sum():
    d = Demo(ControlState.HOVERING, 0.87, 0.05, -0.02, 1.0, 1.234, (0.3, -0.1), 0.2, 42)
    pkt = encode_navdata(1 << 10, 99, [(27, bytes(212)), encode_demo(d), (16, b"\x01\x02")])
    p = decode_navdata(pkt)
    assert set(p.options) == {0, 16, 27} and p.sequence == 99
    assert p.demo.control_state == ControlState.HOVERING and p.demo.num_frames == 42
    assert p.demo.battery == pytest.approx(0.87)
    for got, want in ((p.demo.pitch, 0.05), (p.demo.roll, -0.02), (p.demo.yaw, 1.0),
                      (p.demo.altitude, 1.234), (p.demo.vz, 0.2)):
        assert got == pytest.approx(want, abs=1e-6)
    assert p.demo.velocity_body == pytest.approx((0.3, -0.1), abs=1e-6)
    bad = bytearray(pkt)
    bad[20] ^= 1
    with pytest.raises(CodecError, match="checksum"):
        decode_navdata(bytes(bad))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(
    st.sampled_from(["REF", "PCMD", "CONFIG", "CTRL", "COMWDG", "FTRIM", "CONFIG_IDS"]),
    st.integers(0, 2**32 - 1),
    st.lists(st.one_of(st.integers(-2**31, 2**31 - 1),
                       st.text(st.characters(min_codepoint=32, max_codepoint=126,
                                             blacklist_characters='"'), max_size=20)),
             max_size=5)), min_size=1, max_size=30))
def test_at_round_trip(cmds):
    commands = [ATCommand(n, s, tuple(a)) for n, s, a in cmds]
    grams = pack_datagrams(commands)
    assert all(len(g) <= MAX_DATAGRAM for g in grams)
    assert [c for g in grams for c in decode_at(g)] == commands


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1),
       st.lists(st.tuples(st.integers(1, 0xFFFE).filter(lambda t: t != 3),  # 3: below
                          st.binary(max_size=64)), max_size=6),
       st.sampled_from(list(ControlState)), st.floats(-0.5, 0.5), st.floats(-3.1, 3.1),
       st.floats(0, 5), st.floats(-5, 5))
def test_navdata_round_trip(state, seq, extra, cs, tilt, yaw, alt, v):
    d = Demo(cs, 0.5, tilt, -tilt, yaw, alt, (v, -v), v / 2, 3)
    p = decode_navdata(encode_navdata(state, seq, [encode_demo(d), *extra]))
    assert (p.state, p.sequence) == (state, seq)
    assert {t: b for t, b in extra}.items() <= p.options.items() or len({t for t, _ in extra}) \
        < len(extra)  # (a repeated tag keeps its last value)
    assert p.demo.control_state == cs and p.demo.altitude == pytest.approx(alt, abs=1e-3)
    assert p.demo.pitch == pytest.approx(tilt, abs=1e-6)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=80))
def test_a_phys_measures_option_of_any_bytes_raises_only_codec_errors(data):
    try:
        p = decode_navdata(encode_navdata(1, 2, [(3, data)]))
    except CodecError:
        return
    assert len(data) >= 42 and all(math.isfinite(a) for a in p.accel)


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=400))
def test_random_bytes_raise_only_codec_errors(blob):
    for decode in (decode_at, decode_navdata, lambda b: PaVEStream().feed(b)):
        try:
            decode(blob)
        except CodecError:
            pass
    framed = struct.pack("<I", 0x55667788) + blob
    try:
        decode_navdata(framed)
    except CodecError:
        pass


@settings(max_examples=100, deadline=None)
@given(st.lists(st.binary(min_size=1, max_size=300), min_size=1, max_size=5),
       st.sampled_from([64, 68]), st.lists(st.integers(1, 97), min_size=1, max_size=20))
def test_pave_frames_split_across_reads(payloads, hsize, cuts):
    stream = b"".join(encode_pave(PaVE(2, 4, hsize, len(p), 640, 368, 640, 360, i, 33 * i,
                                       1 if i == 0 else 3), p)
                      for i, p in enumerate(payloads))
    s, got, i = PaVEStream(), [], 0
    for c in cuts * (len(stream) // sum(cuts) + 1):
        got += s.feed(stream[i:i + c])
        i += c
        if i >= len(stream):
            break
    assert [p for _, p in got] == payloads
    assert [h.frame_number for h, _ in got] == list(range(len(payloads)))
    assert got[0][0].frame_type == 1


# --- against pyardrone (an independent implementation of the same protocol) ----------------
pyardrone_at = pytest.importorskip("pyardrone.at")
pyardrone_nd = pytest.importorskip("pyardrone.navdata")


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 2**31 - 1), *[st.floats(-1, 1, width=32) for _ in range(4)],
       st.booleans())
def test_at_commands_match_pyardrone(seq, r, p, g, y, takeoff):
    at = pyardrone_at
    assert pcmd(seq, r, p, g, y).encode() == at.PCMD(1, r, p, g, y)._pack(seq)
    assert ref(seq, takeoff=takeoff).encode() == at.REF(
        at.REF.input.start if takeoff else 0)._pack(seq)
    assert config(seq, "video:video_channel", "1").encode() == at.CONFIG(
        "video:video_channel", "1")._pack(seq)
    assert ctrl(seq, 5).encode() == at.CTRL(5, 0)._pack(seq)
    assert comwdg(seq).encode() == at.COMWDG()._pack(seq)


@settings(max_examples=100, deadline=None)
@given(st.sampled_from(list(ControlState)), st.integers(0, 100), st.floats(-0.5, 0.5),
       st.floats(-3.1, 3.1), st.integers(0, 5000), st.floats(-3, 3), st.integers(0, 10**6))
def test_navdata_pyardrone_reads_ours(cs, bat, tilt, yaw, alt_mm, v, frames):
    d = Demo(cs, bat / 100, tilt, -tilt, yaw, alt_mm / 1000, (v, -v / 2), v / 3, frames)
    pkt = encode_navdata((1 << 10) | (1 << 6), 5, [encode_demo(d)])
    theirs = pyardrone_nd.NavData(pkt).demo
    assert theirs.ctrl_state >> 16 == int(cs) and theirs.vbat_flying_percentage == bat
    assert theirs.altitude == alt_mm and theirs.num_frames == frames
    # their raw fields, through our unit boundary (units.py, tested on its own), are ours
    ours = decode_navdata(pkt).demo
    assert ours.pitch == pytest.approx(float(units.pitch_from_navdata(theirs.theta)), abs=1e-9)
    assert ours.roll == pytest.approx(float(units.roll_from_navdata(theirs.phi)), abs=1e-9)
    assert ours.yaw == pytest.approx(float(units.yaw_from_navdata(theirs.psi)), abs=1e-9)
    vb = units.velocity_from_navdata(theirs.vx, theirs.vy, theirs.vz)
    assert ours.velocity_body == pytest.approx(tuple(vb[:2]), abs=1e-9)
    assert ours.vz == pytest.approx(float(vb[2]), abs=1e-9)
    # and ours are what was sent (to the precision of float32 millidegrees)
    assert ours.pitch == pytest.approx(tilt, abs=1e-6) and ours.vz == pytest.approx(v / 3,
                                                                                     abs=1e-6)


@settings(max_examples=100, deadline=None)
@given(st.floats(-20, 20), st.floats(-20, 20))
def test_phys_measures_pyardrone_reads_ours(ax, ay):
    pkt = encode_navdata(1 << 10, 7, [encode_phys_measures((ax, ay))])
    theirs = pyardrone_nd.NavData(pkt).phys_measures
    # the SDK's mg, x forward and y to the right (ardrone_autonomy negates y for ROS)
    assert tuple(theirs.phys_accs) == pytest.approx(
        (ax / 9.80665e-3, -ay / 9.80665e-3, -1000.0), rel=1e-6, abs=1e-3)
    assert decode_navdata(pkt).accel == pytest.approx((ax, ay), rel=1e-6, abs=1e-5)


def test_each_pave_frame_is_decoded_when_its_own_bytes_arrive():
    """The emulator's H.264 (libx264, an IDR every 15 frames) in PaVE, fed to the client's path
    frame by frame: each frame's image comes out of the call that gets its bytes, from the
    first IDR on (30cb691: one frame late, the image stamped a frame period after arrival)."""
    pytest.importorskip("av")
    import numpy as np

    from mpc_landing.links.camera import H264Decoder
    from mpc_landing.world.emulators.base import HEIGHT, WIDTH, H264Encoder

    enc, dec, stream = H264Encoder(30.0), H264Decoder(), codec.PaVEStream()
    rng = np.random.default_rng(5)
    out = []
    for k in range(40):
        img = np.full((HEIGHT, WIDTH, 3), 40 + 5 * k % 200, np.uint8)
        img[rng.integers(0, HEIGHT - 40):, :40] = 255  # (something that moves)
        for payload, key in enc.encode(img, 33 * k):
            head = codec.PaVE(2, 4, 64, len(payload), WIDTH, 368, WIDTH, HEIGHT, k, 33 * k,
                              1 if key else 3)
            (frame,) = stream.feed(codec.encode_pave(head, payload))
            got = dec.decode(frame[1], keyframe=frame[0].frame_type == 1)
            out.append((k, key, len(got)))
    first_key = next(k for k, key, _ in out if key)
    assert [n for k, _, n in out if k >= first_key] == [1] * (40 - first_key), out
