"""The AR.Drone emulator: a third-party client (pyardrone, PyPI) flies it over loopback; the
emulated firmware's states, sequence numbers, limits, watchdog and emergency from the
protocol facts (docs/ardrone.md); random datagrams never stop it.  Every network loop here is
bounded in count and time; the emulator serves 127.0.0.3 only."""

import json
import math
import socket
import struct
import time

import numpy as np
import pytest

from mpc_landing.world.scenario import Scenario
from mpc_landing.protocols import ardrone as codec
from mpc_landing.protocols.ardrone import (ACK_BIT, BOOTSTRAP_BIT, COM_LOST_BIT,
                                          COM_WATCHDOG_BIT, DEMO_BIT, EMERGENCY_BIT)
from mpc_landing.world.emulators.drone import EmulatedDrone
from mpc_landing.world.emulators.ardrone import DroneEmulator
from mpc_landing.world.emulators.base import EmulatorError, check_loopback
from mpc_landing.messages import ControlState as CS

ADDRESS = "127.0.0.3"


def _scenario():
    return Scenario.load("s0_calm")


def _until(cond, timeout, step=0.01):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step)
    return False


# --- the emulated firmware, pure --------------------------------------------------------------

class Feeder:
    """Drives an EmulatedDrone step by step with AT commands (sequence numbers its own)."""

    def __init__(self):
        self.d = EmulatedDrone(_scenario(), 0)
        self.seq = 0

    def run(self, seconds, *makers):
        for _ in range(int(round(seconds / self.d.dt))):
            cmds = []
            for make in makers:
                self.seq += 1
                cmds.append(make(self.seq))
            self.d.receive(cmds, self.d.t)
            self.d.step()

    def states(self):
        return [s for _, s in self.d.transitions]


def test_takeoff_hover_fly_land_pass_through_the_sdk_states():
    f = Feeder()
    f.run(4.0, lambda q: codec.ref(q, takeoff=True))
    assert f.states() == [CS.LANDED, CS.TAKING_OFF, CS.HOVERING]
    assert 0.9 < f.d.world.state.position[2] < 1.3  # the firmware's take-off height (1 m)
    f.run(1.0, lambda q: codec.ref(q, takeoff=True), lambda q: codec.pcmd(q, 0.0, -0.5, 0, 0))
    assert f.d.state == CS.FLYING
    # PCMD pitch -0.5 of euler_angle_max 0.21 rad: nose down 0.105 rad (forward)
    assert f.d.last_command.pitch == pytest.approx(0.105, abs=1e-7)
    f.run(0.5, lambda q: codec.ref(q, takeoff=True))  # no PCMD for 250 ms: hover
    assert f.d.state == CS.HOVERING
    f.run(5.0, lambda q: codec.ref(q))
    assert f.states()[-2:] == [CS.LANDING, CS.LANDED]
    assert f.d.world.on_floor and f.d.world.state.position[2] == 0.0
    f.run(1.0, lambda q: codec.ref(q, takeoff=True))  # a new take-off after the landing
    assert f.d.state in (CS.TAKING_OFF, CS.HOVERING)


def test_a_landing_with_the_takeoff_bit_still_set_does_not_take_off_again():
    f = Feeder()
    f.run(3.0, lambda q: codec.ref(q, takeoff=True))
    f.d._traffic_t = -10.0  # (com lost: the firmware lands by itself)
    f.d.step()
    assert f.d.state == CS.LANDING
    f.run(5.0, lambda q: codec.ref(q, takeoff=True))
    assert f.d.state == CS.LANDED  # the bit must fall and rise again


def test_commands_numbered_below_the_last_are_dropped_and_one_restarts_the_count():
    d = EmulatedDrone(_scenario(), 0)
    d.receive([codec.config(10, "control:euler_angle_max", "0.3")], 0.0)
    d.receive([codec.config(5, "control:euler_angle_max", "0.1")], 0.0)  # late: dropped
    assert d.limits["tilt"] == pytest.approx(0.3)
    d.receive([codec.config(1, "control:euler_angle_max", "0.1")], 0.0)  # a restart
    assert d.limits["tilt"] == pytest.approx(0.1)


def test_config_limits_are_clamped_to_the_sdk_ranges_and_scaled_to_si():
    d = EmulatedDrone(_scenario(), 0)
    d.receive([codec.config(1, "control:euler_angle_max", "2.0"),
               codec.config(2, "control:control_vz_max", "1000"),
               codec.config(3, "control:control_yaw", "0.1"),
               codec.config(4, "control:altitude_max", "2500")], 0.0)
    assert d.limits == {"tilt": 0.52, "vz": 1.0, "yaw": 0.7, "altitude": 2.5}


