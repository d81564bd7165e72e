"""The MAVLink backend against independent implementations: the emulator flown by MAVSDK (a
ground station) and by pymavlink's mavutil; the client against a fake vehicle written here
with pymavlink, its attitude quaternions read back with pymavlink's own Quaternion, and its
LANDING_TARGET decoded by MAVSDK's MAVLink-direct API.  Loopback only (127.0.0.13-.16), every
wait bounded."""

import json
import math
import socket
import threading
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpc_landing import units
from mpc_landing.heliport.link import ModelHeliport
from mpc_landing.world.scenario import Scenario
from mpc_landing.messages import Command, ControlState, Limits, Navdata
from mpc_landing.world.emulators.autopilot import EmulatedAutopilot
from mpc_landing.links.mavlink.client import MavlinkVehicle
from mpc_landing.world.emulators.mavlink import MavlinkEmulator
from mpc_landing.protocols.mavlink import MavlinkError, parse_endpoint
from mpc_landing.links.robot import RobotLinkError, decode

pymavlink = pytest.importorskip("pymavlink")
from pymavlink import mavutil  # noqa: E402
from pymavlink.quaternion import Quaternion  # noqa: E402

S0 = Scenario.load("experiments/s0_calm.toml")
S1 = Scenario.load("experiments/s1_wind.toml")


def _emulator(flavour="px4", address="127.0.0.13", port=14610, peer=14611, video=False,
              scenario=S0, heliport=None, events=None):
    ap = EmulatedAutopilot(scenario, 0, flavour, heliport=heliport)
    em = MavlinkEmulator(ap, address, port, ("127.0.0.1", peer), video=video,
                         on_event=(events.append if events is not None else None))
    return ap, em.start()


def _until(pred, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return False


# --- the emulator, flown by pymavlink and MAVSDK ---------------------------------------------

@pytest.mark.rehearsal
@pytest.mark.parametrize("flavour,autopilot", [("px4", 12), ("ardupilot", 3)])
def test_emulator_speaks_mavlink_to_pymavlink(flavour, autopilot):
    ap, em = _emulator(flavour)
    c = mavutil.mavlink_connection("udpin:127.0.0.1:14611", source_system=255)
    try:
        hb = c.wait_heartbeat(timeout=3)
        assert hb is not None and hb.autopilot == autopilot and hb.type == 2
        assert hb.base_mode & 128 == 0  # disarmed
        # offboard is refused without a setpoint stream
        mode = (1, 6, 0) if flavour == "px4" else (1, 20, 0)
        c.mav.command_long_send(1, 1, 176, 0, *mode, 0, 0, 0, 0)
        ack = c.recv_match(type="COMMAND_ACK", blocking=True, timeout=2)
        assert ack.command == 176 and ack.result == 2  # DENIED
        # a parameter is set and echoed
        name = "MPC_TILTMAX_AIR" if flavour == "px4" else "ANGLE_MAX"
        c.mav.param_set_send(1, 1, name.encode(), 20.0, 9)
        pv = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
        assert pv.param_id == name and pv.param_value == pytest.approx(20.0)
        # an unknown command is unsupported, a take-off before arming denied
        c.mav.command_long_send(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0)
        assert c.recv_match(type="COMMAND_ACK", blocking=True, timeout=2).result == 3
        if flavour == "ardupilot":
            c.mav.command_long_send(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0)  # GUIDED
            assert c.recv_match(type="COMMAND_ACK", blocking=True, timeout=2).result == 0
        c.mav.command_long_send(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 1.0)
        assert c.recv_match(type="COMMAND_ACK", blocking=True, timeout=2).result == 2
        c.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        assert c.recv_match(type="COMMAND_ACK", blocking=True, timeout=2).result == 0
        c.mav.command_long_send(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 1.0)
        assert c.recv_match(type="COMMAND_ACK", blocking=True, timeout=2).result == 0
        states, deadline = set(), time.monotonic() + 6
        while time.monotonic() < deadline and 2 not in states:
            m = c.recv_match(type="EXTENDED_SYS_STATE", blocking=True, timeout=1)
            if m is not None:
                states.add(m.landed_state)
        assert {3, 2} <= states  # TAKEOFF, then IN_AIR
        pos = c.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=1)
        assert pos.z == pytest.approx(-1.0, abs=0.3)  # (NED: 1 m up is z = -1)
        # the IMU each autopilot streams
        imu = c.recv_match(type="HIGHRES_IMU" if flavour == "px4" else "SCALED_IMU",
                           blocking=True, timeout=1)
        assert imu.zacc * (1.0 if flavour == "px4" else 9.80665e-3) == pytest.approx(
            -9.80665, abs=0.01)
        hb = c.recv_match(type="HEARTBEAT", blocking=True, timeout=2)
        assert hb.base_mode & 128
    finally:
        c.close()
        em.stop()


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_the_emulated_imu_carries_the_worlds_accelerometer_in_frd(flavour):
    ap = EmulatedAutopilot(S1, 0, flavour)
    em = MavlinkEmulator(ap, "127.0.0.13", 14610, ("127.0.0.1", 14611), video=False)
    ap.world.lift_off()
    for _ in range(40):  # flying in the wind: the drag reads 0.1-1 m/s^2
        ap.world.send(Command(0.05, -0.05, 0.3, 0.0))
    nav = ap.world.navdata()
    wire = em._encoder.pack(next(m for m in em._telemetry(1)
                                 if m.get_type() in ("HIGHRES_IMU", "SCALED_IMU")))
    (imu,) = mavutil.mavlink.MAVLink(None).parse_buffer(wire)  # pymavlink decodes it
    scale, tol = (1.0, 1e-6) if flavour == "px4" else (9.80665e-3, 0.006)
    assert min(abs(a) for a in nav.accel_body) > 0.05
    assert imu.xacc * scale == pytest.approx(nav.accel_body[0], abs=tol)
    assert -imu.yacc * scale == pytest.approx(nav.accel_body[1], abs=tol)  # FRD: y right


