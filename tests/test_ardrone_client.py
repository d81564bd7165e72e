"""The AR.Drone client against a drone that is not ours: a small fake built in this file from
pyardrone's navdata structures (ctypes layouts of the SDK's C structs) and a regular
expression for the AT text, following the protocol facts (docs/ardrone.md).  It checks the
handshake, the units and signs of navdata and PCMD, the keep-alive and the watchdog, and the
client's own safety stops.  Loopback only (127.0.0.6); every loop bounded."""

import ctypes
import math
import re
import socket
import struct
import threading
import time

import pytest

from mpc_landing.links.ardrone import ARDroneClient, ARDroneError
from mpc_landing.messages import Limits
from mpc_landing.messages import Command, ControlState

pytest.importorskip("pyardrone")
from pyardrone.navdata.options import Cks, Demo, Metadata, PhysMeasures  # noqa: E402

ADDRESS = "127.0.0.6"
AT_RE = re.compile(rb"AT\*([A-Z_]+)=(\d+)((?:,(?:\"[^\"]*\"|-?\d+))*)[\r\n]")
BOOTSTRAP, ACK, DEMO, WATCHDOG = 1 << 11, 1 << 6, 1 << 10, 1 << 30


def _f(i: str) -> float:
    return struct.unpack("<f", struct.pack("<i", int(i)))[0]


class FakeDrone:
    """Navdata from pyardrone's structs at 15 Hz; AT commands recorded with their times."""

    def __init__(self, demo_values):
        self.nav = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.nav.bind((ADDRESS, 5554))
        self.at = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.at.bind((ADDRESS, 5556))
        for s in (self.nav, self.at):
            s.settimeout(0.05)
        self.values = demo_values
        self.options = 1  # general:navdata_options: the demo option alone
        self.state = BOOTSTRAP
        self.silent = False
        self.watchdog = False
        self.commands: list[tuple[float, str, list]] = []  # (time, name, args)
        self.client = None
        self.seq = 0
        self.stop = threading.Event()
        self.threads = [threading.Thread(target=f, daemon=True)
                        for f in (self._serve_at, self._serve_nav)]

    def __enter__(self):
        for th in self.threads:
            th.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        for th in self.threads:
            th.join(2.0)
        self.nav.close()
        self.at.close()

    def packet(self) -> bytes:
        self.seq += 1
        state = self.state | (WATCHDOG if self.watchdog else 0)
        head = Metadata(header=0x55667788, state=state, sequence_number=self.seq)
        body = bytes(head)
        if self.state & DEMO:
            demo = Demo(tag=0, size=ctypes.sizeof(Demo), **self.values)
            body += bytes(demo)
            if self.options & 1 << 3:  # phys_measures: 50 mg forward, 20 mg right, 1 g down
                body += bytes(PhysMeasures(tag=3, size=ctypes.sizeof(PhysMeasures),
                                           phys_accs=(50.0, 20.0, -1000.0)))
        cks = Cks(tag=0xFFFF, size=8, value=sum(body) & 0xFFFFFFFF)
        return body + bytes(cks)

    def _serve_nav(self):
        next_t = 0.0
        while not self.stop.is_set():
            try:
                _, addr = self.nav.recvfrom(64)
                self.client = addr
            except socket.timeout:
                pass
            if self.client and time.monotonic() >= next_t and not self.silent:
                next_t = time.monotonic() + 1 / 15
                self.nav.sendto(self.packet(), self.client)

    def _serve_at(self):
        while not self.stop.is_set():
            try:
                data, _ = self.at.recvfrom(2048)
            except socket.timeout:
                continue
            assert len(data) <= 1024
            t = time.monotonic()
            for name, _seq, args in AT_RE.findall(data):
                fields = [a.strip(b'"').decode() for a in re.findall(rb'"[^"]*"|-?\d+',
                                                                    args)]
                name = name.decode()
                self.commands.append((t, name, fields))
                if name == "CONFIG":
                    if fields[0] == "general:navdata_demo" and fields[1] == "TRUE":
                        self.state = (self.state & ~BOOTSTRAP) | DEMO
                    if fields[0] == "general:navdata_options":
                        self.options = int(fields[1])
                    self.state |= ACK
                elif name == "CTRL" and fields[0] == "5":
                    self.state &= ~ACK
                elif name == "COMWDG":
                    self.watchdog = False

    def names(self):
        return [c[1] for c in self.commands]

    def last(self, name):
        return next(c for c in reversed(self.commands) if c[1] == name)


# hovering, 75 % battery, theta 5 deg nose up, phi 2 deg right down, psi 90 deg clockwise,
# 1.2 m, vx 300 mm/s forward, vy 100 mm/s right, vz 0
VALUES = dict(ctrl_state=4 << 16, vbat_flying_percentage=75, theta=5000.0, phi=2000.0,
              psi=90000.0, altitude=1200, vx=300.0, vy=100.0, vz=0.0)


@pytest.fixture
def fake():
    with FakeDrone(VALUES) as f:
        yield f


