"""The MAVLink link and emulator against hostile and third-party input (issue 30): junk
datagrams, spoofed telemetry, non-finite commands and parameters, a bad hover thrust; each
test here failed on 30cb691.  The peers are pymavlink (a vehicle and a ground station) and
MAVSDK; loopback only, every loop bounded in count and time."""

import math
import socket
import threading
import time

import pytest
from hypothesis import HealthCheck, given, settings

from mpc_landing.links.mavlink.client import MavlinkVehicle
from mpc_landing.messages import Command, Limits
from mpc_landing.protocols.mavlink import MavlinkError, mavlink_module

pytest.importorskip("pymavlink")
from pymavlink import mavutil  # noqa: E402

from strategies import mavlink_junk  # noqa: E402
from test_mavlink import FakeVehicle, _emulator, _until  # noqa: E402

JUNK_200 = bytes([0xFD, 200, 0, 0, 7, 1, 1, 30, 0, 0]) + bytes(20)  # a v2 header: 200 bytes


def _connected(port, **fake_kw):
    client = MavlinkVehicle(f"udpin:127.0.0.1:{port}")
    t = threading.Thread(target=lambda: client.connect(5.0), daemon=True)
    t.start()
    time.sleep(0.2)
    fake = FakeVehicle(port, **fake_kw).start()
    t.join(6.0)
    if client.autopilot != "px4":  # (no thread left behind for the next tests)
        _close(client, fake)
        pytest.fail("the client did not connect")
    return client, fake


def _close(client, fake):
    fake.stop()
    client.close()


def _vehicle_address(fake):
    return fake.c.port.getsockname()


# --- the client ------------------------------------------------------------------------------

def test_one_junk_datagram_costs_no_telemetry_after_it():
    # 30cb691: a v2 header announcing 200 bytes dropped the next ~8 ATTITUDE messages
    mav = mavlink_module().MAVLink(None, srcSystem=1, srcComponent=1)
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # (pymavlink's frames, by hand)
    vehicle.bind(("127.0.0.1", 0))
    client = MavlinkVehicle("udpin:127.0.0.1:14680")
    where = ("127.0.0.1", 14680)

    def frames(k):
        return [mav.heartbeat_encode(2, 12, 1, 0, 3).pack(mav),
                mav.attitude_encode(k, 0.01, 0.02, 0.03, 0.0, 0.0, 0.0).pack(mav),
                mav.local_position_ned_encode(k, 1.0, 2.0, -1.5, 0.0, 0.0, 0.0).pack(mav)]

    done = threading.Event()

    def serve():  # until the client has connected
        k = 0
        while not done.is_set() and k < 500:
            k += 1
            for f in frames(k):
                vehicle.sendto(f, where)
            time.sleep(0.02)

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    try:
        client.connect(5.0)
        done.set()
        th.join(2.0)
        taken = 0
        for k in range(1000, 1010):
            n = len(client.telemetry.times)
            vehicle.sendto(JUNK_200, where)
            vehicle.sendto(mav.attitude_encode(k, 0.01, 0.02, 0.03, 0.0, 0.0, 0.0).pack(mav),
                           where)
            taken += _until(lambda: len(client.telemetry.times) == n + 1, 0.3)
        assert taken == 10  # every ATTITUDE after a junk datagram
    finally:
        done.set()
        client.close()
        vehicle.close()


def test_a_stream_the_client_does_not_read_is_turned_off_and_nothing_it_reads():
    # PX4 SITL at speed-up 5 sent ~2000 messages/s a link; parsing the unread ones starved
    # the lander's loop (its steps came 0.1-0.4 s late)
    client, fake = _connected(14687, vfr_hud=True)
    try:
        def off():
            return [(m.param1, m.param2) for m in fake.of("COMMAND_LONG") if m.command == 511
                    and m.param2 == -1]
        assert _until(lambda: (74.0, -1.0) in off(), 3.0)
        assert _until(lambda: not fake.vfr_hud, 1.0)  # (the fake obeyed)
        time.sleep(0.3)
        # what the client reads stays on: ATTITUDE, LOCAL_POSITION_NED, DISTANCE_SENSOR,
        # EXTENDED_SYS_STATE, SYS_STATUS, HIGHRES_IMU, HEARTBEAT
        assert not {30, 32, 132, 245, 1, 105, 0} & {int(mid) for mid, _ in off()}
        assert client.navdata().altitude == pytest.approx(1.5)
    finally:
        _close(client, fake)