def test_emulator_survives_random_datagrams():
    import numpy as np

    ap, em = _emulator("px4", port=14612, peer=14613)
    rng = np.random.default_rng(0)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for _ in range(300):
            n = int(rng.integers(1, 300))
            data = bytes(rng.integers(0, 256, n, dtype=np.uint8))
            if rng.random() < 0.3:
                data = b"\xfd" + data  # (a MAVLink 2 start byte: the parser's harder path)
            s.sendto(data, ("127.0.0.13", 14612))
        time.sleep(0.3)
        for th in em._threads:
            assert th.is_alive()
        c = mavutil.mavlink_connection("udpin:127.0.0.1:14613", source_system=255)
        try:
            assert c.wait_heartbeat(timeout=3) is not None
        finally:
            c.close()
    finally:
        s.close()
        em.stop()


@pytest.mark.rehearsal
def test_mavsdk_flies_the_emulator_offboard():
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.offboard import Attitude, Offboard

    ap, em = _emulator("px4", port=14614, peer=14615)
    m = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    try:
        assert int(m.add_any_connection("udpin://127.0.0.1:14615")) == 0  # SUCCESS
        system = m.first_autopilot(5.0)
        assert system is not None
        assert system.autopilot_type().name == "PX4"
        action = Action(system)
        action.arm()
        action.set_takeoff_altitude(1.0)
        action.takeoff()
        assert _until(lambda: ap.landed_state == 2, 8.0)  # in the air
        off = Offboard(system)
        cmd = Attitude(roll_deg=0.0, pitch_deg=-6.0, yaw_deg=90.0, thrust_value=0.5)
        off.set_attitude(cmd)
        off.start()
        assert off.is_active()
        for _ in range(40):  # 2 s of setpoints
            off.set_attitude(cmd)
            time.sleep(0.05)
        with em.lock:
            mode, s, applied = ap.mode, ap.world.state, ap.last_command
        assert mode == "offboard"
        # NED pitch -6 deg (nose down) is REP-103 +6 deg; yaw 90 deg NED (east) is 0 ENU
        assert math.degrees(applied.pitch) == pytest.approx(6.0, abs=1e-3)
        assert abs(applied.roll) < 1e-6
        assert 3.0 < math.degrees(s.pitch) < 6.5  # (the plant's tilt follows, gain ~0.83)
        assert math.cos(s.yaw) == pytest.approx(1.0, abs=0.02)
        assert s.velocity_body[0] > 0.2  # flying forward
    finally:
        m.destroy()
        em.stop()


# --- the client, against a fake vehicle written with pymavlink ---------------------------------

class FakeVehicle:
    """A PX4-like vehicle written with pymavlink: heartbeats and fixed telemetry, acks every
    command, echoes parameters, and keeps what it receives."""

    def __init__(self, port: int, attitude=(0.1, 0.2, 0.3), velocity=(1.0, 0.0, -0.5),
                 vfr_hud: bool = False, unanswered_reads: int = 0):
        self.c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1,
                                            source_component=1)
        self.attitude, self.velocity = attitude, velocity
        self.vfr_hud = vfr_hud  # (a stream the client does not read, until it is turned off)
        self.unanswered_reads = unanswered_reads  # PARAM_REQUEST_READs left unanswered first
        self.received: list = []
        self.params = {"MPC_THR_HOVER": 0.42}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self):
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        self._thread.join(2.0)
        self.c.close()

    def _run(self):
        k = 0
        while not self._stop.is_set():
            k += 1
            mav = self.c.mav
            if k % 10 == 1:
                mav.heartbeat_send(2, 12, 1, 0, 3)
                mav.extended_sys_state_send(0, 1)
                mav.sys_status_send(0, 0, 0, 0, 12000, 0, 87, 0, 0, 0, 0, 0, 0)
            mav.attitude_send(k, *self.attitude, 0.0, 0.0, 0.05)
            vn, ve, _ = self.velocity  # (a position consistent with it: time_boot_ms k)
            mav.local_position_ned_send(k, 1.0 + vn * k / 1000, 2.0 + ve * k / 1000, -1.5,
                                        *self.velocity)
            mav.distance_sensor_send(k, 2, 700, 150, 1, 0, 25, 0)
            mav.highres_imu_send(1000 * k, 0.3, 0.2, -9.8, *[0.0] * 10, 7)  # FRD
            if self.vfr_hud:
                mav.vfr_hud_send(0.0, 0.0, 0, 50, 1.5, 0.0)
            while True:
                m = self.c.recv_match(blocking=False)
                if m is None:
                    break
                self.received.append(m)
                kind = m.get_type()
                if kind == "COMMAND_LONG":
                    mav.command_ack_send(m.command, 0)
                    if m.command == 511 and m.param1 == 74 and m.param2 == -1:
                        self.vfr_hud = False
                elif kind == "PARAM_SET":
                    self.params[m.param_id] = m.param_value
                    mav.param_value_send(m.param_id.encode(), m.param_value, 9, 1, 0)
                elif kind == "PARAM_REQUEST_READ" and self.unanswered_reads > 0:
                    self.unanswered_reads -= 1
                elif kind == "PARAM_REQUEST_READ":
                    mav.param_value_send(m.param_id.encode(), self.params.get(m.param_id, 0.0),
                                         9, 1, 0)
            time.sleep(0.02)

    def of(self, kind):
        return [m for m in list(self.received) if m.get_type() == kind]


