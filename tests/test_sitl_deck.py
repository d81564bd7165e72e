"""ArduPilot SITL's moving deck (``SIM_SHIP_*``) and the SITL world's rendered camera, without a
SITL: the deck link reads the ship simulator's own MAVLink (encoded here by pymavlink, as
ArduPilot's ``SIM_Ship.cpp`` sends it: system 17, ``GLOBAL_POSITION_INT`` and ``ATTITUDE``)
over its TCP stream, and the scenario's robot becomes the ship's parameters."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest

pytest.importorskip("pymavlink")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from mpc_landing.trials.rehearsal import RehearsalError  # noqa: E402
from mpc_landing.trials.sitl import deck_params, sitl_params  # noqa: E402
from mpc_landing.world.scenario import Scenario  # noqa: E402
from mpc_landing.world.sitl import SitlError  # noqa: E402
from mpc_landing.world.sitl_world import SitlDeck  # noqa: E402

LAT0, LON0 = -35.363262, 149.165237  # ArduPilot SITL's home (CMAC)
DECK = Scenario.load("experiments/sitl_deck.toml")
M_PER_DEG = 6378137.0 * math.pi / 180.0
SHIP = mavlink2.MAVLink(None, 17, 34)  # (SIM_SHIP_SYSID, MAV_COMP_ID_USER10)
VEHICLE = mavlink2.MAVLink(None, 1, 1)


@pytest.fixture
def free_port():
    """A loopback TCP port free now (the real deck's 5762 may be in use by a SITL test)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _origin(lat, lon):
    return ((lon - LON0) * M_PER_DEG * math.cos(math.radians(LAT0)), (lat - LAT0) * M_PER_DEG)


def _frames(t_ms=141_000, north=10.0, east=5.0, vn=-0.40, ve=0.29, hdg=143.38, rate=0.02,
            mav=SHIP) -> bytes:
    lat = LAT0 + north / M_PER_DEG
    lon = LON0 + east / (M_PER_DEG * math.cos(math.radians(LAT0)))
    pos = mav.global_position_int_encode(t_ms, round(lat * 1e7), round(lon * 1e7), 584000, 0,
                                         round(vn * 100), round(ve * 100), 0, round(hdg * 100))
    att = mav.attitude_encode(t_ms, 0.0, 0.0, math.radians(hdg), 0.0, 0.0, rate)
    return pos.pack(mav) + att.pack(mav)


def test_the_deck_is_the_ships_report_moved_on_by_its_velocity(free_port):
    deck = SitlDeck(_origin, port=free_port)
    try:
        assert deck.state(141.0) is None  # (no report yet)
        deck.take(_frames())
        s = deck.state(141.1)
        # the ship's north/east (cm/s) and its clockwise heading, in REP-103 ENU
        assert s.velocity == pytest.approx((0.29, -0.40))
        assert s.position == pytest.approx((5.0 + 0.029, 10.0 - 0.040), abs=0.01)  # (1e-7 deg)
        assert s.yaw == pytest.approx(math.pi / 2 - math.radians(143.38) - 0.02 * 0.1,
                                      abs=1e-6)
        assert s.yaw_rate == pytest.approx(-0.02)
        assert deck.reports == 1 and deck.error is None
        deck.state(143.5)  # (2.5 s without a report)
        assert "no deck report" in deck.error
    finally:
        deck.close()


def test_the_vehicles_own_messages_are_not_the_deck(free_port):
    deck = SitlDeck(_origin, port=free_port)
    deck.take(_frames(mav=VEHICLE))
    assert deck.reports == 0 and deck.state(141.0) is None
    deck.close()


def test_the_ship_connects_over_tcp_and_its_frames_may_split(free_port):
    """As ``SIM_Ship.cpp`` does: a TCP client to the deck link, a frame split across sends,
    then the ship's reconnection (the autopilot restarted)."""
    deck = SitlDeck(_origin, port=free_port).start()
    try:
        for t_ms in (141_000, 141_200):
            data = _frames(t_ms) + _frames(t_ms + 100)
            with socket.create_connection(("127.0.0.1", free_port), timeout=2.0) as ship:
                for i in range(0, len(data), 17):
                    ship.sendall(data[i:i + 17])
                    time.sleep(0.002)
                deadline = time.monotonic() + 3.0
                while deck.reports < (2 if t_ms == 141_000 else 4) and \
                        time.monotonic() < deadline:
                    time.sleep(0.01)
        assert deck.reports == 4 and deck.error is None
        assert deck.state(141.3).t == 141.3
    finally:
        deck.close()


def test_one_deck_link_at_a_time(free_port):
    deck = SitlDeck(_origin, port=free_port)
    try:
        with pytest.raises(SitlError, match="one deck trial runs at a time"):
            SitlDeck(_origin, port=free_port)
    finally:
        deck.close()


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(junk=st.binary(max_size=400), cut=st.integers(0, 600))
def test_junk_on_the_deck_stream_never_raises(junk, cut, free_port):
    """Any bytes, and then enough good frames to outlast a junk header's announced length
    (at most 280 bytes): the deck reads on."""
    deck = SitlDeck(_origin, port=free_port)
    try:
        data = junk + _frames() * 8
        deck.take(data[:cut])
        deck.take(data[cut:])
        assert deck.reports >= 1
        s = deck.state(141.0)
        assert all(map(math.isfinite, (*s.position, *s.velocity, s.yaw, s.yaw_rate)))
    finally:
        deck.close()


def test_the_scenarios_robot_becomes_the_ships_parameters():
    p = deck_params(DECK)
    # a circle of 2 v / |omega| across, clockwise; the pad where the scenario puts it
    assert p["SIM_SHIP_PSIZE"] == pytest.approx(2 * 0.5 / 0.02)
    assert p["SIM_SHIP_SPEED"] == 0.5 and p["SIM_SHIP_ENABLE"] == 1
    assert (p["SIM_SHIP_OFS_X"], p["SIM_SHIP_OFS_Y"]) == (-0.6, 1.0)  # (north, east of start)
    assert sitl_params("ardupilot-sitl", DECK)["SIM_SHIP_ENABLE"] == 1
    assert "SIM_SHIP_ENABLE" not in sitl_params("ardupilot-sitl",
                                                Scenario.load("experiments/sitl_standing.toml"))


@pytest.mark.parametrize("change, match", [
    ({"robot_yaw_rate": 0.02}, "clockwise only"),
    ({"robot": "stop_and_go"}, "drives a circle at a steady speed"),
    ({"robot_speed": 0.0}, "drives a circle at a steady speed"),
])
def test_a_robot_the_ship_cannot_drive_is_refused(change, match):
    sc = Scenario(**{**DECK.values(), "start": tuple(DECK.start), **change})
    with pytest.raises(RehearsalError, match=match):
        sitl_params("ardupilot-sitl", sc)


def test_px4_has_no_moving_platform():
    with pytest.raises(RehearsalError, match="needs ardupilot-sitl"):
        sitl_params("px4-sitl", DECK)


def test_the_sitl_camera_renders_frames_from_the_truth():
    """``camera="render"``: the frame rendered from SITL's truth and read by the fiducial
    detector puts the pad where the camera's projection does (an independent path: the
    camera model's own ground-point projection)."""
    from mpc_landing.vision.camera import AR_DRONE2_BOTTOM, Pose
    from mpc_landing.world.sitl_world import SitlWorld, TruthSample

    class Feed(list):
        def put(self, fix, arrival):
            self.append((fix, arrival))

    sc = Scenario.load("experiments/sitl_standing.toml")
    feed = Feed()
    world = SitlWorld(sc, 3, feed, camera="render")
    world.start_motion(10.0)
    pad = world.pad(10.0).position
    for i in range(12):  # (a frame at 15 Hz, each arriving after the scenario's latency)
        t = 10.0 + 0.02 * i
        world.on_sample(TruthSample(t, pad[0] - 0.3, pad[1] + 0.2, 1.8, 0.02, -0.03, 1.7,
                                    0.0, 0.0, 0.0))
    assert feed, "no rendered fix"
    fix, arrival = feed[0]
    want = AR_DRONE2_BOTTOM.ground_point_to_pixel(
        pad[0], pad[1], Pose(pad[0] - 0.3, pad[1] + 0.2, 1.8, 0.02, -0.03, 1.7), 0.0)
    assert np.hypot(*(np.asarray(fix.center_px) - want)) < 2.0  # px
    assert arrival > fix.t and fix.markers  # (late, and from the detector's markers)


def test_rendered_frames_need_a_slow_sitl():
    from mpc_landing.trials.sitl import rehearse_sitl

    with pytest.raises(RehearsalError, match="at most 2"):
        rehearse_sitl("ardupilot-sitl", "experiments/sitl_standing.toml", camera="render",
                      speedup=5.0)
    with pytest.raises(RehearsalError, match="model or render"):
        rehearse_sitl("ardupilot-sitl", "experiments/sitl_standing.toml", camera="photo")