def test_a_parameter_read_left_unanswered_is_asked_again():
    # PX4 SITL starting up under load left single PARAM_REQUEST_READs unanswered: the set-up
    # then failed with "the autopilot has no parameter MPC_TILTMAX_AIR"
    client, fake = _connected(14688, unanswered_reads=2)
    try:
        assert client.get_param("MPC_THR_HOVER", timeout=0.5) == pytest.approx(0.42)
        assert len(fake.of("PARAM_REQUEST_READ")) == 3
        fake.unanswered_reads = 3
        with pytest.raises(MavlinkError, match="no parameter MPC_THR_HOVER"):
            client.get_param("MPC_THR_HOVER", timeout=0.3)
    finally:
        _close(client, fake)


def test_telemetry_from_another_host_is_not_taken_and_its_heartbeat_is_logged():
    # 30cb691: a spoofed altitude of 42 m from another address with the vehicle's id was taken
    client, fake = _connected(14681)
    spoof = mavutil.mavlink_connection("udpout:127.0.0.1:14681", source_system=1,
                                       source_component=1)
    try:
        assert _until(lambda: abs(client.navdata().altitude - 1.5) < 0.01, 2.0)
        for k in range(30):
            spoof.mav.heartbeat_send(2, 12, 1, 0, 3)
            spoof.mav.local_position_ned_send(k, 0.0, 0.0, -42.0, 0.0, 0.0, 0.0)
            spoof.mav.distance_sensor_send(k, 2, 5000, 4200, 1, 0, 25, 0)
            spoof.mav.attitude_send(k, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            time.sleep(0.01)
            assert abs(client.navdata().altitude - 1.5) < 0.01  # the fake's 1.5 m
        assert client.foreign and client.rejected["datagram: from another host"] >= 30
    finally:
        spoof.close()
        _close(client, fake)


@pytest.mark.parametrize("bad", [Command(math.nan, 0, 0, 0), Command(0, math.inf, 0, 0),
                                 Command(0, 0, -math.inf, 0), Command(0, 0, 0, math.nan)])
def test_a_non_finite_command_is_never_a_saturated_setpoint(bad):
    # 30cb691: NaN or inf went out as 12 deg of tilt, thrust 0.57, the largest yaw rate
    client, fake = _connected(14682)
    try:
        client.setup(Limits())
        n = len(fake.of("SET_ATTITUDE_TARGET"))
        client.send(bad)
        time.sleep(0.15)
        assert len(fake.of("SET_ATTITUDE_TARGET")) == n  # nothing went out for it
        assert client.rejected["command: not finite"] == 1
        assert _until(lambda: any(m.command == 176 for m in fake.of("COMMAND_LONG")), 1.0)
    finally:
        _close(client, fake)


@pytest.mark.parametrize("hover", [math.nan, 7.0, 0.0, -0.3, 0.95])
def test_a_bad_hover_thrust_refuses_the_set_up(hover):
    # 30cb691: NaN or 7.0 gave a thrust of 0.95 to hold height, 0 gave 0.05
    client, fake = _connected(14683)
    try:
        fake.params["MPC_THR_HOVER"] = hover
        with pytest.raises(MavlinkError, match="MPC_THR_HOVER"):
            client.setup(Limits())
    finally:
        _close(client, fake)


def _attitude_frames(mav, n, t0=0):
    return [mav.attitude_encode(t0 + k, 0.01, 0.02, 0.03, 0.0, 0.0, 0.0).pack(mav)
            for k in range(n)]


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mavlink_junk)
def test_fuzz_the_clients_receive_path(data):
    """1000 hostile datagrams, each followed by a valid ATTITUDE: the junk is all that is lost,
    no thread ends, and every navdata sample stays within the gates."""
    client = MavlinkVehicle("udpin:127.0.0.1:14684")
    client.system, client.autopilot, client.vehicle = 1, "px4", ("127.0.0.1", 9)
    mav = mavlink_module().MAVLink(None, srcSystem=1, srcComponent=1)
    client.take_datagram(data, ("127.0.0.1", 9), 0.0)
    n = len(client.telemetry.times)
    (frame,) = _attitude_frames(mav, 1)
    client.take_datagram(frame, ("127.0.0.1", 9), 1.0)
    assert len(client.telemetry.times) == n + 1 and client.telemetry.t == 1.0
    nav = client.telemetry.nav
    assert nav is None or all(math.isfinite(v) for v in (nav.pitch, nav.roll, nav.yaw,
                                                         nav.vz, nav.altitude, nav.yaw_rate))