def test_client_against_a_pymavlink_vehicle():
    client = MavlinkVehicle("udpin:127.0.0.1:14616")
    fake = None
    try:
        # (the fake needs the client's port open first: connect binds it)
        t = threading.Thread(target=lambda: client.connect(5.0), daemon=True)
        t.start()
        time.sleep(0.2)
        fake = FakeVehicle(14616).start()
        t.join(6.0)
        assert client.autopilot == "px4" and client.system == 1
        time.sleep(0.1)  # (a sample after every message kind has arrived once)
        nav = client.navdata()
        # telemetry in MAVLink frames -> REP-103: roll, -pitch, pi/2 - yaw
        assert (nav.roll, nav.pitch) == pytest.approx((0.1, -0.2), abs=1e-6)
        assert nav.yaw == pytest.approx(math.pi / 2 - 0.3, abs=1e-6)
        assert nav.yaw_rate == pytest.approx(-0.05, abs=1e-6)
        assert nav.altitude == pytest.approx(1.5) and nav.vz == pytest.approx(0.5)
        ve, vn = 0.0, 1.0  # NED (1, 0, -0.5) -> ENU (0, 1, 0.5), then into the body
        assert nav.velocity_body == pytest.approx(units.world_to_body(nav.yaw, ve, vn),
                                                  abs=1e-6)
        assert _until(lambda: client.control_state == ControlState.LANDED, 2.0)
        assert nav.battery == pytest.approx(0.87)
        assert nav.accel_body == pytest.approx((0.3, -0.2), abs=1e-6)  # FRD -> FLU
        client.setup(Limits(tilt_max=math.radians(15.0)))
        assert fake.params["MPC_TILTMAX_AIR"] == pytest.approx(15.0)
        assert fake.params["COM_OF_LOSS_T"] == pytest.approx(0.25)
        assert fake.params["NAV_DLL_ACT"] == 3.0  # land on link loss
        assert client.hover_thrust == pytest.approx(0.42)
        cmd = Command(pitch=0.1, roll=-0.05, vz=nav.vz, yaw_rate=0.3)
        for _ in range(4):
            client.send(cmd)
            time.sleep(0.03)
        assert _until(lambda: len(fake.of("SET_ATTITUDE_TARGET")) >= 4, 2.0)
        sp = fake.of("SET_ATTITUDE_TARGET")[-1]
        roll, pitch, yaw = Quaternion(list(sp.q)).euler  # pymavlink's own conversion
        nav = client.navdata()
        assert roll == pytest.approx(-0.05, abs=1e-6)  # FRD roll = REP-103 roll
        assert pitch == pytest.approx(-0.1, abs=1e-6)  # nose down is negative FRD pitch
        assert math.cos(yaw - units.yaw_enu_to_ned(nav.yaw)) == pytest.approx(1.0)
        assert sp.body_yaw_rate == pytest.approx(-0.3, abs=1e-6)  # FRD: clockwise > 0
        assert sp.type_mask == 3  # roll and pitch rates ignored
        # the thrust model at zero speed error: the hover thrust over the tilt's cosine
        # (plus the integral of zero)
        tilt = math.cos(nav.roll) * math.cos(nav.pitch)
        assert sp.thrust == pytest.approx(0.42 / tilt, rel=1e-3)
        # after a few setpoints the client asks for OFFBOARD (PX4 main mode 6)
        assert _until(lambda: any(m.command == 176 and round(m.param2) == 6
                                  for m in fake.of("COMMAND_LONG")), 2.0)
        client.land()
        client.emergency()
        assert _until(lambda: {21, 185} <= {m.command for m in fake.of("COMMAND_LONG")}, 2.0)
    finally:
        if fake is not None:
            fake.stop()
        client.close()