def _until(cond, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.01)
    return False


def test_handshake_and_navdata_in_si_rep103(fake):
    with ARDroneClient(ADDRESS, video=False) as c:
        names = fake.names()
        i = names.index("CONFIG")
        assert fake.commands[i][2] == ["general:navdata_demo", "TRUE"]
        assert "CTRL" in names[i:] and fake.commands[names.index("CTRL", i)][2] == ["5", "0"]
        n = c.navdata()
        assert n.control_state == ControlState.HOVERING and n.battery == 0.75
        # SDK: theta nose up > 0, phi right down > 0, psi clockwise > 0, vy to the right;
        # REP-103: pitch nose down > 0, roll right down > 0, yaw counter-clockwise > 0, y left
        assert n.pitch == pytest.approx(-math.radians(5.0))
        assert n.roll == pytest.approx(math.radians(2.0))
        assert n.yaw == pytest.approx(-math.pi / 2)
        assert n.altitude == pytest.approx(1.2)
        assert n.velocity_body == pytest.approx((0.3, -0.1))
        # the accelerometer was asked for (demo + phys_measures), in mg with y to the right
        assert fake.commands[names.index("CONFIG", i + 1)][2] == ["general:navdata_options",
                                                                 "9"]
        assert n.accel_body == pytest.approx((0.05 * 9.80665, -0.02 * 9.80665), rel=1e-6)


def test_limits_are_configured_each_acknowledged(fake):
    with ARDroneClient(ADDRESS, video=False) as c:
        c.setup(Limits(tilt_max=0.2, vz_max=0.8, yaw_rate_max=1.5, altitude_max=2.5))
        configs = {c_[2][0]: c_[2][1] for c_ in fake.commands if c_[1] == "CONFIG"}
        assert float(configs["control:euler_angle_max"]) == pytest.approx(0.2)
        assert configs["control:control_vz_max"] == "800"  # mm/s
        assert float(configs["control:control_yaw"]) == pytest.approx(1.5)
        assert configs["control:altitude_max"] == "2500"  # mm
        # every CONFIG after the first is preceded by CONFIG_IDS and followed by CTRL 5
        names = fake.names()
        for k, name in enumerate(names):
            if name == "CONFIG" and fake.commands[k][2][0] != "general:navdata_demo":
                assert names[k - 1] == "CONFIG_IDS" and "CTRL" in names[k:]


def test_pcmd_fractions_and_signs(fake):
    with ARDroneClient(ADDRESS, video=False) as c:
        c.setup(Limits(tilt_max=0.2, vz_max=0.8, yaw_rate_max=1.5))
        n0 = len(fake.commands)
        c.send(Command(pitch=0.1, roll=-0.05, vz=0.4, yaw_rate=0.75))
        assert _until(lambda: any(x[1] == "PCMD" and x[2][0] == "1"
                                  for x in fake.commands[n0:]), 1.0)
        flag, roll, pitch, gaz, yaw = fake.last("PCMD")[2]
        assert flag == "1"
        # nose down (forward) is SDK pitch < 0, roll left is SDK roll < 0, a counter-
        # clockwise yaw rate is SDK yaw < 0; fractions of the configured limits
        assert (_f(roll), _f(pitch), _f(gaz), _f(yaw)) == pytest.approx((-0.25, -0.5, 0.5,
                                                                         -0.5), abs=1e-7)


def test_keepalive_watchdog_and_a_stale_command_hovers(fake):
    with ARDroneClient(ADDRESS, video=False) as c:
        c.send(Command(pitch=0.05))
        t0 = time.monotonic()
        time.sleep(1.0)
        sends = [x for x in fake.commands if x[1] == "REF" and x[0] > t0]
        assert 20 <= len(sends) <= 45  # every ~30 ms (not a timing test: a wide band)
        pcmds = [x for x in fake.commands if x[1] == "PCMD" and x[0] > t0 + 0.4]
        assert pcmds and all(x[2][0] == "0" for x in pcmds)  # > 250 ms old: hover
        fake.watchdog = True
        n0 = len(fake.commands)
        assert _until(lambda: "COMWDG" in fake.names()[n0:], 1.0)


@pytest.mark.rehearsal
def test_silent_navdata_hovers_then_lands_and_sets_the_fault(fake):
    with ARDroneClient(ADDRESS, video=False) as c:
        c.takeoff()
        for _ in range(10):
            c.send(Command(pitch=0.05))
            time.sleep(0.03)
        fake.silent = True
        t0 = time.monotonic()
        assert _until(lambda: c.fault is not None, 4.0)
        t_fault = time.monotonic() - t0
        time.sleep(0.5)
        ref_bits = [int(x[2][0]) for x in fake.commands if x[1] == "REF" and x[0] > t0 + 2.3]
        assert ref_bits and all(not b & (1 << 9) for b in ref_bits)  # REF land
        hover = [x for x in fake.commands if x[1] == "PCMD" and t0 + 0.35 < x[0] < t0 + 1.9]
        assert hover and all(x[2][0] == "0" for x in hover)
        kinds = [k for _, k in c.safety]
        assert kinds[:2] == ["hover", "land"]
        assert 1.9 < t_fault < 3.0
        assert "navdata silent" in c.fault