# --- the emulator -----------------------------------------------------------------------------

def _gcs(port):
    c = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    assert c.wait_heartbeat(timeout=5) is not None
    return c


def _ack(c, command, timeout=2.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = c.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        if m is not None and m.command == command:
            return m
    return None


@pytest.mark.parametrize("command, params", [
    (21, [math.nan] * 7),  # MAV_CMD_NAV_LAND as MAVSDK's action.land() sends it
    (176, [1.0, 4.0, math.nan, math.nan, math.nan, math.nan, math.nan]),  # DO_SET_MODE
    (115, [math.nan, math.nan, math.nan, math.nan, 0, 0, 0]),  # CONDITION_YAW
    (400, [0.0, math.inf, math.nan, 0, 0, 0, 0]),  # disarm, in the air or not
])
def test_nan_parameters_are_acked_and_the_emulator_lives(command, params):
    # 30cb691: round(nan) killed the emulator's receive thread; it answered nothing more
    ap, em = _emulator("ardupilot", address="127.0.0.18", port=14690, peer=14691)
    c = _gcs(14691)
    try:
        c.mav.command_long_send(1, 1, command, 0, *params)
        assert _ack(c, command) is not None
        c.mav.command_long_send(1, 1, 400, 0, 1.0, 0, 0, 0, 0, 0, 0)  # arm: still answered
        assert _ack(c, 400) is not None and em.failure is None
    finally:
        c.close()
        em.stop()


def test_a_hover_thrust_of_zero_is_refused_and_the_world_lives():
    # 30cb691: PARAM_SET MPC_THR_HOVER=0 in OFFBOARD killed the world thread
    ap, em = _emulator("px4", address="127.0.0.19", port=14692, peer=14693)
    c = _gcs(14693)
    try:
        for value in (0.0, math.nan, 7.0):
            c.mav.param_set_send(1, 1, b"MPC_THR_HOVER", value, 9)
            m = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=2.0)
            assert m is not None and 0.1 <= m.param_value <= 0.9  # the value it kept
        n = 0
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            n += c.recv_match(type="ATTITUDE", blocking=True, timeout=0.2) is not None
        assert n > 10 and em.failure is None  # telemetry goes on
    finally:
        c.close()
        em.stop()


def test_one_junk_datagram_costs_the_emulator_no_command():
    # 30cb691: one junk datagram dropped the next 5 valid commands
    ap, em = _emulator("px4", address="127.0.0.20", port=14694, peer=14695)
    c = _gcs(14695)
    try:
        for _ in range(5):
            c.port.sendto(JUNK_200, ("127.0.0.20", 14694))
            c.mav.command_long_send(1, 1, 520, 0, 1, 0, 0, 0, 0, 0, 0)  # AUTOPILOT_VERSION
            assert _ack(c, 520, 1.0) is not None
    finally:
        c.close()
        em.stop()