def test_mavsdk_decodes_the_clients_landing_target():
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.mavlink_direct import MavlinkDirect

    m = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.AUTOPILOT))
    client = MavlinkVehicle("udpout:127.0.0.1:14617", source=(2, 191))
    try:
        assert int(m.add_any_connection("udpin://127.0.0.1:14617")) == 0
        # (no autopilot answers here, so the link is opened by hand: the socket and what
        # connect() would have learnt from the vehicle)
        client._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        client._sock.bind(("127.0.0.1", 0))
        client.autopilot, client.system = "px4", 1
        client.telemetry.nav = Navdata(0.0, 0.0, 0.0, 0.0, (0.0, 0.0), 0.0, 1.2)
        got = []
        for _ in range(30):  # heartbeats until MAVSDK sees the companion as a system
            client._heartbeat()
            if m.get_systems():
                break
            time.sleep(0.1)
        systems = m.get_systems()
        assert systems, "MAVSDK did not discover the companion"
        md = MavlinkDirect(systems[0])
        md.subscribe_message("LANDING_TARGET", lambda msg, _: got.append(msg))
        deadline = time.monotonic() + 5.0
        while not got and time.monotonic() < deadline:
            client.landing_target(12.5, (3.0, -1.25), (0.5, 0.25), 0.35)
            time.sleep(0.1)
        assert got, "MAVSDK decoded no LANDING_TARGET"
        f = json.loads(got[0].fields_json)
        # pad at ENU (3, -1.25), its top 0.35 m up: local NED (-1.25, 3, -0.35)
        assert (f["x"], f["y"], f["z"]) == pytest.approx((-1.25, 3.0, -0.35), abs=1e-6)
        assert f["frame"] == 1 and f["position_valid"] == 1 and f["type"] == 2
        assert f["time_usec"] == 12500000
        # with a local position, the pad's height is the vehicle's less its measured height
        # above the pad (PX4 SIH's EKF height stood 0.6 m off the floor): -1.9 + (1.2 - 0.35)
        client.telemetry.position_ned = (-1.0, 2.5, -1.9)
        got.clear()
        deadline = time.monotonic() + 5.0
        while not got and time.monotonic() < deadline:
            client.landing_target(13.0, (3.0, -1.25), (0.5, 0.25), 0.35)
            time.sleep(0.1)
        f = json.loads(got[-1].fields_json)
        assert (f["x"], f["y"], f["z"]) == pytest.approx((-1.25, 3.0, -1.05), abs=1e-6)
    finally:
        m.destroy()
        s = client._sock
        if s is not None:
            s.close()


# --- trials end to end against the emulator (in-process) -----------------------------------

def _trial(mode, flavour, scenario, seed, address, port, peer):
    import numpy as np

    from mpc_landing.heliport.workspace import PAD_HEIGHT
    from mpc_landing.trials.live import TrialSettings, run_trial
    from mpc_landing.world.emulators.base import robot_report
    from mpc_landing.links.robot import RobotLink
    from mpc_landing.vision.camera import AR_DRONE2_BOTTOM
    from mpc_landing.vision.detect import FiducialDetector
    from mpc_landing.links.camera import H264StreamCamera

    pytest.importorskip("av")
    hp = ModelHeliport()
    ap = EmulatedAutopilot(scenario, seed, flavour, heliport=hp)
    events = []
    em = MavlinkEmulator(ap, address, port, ("127.0.0.1", peer), on_event=events.append,
                         seed=seed).start()
    v = MavlinkVehicle(f"udpin:127.0.0.1:{peer}", target_mode=mode == "target")
    v.attach(H264StreamCamera(address, 5600, FiducialDetector(AR_DRONE2_BOTTOM), v.now,
                              scenario.camera_latency).start())
    robot = None
    try:
        v.connect()
        if scenario.robot_odometry_rate > 0:
            robot = RobotLink(address, 5601, v.now).start()
        s = TrialSettings(pad_height=PAD_HEIGHT, command_delay=scenario.command_delay,
                          max_distance=10.0, duration=60.0, mode=mode)
        rng = np.random.default_rng(seed)
        r = run_trial(v, hp, s, prior=lambda: tuple(robot_report(ap.world, rng)),
                install_signals=False, robot=robot)
        time.sleep(0.2)
    finally:
        if robot is not None:
            robot.close()
        v.close()
        em.stop()
    return r, ap, events


def _story(r) -> str:
    """A failed trial's failure, transitions and stops (what a CI log needs to tell why)."""
    lines = [str(r.failure)] + [f"{t:7.2f} {s:10s} {why}" for t, s, why in r.states]
    lines += [f"stop {t:7.2f} {kind}: {detail}" for t, kind, detail in r.stops]
    lat = sorted(r.latencies_s)
    if lat:
        lines.append(f"latency median {lat[len(lat) // 2]:.3f} s, max {lat[-1]:.3f} s, "
                     f"{r.frames} frames")
    return "\n".join(lines)


