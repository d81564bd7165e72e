"""The scenario keys of the simulated world (issue 12): validation, the robot's paths, its
odometry link, the camera's drop-outs, the per-seed gain mismatch."""

import math
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mpc_landing.world.odometry import SimRobotOdometry
from mpc_landing.world.platform import Waypoints, constant_velocity
from mpc_landing.world.scenario import EXPERIMENTS, Scenario, ScenarioError
from mpc_landing.world.world import SimWorld
from mpc_landing.heliport.link import ModelHeliport
from mpc_landing.vision.camera import AR_DRONE2_BOTTOM, Pose
from mpc_landing.vision.fixmodel import CameraFixModel, FixModelParams


@pytest.mark.parametrize("kw, message", [
    ({"wind_mean": [1.0]}, "wind_mean: must be 2 numbers"),
    ({"wind_mean": [20.0, 0.0]}, r"wind_mean: each component must be in \[-15, 15\] m/s"),
    ({"gust_std": -1.0}, r"gust_std: must be in \[0, 10\] m/s"),
    ({"tilt_max": 0.6}, r"tilt_max: must be in \(0, 0.52\] rad, got 0.6"),
    ({"tilt_max": 0.0}, r"tilt_max: must be in \(0, 0.52\] rad"),
    ({"gust_tau": 0.0}, r"gust_tau: must be in \(0, 60\] s"),
    ({"gain_mismatch": 1.5}, "gain_mismatch"),
    ({"drag_mismatch": -0.1}, r"drag_mismatch: must be in \[0, 0.9\] fraction"),
    ({"accelerometer": "yes"}, "accelerometer: must be true or false"),
    ({"accel_noise": 9.0}, r"accel_noise: must be in \[0, 5\] m/s\^2"),
    ({"accel_bias": -1.0}, "accel_bias"),
    ({"camera_dropout": 2.0}, "camera_dropout: must be in"),
    ({"frame_rate": 0.0}, r"frame_rate: must be in \(0, 120\] Hz"),
    ({"battery_drift": 0.9}, "fraction of gain per minute"),
    ({"robot_odometry_rate": -1.0}, "robot_odometry_rate"),
    ({"robot": "waypoints", "robot_speed": 1.0}, "robot_waypoints: .* at least two"),
    ({"robot": "waypoints", "robot_speed": 1.0, "robot_waypoints": [[0, 0], [0, 0]]},
     "consecutive points must differ"),
    ({"robot_waypoints": [[0, 0], [1, 0]]}, "only with robot"),
    ({"robot": "stop_and_go"}, "robot_speed: .* needs a speed > 0"),
    ({"lighting": {"gain": 100.0}}, r"lighting.gain: must be in"),
    ({"lighting": {"colour": 1.0}}, "lighting: a table of gain, offset, gamma"),
])
def test_new_keys_name_the_field_unit_and_range(kw, message):
    with pytest.raises(ScenarioError, match=message):
        Scenario(**kw)


_value = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                   st.floats(allow_nan=True), st.text(max_size=5),
                   st.lists(st.floats(-50, 50), max_size=3),
                   st.dictionaries(st.sampled_from(["gain", "gamma", "x"]), st.floats(), max_size=2))


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.sampled_from(
    ["wind_mean", "gust_std", "gust_tau", "gain_mismatch", "camera_dropout", "frame_rate",
     "accelerometer", "accel_noise", "accel_bias", "drag_mismatch", "tilt_max",
     "camera_jitter", "battery_drift", "robot", "robot_speed", "robot_waypoints", "lighting",
     "robot_odometry_rate", "robot_odometry_latency", "robot_odometry_noise"]), _value,
    max_size=5))
def test_any_values_give_a_scenario_or_one_scenario_error(kw):
    try:
        Scenario(**kw)
    except ScenarioError as exc:
        assert "\n" not in str(exc)


def test_reference_scenarios_load():
    for name in ("s0_calm", "s1_wind", "s2_curves", "s1_wind_tilt20"):
        sc = Scenario.load(name)
        raw = tomllib.loads((EXPERIMENTS / f"{name}.toml").read_text())
        assert sc.name == name and all(k in sc.values() for k in raw)
    s1, tilted = Scenario.load("s1_wind"), Scenario.load("s1_wind_tilt20")
    assert {k for k, v in s1.values().items() if tilted.values()[k] != v} == {"name", "tilt_max"}


def test_waypoints_path_closed_form():
    w = Waypoints(((0.0, 0.0), (3.0, 0.0), (3.0, 4.0)), 1.0)
    s = w.state(2.0)
    assert s.position == pytest.approx((2.0, 0.0)) and s.velocity == pytest.approx((1.0, 0.0))
    s = w.state(5.0)  # 2 m up the second leg
    assert s.position == pytest.approx((3.0, 2.0)) and s.yaw == pytest.approx(math.pi / 2)
    s = w.state(100.0)
    assert s.position == pytest.approx((3.0, 4.0)) and s.velocity == (0.0, 0.0)