def test_autopilot_version_advertises_what_the_emulator_does():
    # 30cb691: 16 (PARAM_ENCODE_BYTEWISE, called SET_ATTITUDE_TARGET) and not 64; 128
    # (SET_POSITION_TARGET_LOCAL_NED) while it ignored those (it flies them now)
    common = mavlink_module()
    ap, em = _emulator("px4", address="127.0.0.21", port=14696, peer=14697)
    c = _gcs(14697)
    try:
        c.mav.command_long_send(1, 1, 520, 0, 1, 0, 0, 0, 0, 0, 0)
        m = c.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=2.0)
        assert m is not None
        caps = m.capabilities
        assert caps & common.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        assert caps & common.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert caps & common.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        assert not caps & common.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    finally:
        c.close()
        em.stop()


@pytest.mark.rehearsal
def test_mavsdk_flies_the_emulator_velocity_and_attitude_offboard_then_lands():
    # 30cb691: MAVSDK's velocity offboard fell into the setpoints-lost hold after 1 s, and its
    # action.land() (NaN parameters) left the emulator answering nothing, hovering forever
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.offboard import Attitude, Offboard, VelocityNedYaw
    from mavsdk.plugins.telemetry import LandedState, Telemetry

    ap, em = _emulator("px4", address="127.0.0.22", port=14698, peer=14699)
    m = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    try:
        assert int(m.add_any_connection("udpin://127.0.0.1:14699")) == 0
        system = m.first_autopilot(5.0)
        assert system is not None
        action, off, tel = Action(system), Offboard(system), Telemetry(system)
        action.arm()
        action.set_takeoff_altitude(1.5)
        action.takeoff()
        assert _until(lambda: ap.landed_state == 2, 8.0)  # in the air
        time.sleep(1.0)
        v = VelocityNedYaw(north_m_s=0.6, east_m_s=0.0, down_m_s=0.0, yaw_deg=0.0)
        off.set_velocity_ned(v)
        off.start()
        for _ in range(50):  # 2.5 s of velocity setpoints: north at 0.6 m/s
            off.set_velocity_ned(v)
            time.sleep(0.05)
        with em.lock:
            mode, s = ap.mode, ap.world.state
        assert mode == "offboard"  # (not the setpoints-lost hold)
        ve, vn = s.velocity_body[0] * math.cos(s.yaw), s.velocity_body[0] * math.sin(s.yaw)
        assert vn > 0.3 and abs(ve) < 0.2, (ve, vn)
        a = Attitude(roll_deg=4.0, pitch_deg=0.0, yaw_deg=0.0, thrust_value=0.5)
        for _ in range(30):  # then attitude setpoints: 4 deg of roll (right, FRD)
            off.set_attitude(a)
            time.sleep(0.05)
        with em.lock:
            applied = ap.last_command
        assert math.degrees(applied.roll) == pytest.approx(4.0, abs=1e-3)
        off.stop()
        action.land()  # (MAVSDK: NaN in the unused parameters)
        landed = False
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and not landed:
            landed = tel.landed_state() == LandedState.ON_GROUND
            time.sleep(0.1)
        assert landed and em.failure is None
    finally:
        m.destroy()
        em.stop()


def test_without_the_accelerometer_the_imu_stream_is_turned_off():
    client = MavlinkVehicle("udpin:127.0.0.1:14689", accelerometer=False)
    t = threading.Thread(target=lambda: client.connect(5.0), daemon=True)
    t.start()
    time.sleep(0.2)
    fake = FakeVehicle(14689).start()
    t.join(6.0)
    try:
        assert _until(lambda: any(m.command == 511 and m.param1 == 105 and m.param2 == -1
                                  for m in fake.of("COMMAND_LONG")), 3.0)
        assert not any(m.command == 511 and m.param1 == 105 and m.param2 > 0
                       for m in fake.of("COMMAND_LONG"))  # (never asked for)
        assert client.navdata().accel_body is None
    finally:
        _close(client, fake)