def test_state_bits_bootstrap_ack_demo_watchdog_com_lost():
    d = EmulatedDrone(_scenario(), 0)
    d.receive([codec.comwdg(1)], 0.0)
    assert d.state_bits() & BOOTSTRAP_BIT and not d.state_bits() & DEMO_BIT
    d.receive([codec.config(2, "general:navdata_demo", "TRUE")], 0.0)
    assert d.state_bits() & ACK_BIT and d.state_bits() & DEMO_BIT
    d.receive([codec.ctrl(3, 5)], 0.0)
    assert not d.state_bits() & ACK_BIT
    for _ in range(3):  # 100 ms without traffic: the com-watchdog bit
        d.step()
    assert d.state_bits() & COM_WATCHDOG_BIT and not d.state_bits() & COM_LOST_BIT
    d.receive([codec.comwdg(4)], d.t)
    assert not d.state_bits() & COM_WATCHDOG_BIT
    for _ in range(int(2.1 / d.dt)):
        d.step()
    assert d.state_bits() & COM_LOST_BIT
    # demo packets decode with the drone's own numbers (our codec; pyardrone below)
    pk = codec.decode_navdata(d.navdata_packet())
    assert pk.demo.control_state == CS.LANDED and pk.sequence == d.navdata_sequence


def test_emergency_cuts_the_motors_on_the_rising_edge_and_a_second_edge_resets():
    f = Feeder()
    f.run(3.0, lambda q: codec.ref(q, takeoff=True))
    f.run(0.1, lambda q: codec.ref(q, emergency=True))
    assert f.d.emergency and f.d.state_bits() & EMERGENCY_BIT
    f.run(0.1, lambda q: codec.ref(q, emergency=True))  # held: no second edge
    assert f.d.emergency
    f.run(4.0, lambda q: codec.ref(q))
    assert f.d.state == CS.LANDED
    f.run(0.1, lambda q: codec.ref(q, emergency=True))
    assert not f.d.emergency


def test_the_emulator_serves_loopback_only():
    for bad in ("192.168.1.1", "10.0.0.2", "0.0.0.0", "example.org"):
        with pytest.raises(EmulatorError):
            check_loopback(bad)
    assert check_loopback("127.0.0.9") == "127.0.0.9"


# --- a third-party client flies it --------------------------------------------------------------

@pytest.mark.rehearsal
def test_pyardrone_takes_off_flies_and_lands_the_emulator():
    pyardrone = pytest.importorskip("pyardrone")
    from pyardrone import at

    events = []
    d = EmulatedDrone(_scenario(), 0)
    with DroneEmulator(d, ADDRESS, video=False, on_event=events.append) as em:
        class Client(pyardrone.HelperMixin, pyardrone.ARDroneBase):
            """pyardrone's drone without its video mixin (the AT and navdata protocol)."""

        drone = Client(host=ADDRESS)
        try:
            assert drone.navdata_ready.wait(3.0), "pyardrone got no navdata"
            assert drone.state.navdata_bootstrap
            drone.send(at.CONFIG("general:navdata_demo", True))
            assert _until(lambda: hasattr(drone.navdata, "demo"), 3.0)
            seen = []

            def major():
                s = drone.navdata.demo.ctrl_state >> 16
                if not seen or seen[-1] != s:
                    seen.append(s)
                return s

            deadline = time.monotonic() + 8.0
            while major() != 4 and time.monotonic() < deadline:  # 4: hovering
                drone.takeoff()
                time.sleep(0.03)
            assert seen[-2:] == [6, 4], seen  # taking off, then hovering
            for _ in range(30):
                drone.move(forward=0.5, cw=0.4)
                major()
                time.sleep(0.03)
            assert major() == 3  # flying
            with em.lock:
                cmd = d.last_command
            # forward 0.5 of 0.21 rad; cw 0.4 of 1.75 rad/s is a negative (REP-103) yaw rate
            assert cmd.pitch == pytest.approx(0.105, abs=1e-6)
            assert cmd.yaw_rate == pytest.approx(-0.7, abs=1e-6)
            assert cmd.roll == 0.0 and cmd.vz == 0.0
            deadline = time.monotonic() + 8.0
            while major() != 2 and time.monotonic() < deadline:  # 2: landed
                drone.land()
                time.sleep(0.03)
            assert seen[-2:] == [8, 2], seen  # landing, then landed
        finally:
            drone.close()
    assert [e["state"] for e in events if e["event"] == "state"] == [
        "TAKING_OFF", "HOVERING", "FLYING", "LANDING", "LANDED"]
    assert em.bad_datagrams == 0


def test_random_datagrams_do_not_stop_the_emulator():
    rng = np.random.default_rng(7)
    d = EmulatedDrone(_scenario(), 0)
    with DroneEmulator(d, ADDRESS, video=False) as em:
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(0.5)
        try:
            for i in range(300):
                n = int(rng.integers(0, 1400))
                junk = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
                if i % 3 == 0:  # AT-like text with garbage fields
                    junk = b"AT*" + bytes(rng.choice(list(b"PCMDREF=,0123456789\"\r-"), 60))
                tx.sendto(junk, (ADDRESS, 5556))
                tx.sendto(junk[:64], (ADDRESS, 5554))
            rx.sendto(b"\x01\x00\x00\x00", (ADDRESS, 5554))
            got = None
            for _ in range(20):  # still serving navdata to a real trigger
                try:
                    data, addr = rx.recvfrom(4096)
                except socket.timeout:
                    rx.sendto(b"\x01\x00\x00\x00", (ADDRESS, 5554))
                    continue
                got = codec.decode_navdata(data)
                break
            assert got is not None and addr == (ADDRESS, 5554)
            assert all(th.is_alive() for th in em._threads)
            assert em.bad_datagrams > 50
        finally:
            tx.close()
            rx.close()