def test_robot_odometry_rate_latency_noise():
    link = SimRobotOdometry(constant_velocity(0.5), rate=10.0, latency=0.1, noise=0.02,
                            rng=np.random.default_rng(0))
    got = []
    for k in range(301):  # 10 s at 30 Hz
        t = k / 30.0
        for m in link.messages(t):
            assert t - 0.1 - 1e-9 <= m.t <= t - 0.1 + 1 / 30.0 + 1e-9  # arrived latency late
            got.append(m)
    assert len(got) == 100  # 10 Hz over 0 .. 9.9 s (the last still in flight)
    v = np.array([m.velocity for m in got])
    assert np.mean(v[:, 0]) == pytest.approx(0.5, abs=0.01)
    assert np.std(v[:, 1]) == pytest.approx(0.02, rel=0.2)


def test_camera_dropout_rate():
    base = FixModelParams(dropout_low=0.0, dropout_high=0.0)
    for d in (0.0, 0.3):
        m = CameraFixModel(FixModelParams(**{**base.__dict__, "dropout": d}), AR_DRONE2_BOTTOM,
                           np.random.default_rng(1))
        n = sum(m.fix(0.0, Pose(0, 0, 1.35), (0.05, 0.0), 0.0, 0.35) is None
                for _ in range(4000))
        assert n / 4000 == pytest.approx(d, abs=0.025)


def test_gain_mismatch_drawn_per_seed_within_its_band():
    sc = Scenario(gain_mismatch=0.2)
    gains = {SimWorld(sc, seed, ModelHeliport(), "surrogate").config.gain_mismatch
             for seed in range(40)}
    assert len(gains) == 40 and 0.8 <= min(gains) < 0.85 and 1.15 < max(gains) <= 1.2
    assert SimWorld(Scenario(), 0, ModelHeliport(), "surrogate").config.gain_mismatch == 1.0


def test_the_accelerometer_keys_reach_the_plant():
    sc = Scenario(drag_mismatch=0.2, accel_bias=0.2)
    worlds = [SimWorld(sc, seed, ModelHeliport(), "surrogate") for seed in range(200)]
    drags = [w.config.drag_mismatch for w in worlds]
    assert 0.8 <= min(drags) < 0.82 and 1.18 < max(drags) <= 1.2
    bias = np.array([w.config.accel_bias for w in worlds])
    assert bias.std(axis=0) == pytest.approx((0.2, 0.2), rel=0.15)
    assert worlds[0].navdata().accel_body is not None
    off = SimWorld(Scenario(accelerometer=False), 0, ModelHeliport(), "surrogate")
    assert off.navdata().accel_body is None and off.config.drag_mismatch == 1.0


def test_the_tilt_limit_key_saturates_the_plant():
    from mpc_landing.messages import Command

    assert Scenario().tilt_max == math.radians(12.0)  # the AR.Drone's euler_angle_max
    for limit in (math.radians(12.0), 0.35):
        w = SimWorld(Scenario(tilt_max=limit), 0, ModelHeliport(), "surrogate")
        assert w.config.tilt_max == limit
        for _ in range(400):  # tilt(k+1) = 0.97 tilt + 0.03 u: settles on the saturated u
            w.plant.step(Command(pitch=0.5, roll=-0.5))
        assert w.plant.state.pitch == pytest.approx(limit, rel=1e-3)
        assert w.plant.state.roll == pytest.approx(-limit, rel=1e-3)


@pytest.mark.parametrize("vbx, vz, pitch, why", [(1.5, -0.5, 0.0, "would tip: 1.48 m/s"),
                                                 (0.2, -1.4, 0.0, "would bounce"),
                                                 (0.2, -0.5, 0.35, "touchdown tilted 19.5 deg"),
                                                 (0.2, -0.5, 0.0, None)])
def test_a_touchdown_that_would_tip_or_bounce_fails(vbx, vz, pitch, why):
    from mpc_landing.messages import Command

    world = SimWorld(Scenario(start=(0.0, 0.0, 0.36), start_yaw=0.0), 0, ModelHeliport(),
                     "surrogate")
    s = world.plant._s
    s.vbx, s.vz, s.pitch = vbx, vz, pitch
    world.send(Command(pitch=pitch, vz=vz))
    assert world.on_pad and world.touchdown is not None
    assert world.touchdown.speed == pytest.approx(vbx, abs=0.07)
    if why is None:
        assert world.fault is None
    else:
        assert why in world.fault
