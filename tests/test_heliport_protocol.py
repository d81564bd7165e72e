import pytest

from mpc_landing.heliport.emulator import FirmwareModel
from mpc_landing.heliport.protocol import (ProtocolError, Status, decode_positions,
                                           decode_status, encode_set_positions,
                                           position_to_pulse, pulse_to_position)


def test_conversions_match_the_thesis_formulas_exactly():
    # Sect. 5.2.3: wp = (120/17) x + 600, p = (17/120) wp - 85, both rounded.
    for x in range(256):
        assert position_to_pulse(x) == round(120 / 17 * x + 600)
    for wp in range(600, 2401):
        assert pulse_to_position(wp) == round(17 / 120 * wp - 85 + 1e-12)
    assert position_to_pulse(0) == 600 and position_to_pulse(255) == 2400
    # the round trip loses at most one unit ("small inaccuracies", thesis)
    assert max(abs(pulse_to_position(position_to_pulse(x)) - x) for x in range(256)) <= 1


def test_codec():
    assert encode_set_positions(0, 10, 200, 255) == b"I\x00\n\xc8\xff"
    assert decode_status(b"B") is Status.BUSY
    assert decode_positions(b"\x00\x01\x02\xff") == (0, 1, 2, 255)
    with pytest.raises(ProtocolError, match="not one of"):
        decode_status(b"x")
    with pytest.raises(ProtocolError, match="four bytes"):
        decode_positions(b"\x01\x02")
    with pytest.raises(ValueError, match="flap 3"):
        encode_set_positions(0, 0, 256, 0)


def test_model_power_up_runs_fig21_then_reports_closed():
    m = FirmwareModel()
    m.write(b"S")
    assert m.read() == b"B"
    order = []
    while m.status == "B":
        m.advance(0.02)
        order.append(tuple(m.pulse_widths))
    # Fig. 21: corner (1, 2) closes, then (3, 4) closes while (1, 2) opens, then (1, 2) again
    first_full = next(w for w in order if w[0] == w[1] == 2400)
    assert first_full[2] == first_full[3] == 600
    mid = next(w for w in order if w[2] == w[3] == 2400)
    assert mid[0] == mid[1] == 600
    assert order[-1] == (2400,) * 4
    m.write(b"SP")
    assert m.read() == b"C\xff\xff\xff\xff"


def test_model_commands_and_edge_cases():
    m = FirmwareModel()
    m.settle()
    m.write(b"O")
    m.advance(0.1)
    m.write(b"C")  # ignored while opening
    m.settle()
    assert m.status == "O"
    m.write(b"I\x10\x20\x30\x40")
    m.settle()
    assert m.status == "I" and m.positions == (16, 32, 48, 64)
    m.write(b"C")  # from I: constant speed
    m.advance(0.04)
    assert len(set(m.pulse_widths)) == 4  # all move together, keeping their offsets
    m.settle()
    assert m.status == "C"
    m.write(b"D")
    assert m.pulse_widths is None and m.status == "C"
    m.write(b"O")  # re-attaches
    assert m.pulse_widths is not None
    m.write(b"xyz\x00")  # garbage ignored (no reply)
    assert m.read() == b""


def test_model_i_timeout():
    m = FirmwareModel()
    m.settle()
    m.write(b"I\x10\x20")
    m.advance(0.2)  # the other two bytes never come
    m.write(b"S")  # a command again, not a position byte
    assert m.read() == b"C"


def test_model_mode_command_selects_the_sequence():
    m = FirmwareModel()
    m.settle()
    m.write(b"O")
    m.settle()
    m.write(b"M\x01C")
    assert m.seq_mode == 1 and m.status == "B"
    frames = m.settle()
    assert frames > 200 and m.status == "C"  # five one-second phases
    m.write(b"OM\x07")  # an unknown mode is ignored
    m.settle()
    assert m.seq_mode == 1