def test_navdata_floats_follow_the_sdk_units_pyardrone_reads():
    pytest.importorskip("pyardrone")
    from pyardrone.navdata import NavData

    d = EmulatedDrone(_scenario(), 0)
    d.receive([codec.config(1, "general:navdata_demo", "TRUE")], 0.0)
    nav = d.world.navdata()
    pk = NavData(d.navdata_packet())
    # theta/phi/psi in millidegrees (nose up, right down, clockwise: the SDK's), altitude mm
    assert pk.demo.theta == pytest.approx(-math.degrees(nav.pitch) * 1000, rel=1e-5, abs=1e-2)
    assert pk.demo.psi == pytest.approx(-math.degrees(nav.yaw) * 1000, rel=1e-5)
    assert pk.demo.altitude == round(1000 * nav.altitude)
    assert pk.demo.vbat_flying_percentage == 100
    assert struct.unpack("<I", struct.pack("<I", pk.metadata.state))[0] == d.state_bits()
    assert not hasattr(pk, "phys_measures")  # only when asked for
    # general:navdata_options with bit 3 adds phys_measures: the accelerometer in mg, y right
    d.receive([codec.config(2, "general:navdata_options", "9")], 0.0)
    ax, ay = d.world.navdata().accel_body
    accs = NavData(d.navdata_packet()).phys_measures.phys_accs
    assert accs[0] == pytest.approx(ax / 9.80665e-3, rel=1e-5)
    assert accs[1] == pytest.approx(-ay / 9.80665e-3, rel=1e-5)


# --- hostile input (issue 30): each of these failed on 30cb691 -------------------------------

def test_a_pcmd_integer_beyond_32_bits_is_one_bad_command():
    # 30cb691: AT*PCMD with an integer outside int32 killed the AT thread (struct.error)
    f = Feeder()
    f.d.receive([codec.ATCommand("PCMD", 1, (1, 2**31 + 5, 0, 0, 0))], f.d.t)  # decoded raw
    f.d.receive(codec.decode_at(b"AT*PCMD=2,1,0,-1082130432,0,0\r"), f.d.t)  # pitch -1
    assert f.d._pcmd is not None and f.d._pcmd.pitch > 0  # the next command is applied
    for text in (b"AT*PCMD=3,1,99999999999,0,0,0\r", b"AT*PCMD=3,1,-4294967296,0,0,0\r"):
        with pytest.raises(codec.CodecError, match="32"):
            codec.decode_at(text)


def test_a_huge_sequence_number_is_dropped_not_a_wall():
    # 30cb691: a command numbered with 900 digits made every later command drop
    with pytest.raises(codec.CodecError, match="sequence number"):
        codec.decode_at(b"AT*REF=" + b"9" * 900 + b",290718208\r")
    d = EmulatedDrone(_scenario(), 0)
    with DroneEmulator(d, ADDRESS, video=False) as em:
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            tx.sendto(b"AT*PCMD=" + b"9" * 900 + b",1,0,0,0,0\r", (ADDRESS, 5556))
            tx.sendto(b"AT*CONFIG=5,\"control:altitude_max\",\"2500\"\r", (ADDRESS, 5556))
            assert _until(lambda: em.drone.config.get("control:altitude_max") == "2500", 1.0)
            assert em.bad_datagrams == 1 and all(th.is_alive() for th in em._threads)
        finally:
            tx.close()


def test_an_emulator_thread_that_dies_is_seen():
    d = EmulatedDrone(_scenario(), 0)
    em = DroneEmulator(d, ADDRESS, video=False)

    def boom():
        raise RuntimeError("injected")

    em._run_threads(boom)
    assert _until(lambda: em.failure is not None, 1.0)
    assert "boom thread: RuntimeError: injected" in em.failure


def test_the_emulator_process_serves_on_when_stdin_closes():
    # 30cb691: `mpc-landing drone emulate &` in a script (stdin /dev/null) exited at once
    import signal
    import subprocess
    import sys

    p = subprocess.Popen([sys.executable, "-m", "mpc_landing.cli", "drone", "emulate",
                          "--address", "127.0.0.17", "--no-video"], stdin=subprocess.DEVNULL,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert json.loads(p.stdout.readline())["event"] == "ready"
        time.sleep(1.0)
        assert p.poll() is None  # still serving
        rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(0.5)
        try:
            got = None
            for _ in range(10):
                rx.sendto(b"\x01\x00\x00\x00", ("127.0.0.17", 5554))
                try:
                    got = codec.decode_navdata(rx.recvfrom(4096)[0])
                    break
                except socket.timeout:
                    continue
            assert got is not None
        finally:
            rx.close()
        p.send_signal(signal.SIGTERM)
        assert p.wait(10) == 0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(5)