@pytest.mark.rehearsal
def test_offboard_trial_lands_the_px4_emulator_with_measured_centering():
    r, ap, events = _trial("offboard", "px4", S0, 0, "127.0.0.14", 14620, 14621)
    assert r.success and r.centering == "measured", _story(r)
    td = next(e for e in events if e["event"] == "touchdown")
    assert math.hypot(td["x"], td["y"]) < 0.1
    assert any(e["event"] == "state" and e["mode"] == "offboard" for e in events)
    per = sorted(r.command_periods_s)
    assert 0.025 < per[len(per) // 2] < 0.04  # ~30 Hz setpoints


@pytest.mark.rehearsal
@pytest.mark.parametrize("flavour, address, ports", [
    ("ardupilot", "127.0.0.15", (14622, 14623)),
    # (PX4: the goto is an OFFBOARD position setpoint, which the emulator ignored until PX4
    # 1.17 SITL was seen flying it: every PX4 target rehearsal then failed, 0/20)
    ("px4", "127.0.0.27", (14624, 14625))])
def test_target_trial_lands_the_emulator_on_the_streamed_target(flavour, address, ports):
    r, ap, events = _trial("target", flavour, S0, 1, address, *ports)
    assert r.success and r.centering == "measured", _story(r)
    states = [state for _, state, _ in r.states]
    assert states[:3] == ["takeoff", "open", "approach"], states
    assert states[-3:] == ["touchdown", "center", "done"], states
    assert any(e["event"] == "state" and e["mode"] in ("land", "precland") for e in events)
    assert len(ap.targets) > 50
    errors = sorted(math.hypot(dx, dy) for _, dx, dy, _ in ap.targets)
    assert errors[len(errors) // 2] < 0.15  # median error of the stream against the truth


# --- parsers -------------------------------------------------------------------------------

@settings(max_examples=300)
@given(st.text(max_size=40))
def test_endpoint_parser_takes_any_text(text):
    try:
        kind, host, port = parse_endpoint(text)
    except ValueError as exc:
        assert "endpoint" in str(exc)
    else:
        assert kind in ("udpin", "udpout") and 0 < port < 65536


def test_endpoint_examples():
    assert parse_endpoint("udp:127.0.0.1:14540") == ("udpin", "127.0.0.1", 14540)
    assert parse_endpoint("udpout:10.0.0.2:14550") == ("udpout", "10.0.0.2", 14550)
    for bad in ("tcp:127.0.0.1:5760", "udp:127.0.0.1:0", "udp:127.0.0.1:70000",
                "udp:300.0.0.1:14540", "udp:localhost:14540"):
        with pytest.raises(ValueError):
            parse_endpoint(bad)


@settings(max_examples=1000)
@given(st.one_of(st.binary(max_size=200), st.builds(
    lambda t, dt, vx, vy: json.dumps({"t": t, "sent": t + dt, "velocity": [vx, vy]}).encode(),
    st.floats(allow_nan=True, allow_infinity=True), st.floats(-1, 1e12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(allow_nan=True, allow_infinity=True))))
def test_robot_odometry_decoder_takes_any_bytes(data):
    try:
        t, sent, v = decode(data)
    except RobotLinkError:
        return
    assert sent >= t and all(math.isfinite(x) for x in (t, sent, *v))
    assert sent - t <= 10.0 and max(abs(x) for x in v) <= 10.0  # (the link's bounds)


def test_robot_odometry_decoder_examples():
    assert decode(b'{"t": 1.0, "sent": 1.1, "velocity": [0.5, -0.25]}') == (1.0, 1.1,
                                                                           (0.5, -0.25))
    for bad in (b"[1, 2]", b'{"t": 1.0, "sent": 0.5, "velocity": [0, 0]}',
                b'{"t": 1.0, "sent": 1.0, "velocity": [0]}', b'{"t": NaN, "sent": 1, '
                b'"velocity": [0, 0]}', b"\xff\xfe",
                b'{"t": 1.0, "sent": 1.1, "velocity": [3e35, 0]}',  # (30cb691: taken)
                b'{"t": 1.0, "sent": 1e9, "velocity": [0, 0]}'):
        with pytest.raises(RobotLinkError):
            decode(bad)


# --- the safety stops, mapped to the autopilot ------------------------------------------------

@pytest.fixture(scope="module")
def drill():
    from mpc_landing.trials.drills import run_drill

    cache = {}

    def get(kind):
        if kind not in cache:
            cache[kind] = run_drill(kind, address="127.0.0.16", vehicle="px4")
        return cache[kind]
    return get


@pytest.mark.rehearsal
def test_unplugged_link_the_autopilot_holds_then_lands(drill):
    r = drill("unplug")
    # COM_OF_LOSS_T = 0.25 s without setpoints: hold; COM_DL_LOSS_T = 2 s without the
    # companion's 1 Hz heartbeat: land (the last heartbeat came up to 1 s before the unplug)
    assert r.reaction("HOVERING") < 1.0
    assert 0.9 < r.reaction("LANDING") < 3.0
    assert r.reaction("LANDED") is not None
    assert [k for _, k in r.client_stops][:2] == ["hold", "land"]
    assert "telemetry silent" in r.trial.failure


@pytest.mark.rehearsal
def test_silent_telemetry_the_link_holds_then_lands(drill):
    r = drill("silence")
    assert r.reaction("HOVERING") < 1.0  # the client's hold at 250 ms of silence
    assert 1.5 < r.reaction("LANDING") < 3.0  # and its land at 2 s
    assert [k for _, k in r.client_stops][:2] == ["hold", "land"]


@pytest.mark.rehearsal
def test_ctrl_c_lands_and_a_second_one_terminates(drill):
    r = drill("interrupt")
    assert r.reaction("LANDING") < 0.5
    assert r.reaction("EMERGENCY") is not None and r.reaction("EMERGENCY") < 1.5
    assert [k for _, k, _ in r.trial.stops] == ["land", "emergency"]


@pytest.mark.rehearsal
@pytest.mark.parametrize("kind,word,within", [("geofence", "geofence", 0.5),
                                               ("battery", "battery", 0.7)])
def test_geofence_and_battery_land(drill, kind, word, within):
    r = drill(kind)
    assert r.reaction("LANDING") < within  # (SYS_STATUS, the battery, comes at 5 Hz)
    assert word in r.trial.stops[0][2]


@pytest.mark.rehearsal
def test_sequencer_abort_holds_reports_then_lands(drill):
    r = drill("abort")
    assert [k for _, k, _ in r.trial.stops] == ["hover", "land"]
    states = [s for _, s in r.transitions]
    i = states.index("HOVERING", states.index("FLYING"))
    assert states[i:i + 2] == ["HOVERING", "LANDING"]


@pytest.mark.rehearsal
def test_a_land_mode_that_climbs_is_held_and_landed_afresh(drill):
    """The emulator's land mode climbs (PX4 1.17 SIH's, asked for at a touchdown, climbed to
    12 m): asked for at the flight's end, it is held, then landed afresh, and the trial does
    not call the landing a success."""
    r = drill("climb")
    assert [k for _, k, _ in r.trial.stops] == ["hover", "land"], r.trial.stops
    assert "climbing in its land mode" in r.trial.stops[0][2]
    after = [s for t, s in r.transitions if t >= r.injected]
    assert after == ["LANDING", "HOVERING", "LANDING", "LANDED"], after
    assert r.rise < 1.5  # (land_rise 0.5 m, then the hold's overshoot; PX4 SIH rose 12 m)
    assert not r.trial.success and "climbed" in r.trial.failure


@pytest.mark.rehearsal
def test_identify_takes_off_again_after_a_take_off_that_disarms(capsys):
    """PX4 1.17 SIH once hopped at its take-off and disarmed ("Disarmed by landing") on a
    loaded CI machine: the identification's climb takes off again, a bounded number of times,
    and says so; one that disarms every time ends in one clear error."""
    from mpc_landing.trials.identify import IdentifyError, climb_to

    ap, em = _emulator(address="127.0.0.28", port=14640, peer=14641)
    v = MavlinkVehicle("udpin:127.0.0.1:14641")
    try:
        v.connect(5.0)
        ap.params["COM_DISARM_LAND"] = 0.3  # (PX4's default 2 s: a shorter test)
        ap.takeoff_hops = 2
        with pytest.raises(IdentifyError, match="disarmed on the ground in each of its 1 "):
            climb_to(v, 1.0, time.monotonic() + 30.0, attempts=1)
        assert ap.takeoff_hops == 1 and not ap.airborne
        ap.arming_refusals = 1  # (a first refusal is the caller's to see)
        with pytest.raises(MavlinkError, match="refused arming"):
            climb_to(v, 1.0, time.monotonic() + 30.0)

        def refuse_after_the_hop():  # (a retry's refusals are asked again, each second)
            if _until(lambda: ap.takeoff_hops == 0 and not ap.armed, 20.0):
                ap.arming_refusals = 2
        watcher = threading.Thread(target=refuse_after_the_hop, daemon=True)
        watcher.start()
        assert climb_to(v, 1.0, time.monotonic() + 30.0) == 2
        watcher.join(1.0)
        assert ap.arming_refusals == 0
        assert v.navdata().altitude >= 0.9 and v.armed and ap.takeoff_hops == 0
        err = capsys.readouterr().err
        assert "during take-off 1 of 1" in err and "during take-off 1 of 3" in err
    finally:
        v.close()
        em.stop()


@pytest.mark.simavr
@pytest.mark.rehearsal
def test_fly_command_lands_the_px4_emulator_on_the_simulated_mcu(tmp_path, capsys):
    """`mpc-landing fly --mavlink ... --camera tcp:...` itself, against the MAVLink emulator
    (in this process) and the firmware on the simulated MCU's pty; its log replays."""
    from mpc_landing.cli import main
    from mpc_landing.trials.flightlog import replay
    from mpc_landing.heliport.client import HeliportClient
    from mpc_landing.heliport.firmware import SimulatedHeliport
    from mpc_landing.heliport.protocol import Status
    from mpc_landing.world.emulators.base import EventHeliport

    pytest.importorskip("av")
    with SimulatedHeliport(speed=1.0) as sim:
        with HeliportClient(sim.port, timeout=3.0) as hc:
            hc.wait_for(Status.CLOSED, 20.0)  # the power-up sequence
        events = []

        def on_event(e):
            events.append(e)
            if e.get("event") == "jam":
                sim.jam(int(e["flap"]), 1800.0)

        ap = EmulatedAutopilot(S0, 4, "px4", heliport=EventHeliport(on_event))
        pr = ap.world.prior
        with MavlinkEmulator(ap, "127.0.0.14", 14630, ("127.0.0.1", 14631), on_event=on_event,
                             seed=4):
            code = main(["fly", "--mavlink", "udpin:127.0.0.1:14631", "--camera",
                         "tcp:127.0.0.14:5600", "--heliport", sim.port, "--log",
                         str(tmp_path), "--prior", ",".join(f"{v:.3f}" for v in
                                                            (*pr.rel, *pr.velocity)),
                         "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["success"] and out["centering"] == "measured", out
    assert out["stops"] == []
    assert any(e.get("event") == "touchdown" and e["centred"] for e in events)
    r = replay(out["log"])
    assert r.identical == r.steps and r.events_identical


def test_capture_camera_turns_a_video_file_into_fixes(tmp_path):
    """The camera OpenCV opens (here a file; a device or a URL the same way): the pad is
    found in its frames, at the pixel the camera model projects the pad's centre to."""
    cv2 = pytest.importorskip("cv2")
    import numpy as np

    from mpc_landing.world.camera import render_view
    from mpc_landing.vision.camera import AR_DRONE2_BOTTOM, Pose
    from mpc_landing.vision.detect import FiducialDetector
    from mpc_landing.vision.render import Lighting
    from mpc_landing.links.camera import CaptureCamera

    path = tmp_path / "pad.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15.0, (640, 360))
    rng = np.random.default_rng(0)
    drone = Pose(0.2, -0.1, 1.35, 0.0, 0.0, 0.3)
    for _ in range(10):
        w.write(render_view(drone, (0.0, 0.0), 0.0, 0.35, Lighting(), 2.0, rng))
    w.release()
    t0 = time.monotonic()
    cam = CaptureCamera(str(path), FiducialDetector(AR_DRONE2_BOTTOM),
                        lambda: time.monotonic() - t0).start()
    try:
        assert _until(lambda: cam.video.frames_decoded == 10, 5.0)
        fixes = cam.video.fixes(time.monotonic() - t0)
    finally:
        cam.close()
    assert len(fixes) >= 8
    u, v = AR_DRONE2_BOTTOM.ground_point_to_pixel(0.0, 0.0, drone, plane_z=0.35)
    assert np.hypot(fixes[0].center_px[0] - u, fixes[0].center_px[1] - v) < 3.0


def test_connect_without_a_vehicle_names_what_is_missing():
    t0 = time.monotonic()
    with pytest.raises(MavlinkError, match="no PX4 or ArduPilot heartbeat"):
        MavlinkVehicle("udpin:127.0.0.1:14632").connect(0.5)
    assert time.monotonic() - t0 < 1.5  # (its threads joined at once, not after a timeout)


def test_robot_odometry_link_end_to_end():
    """The emulated robot's odometry server and the live RobotLink over loopback: the
    velocities arrive, stamped on the client's clock at arrival minus the message's age."""
    import numpy as np

    from mpc_landing.world.odometry import SimRobotOdometry
    from mpc_landing.world.emulators.base import RobotOdometryServer
    from mpc_landing.links.robot import RobotLink

    sc = Scenario.load("experiments/target_moving.toml")
    odo = SimRobotOdometry(sc.robot_profile(), 10.0, 0.1, 0.0, np.random.default_rng(0))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.16", 5601))
    sock.setblocking(False)
    server = RobotOdometryServer(sock, odo)
    t0 = time.monotonic()
    link = RobotLink("127.0.0.16", 5601, lambda: time.monotonic() - t0).start()
    got = []
    try:
        deadline = time.monotonic() + 5.0
        while len(got) < 10 and time.monotonic() < deadline:
            server.poll(time.monotonic() - t0)  # (the world's clock: the same zero here)
            got += link.messages(time.monotonic() - t0)
            time.sleep(0.02)
    finally:
        link.close()
        sock.close()
    assert len(got) >= 10 and link.bad == 0
    for m in got:
        assert m.velocity == pytest.approx((0.5, 0.0), abs=1e-9)  # straight at 0.5 m/s
    ts = [m.t for m in got]
    assert all(b > a for a, b in zip(ts, ts[1:]))
    assert np.median(np.diff(ts)) == pytest.approx(0.1, abs=0.03)  # 10 Hz


def test_the_emulated_autopilot_keeps_a_moving_targets_velocity():
    """Targets 33 ms apart moving at 0.5 m/s give that velocity, and a second target in the
    same world step (the same arrival time) does not reset it."""
    from mpc_landing.world.emulators.autopilot import Target

    tg = None
    for k in range(120):  # (4 s: the 0.5 s smoothing has converged)
        t = 0.033 * k
        tg = Target(t, 0.5 * t, 0.0, tg)
        if k % 3 == 0:
            tg = Target(t, 0.5 * t, 0.0, tg)  # (two arrived within one step)
    assert tg.vx == pytest.approx(0.5, abs=0.01) and tg.vy == pytest.approx(0.0, abs=1e-9)


def _wire(kind: str, *values):
    """A telemetry message of system 1 as the client's receiver gets it (pymavlink both ways)."""
    enc = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    (msg,) = mavutil.mavlink.MAVLink(None).parse_buffer(
        getattr(enc, f"{kind}_encode")(*values).pack(enc))
    return msg


@settings(max_examples=100, deadline=None)
@given(st.lists(st.one_of(st.floats(-1.0, 1.0, width=32),  # (plausible when finite: the
                          st.sampled_from([math.nan, math.inf, -math.inf])),  # bounds' own
                min_size=6, max_size=6))  # test is tests/test_mavlink_hostile.py)
def test_non_finite_telemetry_is_dropped_and_navdata_stays_finite(v):
    client = MavlinkVehicle("udpin:127.0.0.1:14617")
    try:
        client.system = 1
        client._take(_wire("local_position_ned", 1, 0.0, 0.0, -1.0, 0.1, 0.2, 0.0), 0.0, None)
        client._take(_wire("highres_imu", 1, 0.1, 0.2, -9.8, *[0.0] * 10, 7), 0.0, None)
        client._take(_wire("attitude", 1, 0.1, 0.0, 0.3, 0.0, 0.0, 0.0), 0.0, None)
        good = client.navdata()
        client._take(_wire("local_position_ned", 2, *v), 0.1, None)
        client._take(_wire("highres_imu", 2, v[0], v[1], -9.8, *[0.0] * 10, 7), 0.1, None)
        client._take(_wire("attitude", 2, v[2], v[3], v[4], 0.0, 0.0, v[5]), 0.1, None)
        nav = client.navdata()
        values = (nav.pitch, nav.roll, nav.yaw, *nav.velocity_body, nav.vz, nav.altitude,
                  nav.yaw_rate, *nav.accel_body)
        assert all(math.isfinite(x) for x in values)
        finite = all(math.isfinite(x) for x in v)
        assert (client.telemetry.bad == 0) == finite
        if not all(math.isfinite(x) for x in (v[2], v[3], v[4], v[5])):
            assert nav == good  # the attitude was dropped: no new sample
    finally:
        client.close()


def test_vertical_speed_thrust_follows_its_closed_form():
    from mpc_landing.links.mavlink.thrust import K_I, K_VZ, VerticalSpeedThrust
    G = 9.80665  # m/s^2, standard gravity (the closed form's own constant)

    th = VerticalSpeedThrust(hover=0.4)
    # first setpoint: no integral yet, T = T_hover (1 + K_VZ err / g) / cos
    assert th.thrust(0.0, 0.5, 0.1, 0.9) == pytest.approx(0.4 * (1 + K_VZ * 0.4 / G) / 0.9)
    # 0.1 s later the integral holds K_I err dt
    i = K_I * 0.4 * 0.1
    assert th.thrust(0.1, 0.5, 0.1, 0.9) == pytest.approx(0.4 * (1 + (K_VZ * 0.4 + i) / G) / 0.9)
    # a gap integrates as 0.2 s at most; the tilt's cosine is floored at 0.5; T within range
    i += K_I * 0.4 * 0.2
    assert th.thrust(5.0, 0.5, 0.1, 0.1) == pytest.approx(0.4 * (1 + (K_VZ * 0.4 + i) / G) / 0.5)
    assert th.thrust(5.1, 10.0, -10.0, 1.0) == 0.95
    assert VerticalSpeedThrust(0.4).thrust(0.0, -10.0, 10.0, 1.0) == 0.05


def test_the_stream_pruner_asks_three_times_two_seconds_apart_and_never_for_answers():
    from mpc_landing.protocols.mavlink import StreamPruner, mavlink_module

    now = [0.0]
    pruner = StreamPruner(clock=lambda: now[0])
    mav = mavlink_module().MAVLink(None, srcSystem=1, srcComponent=1)
    hud = mav.vfr_hud_encode(0.0, 0.0, 0, 50, 1.5, 0.0)
    answers = (mav.heartbeat_encode(2, 12, 1, 0, 3), mav.command_ack_encode(511, 0),
               mav.param_value_encode(b"X", 1.0, 9, 1, 0), mav.statustext_encode(6, b"hi"))
    asked = []
    for _ in range(100):  # 10 s of a 10 Hz stream
        asked.append(pruner.unread(hud))
        assert all(pruner.unread(m) is None for m in answers)
        now[0] += 0.1
    assert [i for i, a in enumerate(asked) if a is not None] == [0, 20, 40]
    assert {a for a in asked if a is not None} == {74}
    # two streams at once: their asks 0.1 s apart at least (21 at once froze PX4 SITL's link)
    pruner = StreamPruner(clock=lambda: now[0])
    gps = mav.gps_raw_int_encode(0, 3, 0, 0, 0, 0, 0, 0, 0, 10)
    first = [(pruner.unread(hud), pruner.unread(gps)) for _ in range(1)]
    now[0] += 0.05
    second = (pruner.unread(gps),)
    now[0] += 0.06
    third = (pruner.unread(gps),)
    assert first == [(74, None)] and second == (None,) and third == (24,)
