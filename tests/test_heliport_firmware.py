"""The real firmware on a simulated ATmega8 (simavr), driven through pyserial."""

import os
import random
import subprocess
import time

import pytest

from mpc_landing.heliport.client import HeliportClient, HeliportTimeout
from mpc_landing.heliport.emulator import FirmwareModel
from mpc_landing.heliport.firmware import FIRMWARE_DIR, SimulatedHeliport, build
from mpc_landing.heliport.protocol import Status, position_to_pulse

SPEED = 4.0  # simulated seconds per wall second

pytestmark = pytest.mark.simavr  # (every test here runs the firmware on the simulated ATmega8)


@pytest.fixture
def heliport():
    with SimulatedHeliport(speed=SPEED) as sim:
        with HeliportClient(sim.port, timeout=3.0) as client:
            yield sim, client


def settle(client, timeout=20.0):
    deadline = time.monotonic() + timeout
    while True:
        s = client.status()
        if s != Status.BUSY:
            return s
        assert time.monotonic() < deadline, "heliport still busy"
        time.sleep(0.02)


def test_firmware_fits_the_atmega8():
    build()
    out = subprocess.run(["make", "-s", "-C", str(FIRMWARE_DIR), "size"], capture_output=True,
                         text=True, check=True).stdout
    import re

    prog = int(re.search(r"Program:\s+(\d+) bytes", out).group(1))
    data = int(re.search(r"Data:\s+(\d+) bytes", out).group(1))
    assert prog <= 8192 and data <= 1024 - 128  # leave room for the stack


def test_power_up_sequence_then_closed(heliport):
    sim, h = heliport
    assert h.status() == Status.BUSY
    assert settle(h) == Status.CLOSED
    assert h.positions() == (255, 255, 255, 255)


def test_every_command(heliport):
    sim, h = heliport
    settle(h)
    h.open()
    assert h.status() == Status.BUSY
    h.close()  # ignored while opening
    assert settle(h) == Status.OPEN and h.positions() == (0, 0, 0, 0)
    h.set_positions(10, 100, 200, 255)
    assert settle(h) == Status.AT_POSITIONS
    assert h.positions() == (10, 100, 200, 255)
    h.close()  # from I: constant speed
    assert settle(h) == Status.CLOSED
    h.open()
    time.sleep(0.3 / SPEED)
    h.close()  # ignored: still opening
    assert settle(h) == Status.OPEN
    h.close()  # from O: the Fig. 21 sequence
    time.sleep(0.2 / SPEED)
    h.open()  # opening wins over a closing in progress
    assert settle(h) == Status.OPEN


def test_garbage_ignored_and_i_timeout(heliport):
    sim, h = heliport
    settle(h)
    h._s.write(b"\x00zq\xff#")
    assert h.status() == Status.CLOSED
    h._s.write(b"I\x10\x20")  # two of four bytes, then nothing
    time.sleep(0.5 / SPEED + 0.2)  # > 100 ms of simulated time
    assert h.status() == Status.CLOSED  # S is a command again, not a position byte