def test_no_navdata_is_a_clear_error():
    c = ARDroneClient("127.0.0.8", video=False)  # nothing serves there
    with pytest.raises(ARDroneError, match="no navdata"):
        c.connect(timeout=0.5)


# --- hostile input (issue 30): each of these failed on 30cb691 -------------------------------

def _packet(seq, **values):
    """A well-formed navdata packet (pyardrone's structs) with the given demo values."""
    v = dict(VALUES, **values)
    body = bytes(Metadata(header=0x55667788, state=DEMO, sequence_number=seq & 0xFFFFFFFF))
    body += bytes(Demo(tag=0, size=ctypes.sizeof(Demo), **v))
    return body + bytes(Cks(tag=0xFFFF, size=8, value=sum(body) & 0xFFFFFFFF))


def _fresh(c, within=0.25, timeout=1.5):
    """The client's navdata is taken again: a sample newer than now - ``within``."""
    t0 = c.now()
    return _until(lambda: c.navdata().t > t0 and c.now() - c.navdata().t < within, timeout)


def test_a_stray_sequence_number_is_no_wall(fake):
    # 30cb691: one packet numbered 2^32 - 1 made the client drop every later one
    with ARDroneClient(ADDRESS, video=False) as c:
        assert _fresh(c)
        fake.nav.sendto(_packet(2**32 - 1), fake.client)
        time.sleep(0.05)
        assert _fresh(c) and _fresh(c)  # the real stream goes on
        assert c.fault is None


def test_a_restarted_drone_is_followed(fake):
    with ARDroneClient(ADDRESS, video=False) as c:
        assert _fresh(c)
        fake.seq = 40000  # far ahead: a jump, followed once the next packet confirms it
        time.sleep(0.1)
        assert _fresh(c)
        fake.seq = 0  # the drone restarted: it counts from 1 again
        time.sleep(0.1)
        assert _fresh(c)
        assert c.rejected.get("navdata: late, repeated or a jump", 0) <= 2


def test_a_nan_command_hovers_and_the_sender_lives(fake):
    # 30cb691: Command(nan, ...) killed the only AT sender; land and emergency did nothing
    with ARDroneClient(ADDRESS, video=False) as c:
        c.takeoff()
        for bad in (Command(math.nan, 0.0, 0.0, 0.0), Command(0.0, math.inf, 0.0, 0.0)):
            c.send(bad)
            time.sleep(0.1)  # (the sender's rounds run on it)
        t0 = time.monotonic()
        c.land()
        assert _until(lambda: any(x[1] == "REF" and x[0] > t0 and not int(x[2][0]) & 1 << 9
                                  for x in fake.commands), 1.0)
        pcmds = [x for x in fake.commands if x[1] == "PCMD" and x[0] > t0 - 0.5]
        assert pcmds and all(math.isfinite(_f(a)) for x in pcmds for a in x[2][1:])
        assert c.fault is None and c.rejected["command: not finite"] == 2


@pytest.mark.parametrize("field, value", [
    ("theta", 5e36), ("phi", -5e36), ("vx", 3e38), ("vy", -3e38), ("vz", 3e38),
    ("altitude", 2_000_000_000), ("altitude", -2_000_000_000)])
def test_absurd_navdata_never_reaches_the_lander(fake, field, value):
    # 30cb691: pitch 5e33 rad, velocity 3e35 m/s, altitude +-2e6 m reached the lander
    with ARDroneClient(ADDRESS, video=False) as c:
        assert _fresh(c)
        for _ in range(5):
            fake.nav.sendto(_packet(fake.seq + 1, **{field: value}), fake.client)
            time.sleep(0.01)
            n = c.navdata()
            assert abs(n.pitch) <= math.pi / 2 and abs(n.roll) <= math.pi / 2, n
            assert max(abs(n.velocity_body[0]), abs(n.velocity_body[1]), abs(n.vz)) <= 15, n
            assert -1.0 <= n.altitude <= 100.0, n
        assert sum(k for r, k in c.rejected.items() if "out of bounds" in r) == 5


def test_a_yaw_jump_is_no_yaw_rate_of_hundreds(fake):
    # 30cb691: a yaw 180 deg off for one packet gave a yaw rate of 231 rad/s
    with ARDroneClient(ADDRESS, video=False) as c:
        assert _fresh(c)
        fake.nav.sendto(_packet(fake.seq + 1, psi=-90000.0), fake.client)
        time.sleep(0.004)
        fake.nav.sendto(_packet(fake.seq + 2), fake.client)
        deadline = time.monotonic() + 0.3
        while time.monotonic() < deadline:
            assert abs(c.navdata().yaw_rate) <= 4 * math.pi  # (twice the SDK's 350 deg/s)
            time.sleep(0.004)