def test_pulses_range_rate_and_fig21_order(heliport):
    sim, h = heliport
    settle(h)
    h.open()
    settle(h)
    time.sleep(0.4)  # the pulses take the new widths at the next frame; let the reader catch up
    open_w = {round(p.width_us) for p in sim.pulses()[-12:]}  # the last three frames
    assert open_w == {600}
    sim.clear_pulses()
    h.close()  # Fig. 21 from open
    settle(h)
    time.sleep(0.2)
    pulses = sim.pulses()
    assert all(600.0 - 0.5 <= p.width_us <= 2400.0 + 0.5 for p in pulses)
    assert round(max(p.width_us for p in pulses)) == 2400
    # 50 Hz per servo; an edge is placed by polling TCNT1, so it may land up to a few CPU
    # cycles (0.125 us each) late
    t0 = [p.t_us for p in pulses if p.servo == 0]
    periods = [b - a for a, b in zip(t0, t0[1:])]
    assert periods and all(abs(p - 20000.0) <= 0.5 for p in periods)
    # order: flaps 1, 2 reach 2400 while 3, 4 are still at 600; then 3, 4 at 2400 with 1, 2
    # back at 600; then all at 2400
    frames = {}
    for p in pulses:
        frames.setdefault(int(p.t_us // 20000), {})[p.servo] = round(p.width_us)
    seq = [tuple(f[i] for i in range(4)) for _, f in sorted(frames.items()) if len(f) == 4]
    i1 = next(i for i, w in enumerate(seq) if w[0] == w[1] == 2400)
    assert seq[i1][2] == seq[i1][3] == 600
    i2 = next(i for i, w in enumerate(seq) if i > i1 and w[2] == w[3] == 2400)
    assert seq[i2][0] == seq[i2][1] == 600
    assert seq[-1] == (2400,) * 4


def test_pulse_widths_follow_the_formula(heliport):
    sim, h = heliport
    settle(h)
    h.set_positions(0, 85, 170, 255)
    settle(h)
    time.sleep(0.4)
    last = {p.servo: p.width_us for p in sim.pulses()[-8:]}
    for servo, x in enumerate((0, 85, 170, 255)):
        assert last[servo] == pytest.approx(position_to_pulse(x), abs=0.5)  # a few cycles


def test_detach_stops_the_pulses(heliport):
    sim, h = heliport
    settle(h)
    h.detach()
    time.sleep(0.4)
    sim.clear_pulses()
    time.sleep(0.4)
    assert sim.pulses() == []
    assert h.status() == Status.CLOSED and h.positions() == (255,) * 4
    h.open()
    time.sleep(0.2)
    assert sim.pulses()


def test_differential_against_the_model(heliport):
    """Random command sequences: the firmware and the in-process model give the same replies
    at rest and the same positions (exactly: both use the firmware's integer rounding)."""
    sim, h = heliport
    model = FirmwareModel()
    rng = random.Random(5)
    settle(h)
    model.settle()
    for step in range(18):
        cmd = rng.choice(["O", "C", "I", "D", "M", "junk"])
        if cmd == "M":
            data = bytes([77, rng.choice([0, 1, 7])])
        elif cmd == "I":
            vals = [rng.randrange(256) for _ in range(4)]
            data = bytes([73] + vals)
        elif cmd == "junk":
            data = bytes([rng.choice([0, 0x41, 0x7A, 0xFF])])
        else:
            data = cmd.encode()
        h._s.write(data)
        model.write(data)
        s_fw = settle(h)
        model.settle()
        assert s_fw.letter == model.status, (step, cmd)
        assert h.positions() == model.positions, (step, cmd)


def test_no_process_left_behind_even_on_failure():
    with pytest.raises(RuntimeError, match="boom"):
        with SimulatedHeliport(speed=SPEED) as sim:
            pid = sim._proc.pid
            raise RuntimeError("boom")
    time.sleep(0.1)
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_client_reports_a_silent_heliport():
    master, slave = os.openpty()
    try:
        with HeliportClient(os.ttyname(slave), timeout=0.2, retries=1) as h:
            with pytest.raises(HeliportTimeout, match="did not answer S.*2 tries"):
                h.status()
    finally:
        os.close(master)
        os.close(slave)


def test_improved_mode_runs_its_longer_sequence(heliport):
    sim, h = heliport
    settle(h)

    def close_in_mode(mode: int) -> float:
        h.open()
        settle(h)
        h._s.write(bytes([ord("M"), mode]))
        time.sleep(0.1)
        t0 = time.monotonic()
        h.close()
        assert settle(h) == Status.CLOSED
        return time.monotonic() - t0

    # five phases of one second against three (simulated time runs SPEED times faster)
    assert close_in_mode(1) > 1.4 * close_in_mode(0)


# --- revision B: pulses under a UART flood, potentiometer feedback, framed status ----------

EDGE_CYCLES = 200  # firmware/heliport.c
_CYCLES = {"push": 2, "pop": 2, "lds": 2, "sts": 2, "ld": 2, "st": 2, "ldd": 2, "std": 2,
           "reti": 4, "ret": 4, "rcall": 3, "call": 4, "rjmp": 2, "jmp": 3, "ijmp": 2,
           "adiw": 2, "sbiw": 2, "mul": 2, "lpm": 3, "sbi": 2, "cbi": 2, "sbrc": 3, "sbrs": 3,
           "sbic": 3, "sbis": 3, "cpse": 3}  # worst cases (a taken branch: 2, a skip: 3)


def _disassembly(symbol: str) -> list[str]:
    elf = build()[0]
    out = subprocess.run(["avr-objdump", "-d", str(elf)], capture_output=True, text=True,
                         check=True).stdout
    body = out.split(f"<{symbol}>:\n", 1)[1].split("\n\n", 1)[0]
    return [line.split("\t")[2].split()[0] for line in body.splitlines() if line.count("\t") >= 2]


def _worst_cycles(ops) -> int:
    return sum(_CYCLES.get(op, 2 if op.startswith("br") else 1) for op in ops)


def test_interrupt_latency_fits_the_edge_budget():
    """The edges leave EDGE_CYCLES after their match when the timer interrupt reaches its
    polling loop before then.  Worst case, summed from the disassembly: the CPU finishes an
    instruction (4), a receive interrupt has just been entered (4) and runs whole, one main
    instruction runs after its reti (4), the timer interrupt is entered (4, +4 from sleep)
    and runs its prologue up to the loop's first read of TCNT1L.  (The main loop's cli
    window, ~10 cycles, is shorter than the receive interrupt, and a pending compare match
    outranks a pending receive: they do not add.)"""
    rx = _worst_cycles(_disassembly("__vector_11"))  # USART_RXC
    timer = _disassembly("__vector_6")  # TIMER1_COMPA
    prologue = _worst_cycles(timer[:timer.index("in", 3)])  # (the first `in` saves SREG)
    worst = 4 + 4 + rx + 4 + 8 + prologue
    assert worst < EDGE_CYCLES - 40, (rx, prologue, worst)


def test_pulses_stay_exact_and_in_range_under_a_uart_flood():
    """100 000 random bytes (every command among them, replies and all): every pulse in
    600..2400 us and a whole number of microseconds (edges exact to the cycle); then the
    commands still behave."""
    import threading

    import serial

    n = 100_000
    rng = random.Random(11)
    data = bytes(rng.randrange(256) for _ in range(n))
    with SimulatedHeliport(speed=40.0, keep_pulses=10**6) as sim:
        with serial.Serial(sim.port, 9600, timeout=0.05, write_timeout=60) as s:
            stop = threading.Event()

            def drain():  # read the replies while writing: one thread doing both deadlocks
                while not stop.is_set():
                    s.read(4096)

            reader = threading.Thread(target=drain, daemon=True)
            reader.start()
            try:
                for i in range(0, n, 512):
                    s.write(data[i:i + 512])
                s.flush()
                time.sleep(2.0)  # 80 simulated s: the buffered bytes are taken in
            finally:
                stop.set()
                reader.join(timeout=5)
        pulses = sim.pulses()
        assert len(pulses) > 10_000
        bad = [p for p in pulses if not 600.0 <= p.width_us <= 2400.0
               or abs(p.width_us - round(p.width_us)) > 1e-6]
        assert bad == [], bad[:5]
        print(f"\n{n} random bytes: {len(pulses)} pulses, {len(bad)} outside 600-2400 us or "
              f"off the whole microsecond")
        with HeliportClient(sim.port, timeout=3.0) as h:
            time.sleep(0.2)  # an I or M the flood left open times out (100 ms)
            h.open()
            assert settle(h) == Status.OPEN and h.positions() == (0, 0, 0, 0)
            h.set_positions(10, 20, 30, 40)
            assert settle(h) == Status.AT_POSITIONS and h.positions() == (10, 20, 30, 40)
            h.close()
            assert settle(h) == Status.CLOSED and h.positions() == (255,) * 4


def _framed(h):
    # (through the client's read, which waits for the whole frame: a bare read with the
    # port's last timeout returned 7 of 8 bytes on a loaded machine)
    return h.framed_status()


def _settle_framed(h, timeout=20.0):
    deadline = time.monotonic() + timeout
    while (f := _framed(h)).status == Status.BUSY:
        assert time.monotonic() < deadline, "heliport still busy"
        time.sleep(0.02)
    return f


def test_framed_status_measures_the_flaps_and_reports_a_jam(heliport):
    sim, h = heliport
    settle(h)
    time.sleep(0.1)  # the servos follow the pulses of the next frame
    f = _settle_framed(h)
    assert (f.status, f.positions, f.feedback, f.attached, f.jammed) == \
        (Status.CLOSED, (255,) * 4, True, True, ())
    h.open()
    settle(h)
    sim.jam(2, 1800.0)  # a hull in flap 3's way
    h.close()
    assert settle(h) == Status.CLOSED  # S reports the commanded positions, as in the thesis
    assert h.positions() == (255,) * 4
    time.sleep(0.8 / SPEED * 2)  # 0.5 s settled away from its command: a stall
    f = _framed(h)
    assert f.status == Status.JAMMED and f.jammed == (2,) and f.feedback
    assert f.positions[2] == 170 and f.positions[:2] == (255, 255)  # p(1800 us) = 170
    sim.free(2)
    time.sleep(0.1)
    f = _settle_framed(h)
    assert f.status == Status.CLOSED and f.positions == (255,) * 4


def test_framed_status_says_when_there_is_no_feedback():
    with SimulatedHeliport(speed=SPEED, feedback=False) as sim:
        with HeliportClient(sim.port, timeout=3.0) as h:
            settle(h)
            sim.jam(0, 1800.0)
            h.open()
            settle(h)
            h.close()
            settle(h)
            time.sleep(0.3)
            f = _settle_framed(h)
            assert f.status == Status.CLOSED and not f.feedback and f.jammed == ()
            assert f.positions == (255,) * 4  # commanded: nothing measured


def test_a_jam_with_the_firmware_in_the_loop_fails_the_landing(monkeypatch):
    """The hull lands outside the working space (forced): the mechanics jam flap 1 on the
    simulated MCU's servo, its potentiometer reads the stall, F says J, the landing fails.
    The same landing without the jam is centred and measured."""
    import mpc_landing.world.world as world
    from mpc_landing.heliport.link import SerialHeliport
    from mpc_landing.trials.simulated import run_landing
    from mpc_landing.world.scenario import Scenario

    results = []
    for jam in (False, True):
        if jam:
            monkeypatch.setattr(world, "workspace_half_side", lambda yaw: -1.0)
        with SimulatedHeliport(speed=8.0) as sim:
            with HeliportClient(sim.port, timeout=3.0) as client:
                client.wait_for(Status.CLOSED, 20.0)
                results.append(run_landing(Scenario.load("static"), "mpc", 2,
                                           heliport=SerialHeliport(client, 8.0, sim),
                                           mechanics="surrogate"))
    ok, jammed = results
    assert ok.success and ok.centering == "measured", ok.failure
    assert not jammed.success and "flap stalled short of closed (1 at 170)" in jammed.failure
