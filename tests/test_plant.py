import math

import numpy as np
import pytest

from mpc_landing.model import x_axis_model, y_axis_model
from mpc_landing.world.plant import Command, PlantConfig, TruthPlant


def run(plant, commands):
    return [plant.step(c) for c in commands]


def test_zero_yaw_x_axis_is_the_thesis_model():
    plant = TruthPlant()
    m = x_axis_model()
    x = np.zeros(3)
    u = [math.radians(3.0)] * 50 + [0.0] * 50
    for uk in u:
        plant.step(Command(pitch=uk))
        x = m.step(x, uk)
    s = plant.state
    np.testing.assert_allclose([s.pitch, s.velocity_body[0], s.position[0]], x, rtol=1e-12)


def test_y_axis_uses_roll_with_the_rep103_sign():
    plant = TruthPlant()
    m = y_axis_model()
    x = np.zeros(3)
    for _ in range(60):
        plant.step(Command(roll=math.radians(4.0)))
        x = m.step(x, math.radians(4.0))
    assert plant.state.position[1] == pytest.approx(x[2], rel=1e-12)
    assert plant.state.position[1] < 0  # right side down moves right, i.e. towards -y


@pytest.mark.parametrize("delay_steps", [0, 1, 3, 8])
def test_command_delay_exact_to_the_sample(delay_steps):
    cfg = PlantConfig(command_delay=delay_steps * 0.033)
    assert cfg.command_delay_steps == delay_steps
    plant = TruthPlant(cfg)
    pitches = [plant.step(Command(pitch=0.1 if k >= 5 else 0.0)).pitch for k in range(30)]
    first = next(k for k, p in enumerate(pitches) if p != 0.0)
    # The command of step 5 moves the state returned by that same step when undelayed.
    assert first == 5 + delay_steps


@pytest.mark.parametrize("delay_steps", [0, 2, 5])
def test_measurement_delay_exact_to_the_sample(delay_steps):
    plant = TruthPlant(PlantConfig(measurement_delay=delay_steps * 0.033))
    nd = [plant.step(Command(pitch=0.1)) for _ in range(20)]
    first = next(k for k, n in enumerate(nd) if n.pitch != 0.0)
    assert first == delay_steps
    assert nd[delay_steps].t == pytest.approx(0.033)  # the sample's own time stamp


def test_saturation():
    plant = TruthPlant()
    for _ in range(1000):
        plant.step(Command(pitch=1.0, roll=-1.0, vz=5.0, yaw_rate=10.0))
    s = plant.state
    assert s.pitch == pytest.approx(math.radians(12.0), rel=1e-6)
    assert s.roll == pytest.approx(-math.radians(12.0), rel=1e-6)
    assert s.vz == pytest.approx(0.7, rel=1e-6)
    assert s.yaw_rate == pytest.approx(math.radians(100.0), rel=1e-6)


def test_seeded_reproducibility():
    cfg = PlantConfig(attitude_noise=0.01, velocity_noise=0.05, altitude_noise=0.02,
                      gust_std=0.5, seed=42)
    cmds = [Command(pitch=0.05, vz=0.2)] * 100
    a = [n.velocity_body[0] for n in run(TruthPlant(cfg), cmds)]
    b = [n.velocity_body[0] for n in run(TruthPlant(cfg), cmds)]
    c = [n.velocity_body[0] for n in run(TruthPlant(PlantConfig(**{**cfg.__dict__,
                                                                    "seed": 43})), cmds)]
    assert a == b
    assert a != c


def test_noise_is_the_seeded_generator_drawn_in_order():
    """The plant draws its normals ahead in blocks; they must be the ones a Generator of the
    same seed gives one call at a time: 8 for the first navdata, then per step 2 (gusts)
    and 8 (navdata) -- across the block boundary too (1024 normals)."""
    cfg = PlantConfig(attitude_noise=0.01, velocity_noise=0.05, altitude_noise=0.02,
                      yaw_rate_noise=0.03, gust_std=0.5, seed=7)
    plant = TruthPlant(cfg, position=(0.0, 0.0, 1.0))
    ref = np.random.default_rng(7)
    ref.standard_normal(8)  # the navdata drawn at construction
    for _ in range(200):  # 8 + 200 * 10 > 1024
        ref.standard_normal(2)
        n = ref.standard_normal(8).tolist()
        nav = plant.step(Command(pitch=0.05))  # no measurement delay: drawn this step
        s = plant.state
        assert nav.pitch == s.pitch + 0.01 * n[0]
        assert nav.roll == s.roll + 0.01 * n[1]
        assert nav.velocity_body == (s.velocity_body[0] + 0.05 * n[3],
                                     s.velocity_body[1] + 0.05 * n[4])
        assert nav.altitude == s.position[2] + 0.02 * n[6]
        assert nav.yaw_rate == s.yaw_rate + 0.03 * n[7]


def test_steady_wind_closed_form():
    # Zero tilt, air-relative drag: v(k+1) = 0.99 v(k) + 0.01 w  ->  the drone drifts with the
    # wind, v_inf = w, in the body frame (yaw 90 deg: a wind along world x is body -y)
    plant = TruthPlant(PlantConfig(wind_mean=(0.6, 0.0)), yaw=math.pi / 2)
    for _ in range(3000):
        plant.step(Command())
    vx, vy = plant.state.velocity_body
    assert vx == pytest.approx(0.0, abs=1e-9) and vy == pytest.approx(-0.6, rel=1e-6)
    # and the tilt that holds the drone still against it: c2 tilt = -w (steady state)
    plant = TruthPlant(PlantConfig(wind_mean=(0.6, 0.0)))
    F = x_axis_model().F
    hold = -0.6 * (1 - F[1, 1]) / F[1, 0]  # tilt with F10 tilt + 0.01 w = 0.01 v (v = 0)
    for _ in range(3000):
        plant.step(Command(pitch=hold))
    assert plant.state.velocity_body[0] == pytest.approx(0.0, abs=1e-6)


def _speed_after(steps, **config):
    plant = TruthPlant(PlantConfig(**config))
    for _ in range(steps):
        plant.step(Command(pitch=0.05))
    return plant.state.velocity_body[0]


def test_battery_drift_lowers_the_gain():
    v0, v1 = _speed_after(600, battery_drift=0.0), _speed_after(600, battery_drift=0.005)
    t = 600 * 0.033
    # After ~20 s the gain is 1 - 0.005 t; the speed follows within its time constant.
    assert v1 / v0 == pytest.approx(1 - 0.005 * t, abs=0.02)


def test_gain_mismatch_scales_steady_speed():
    ratio = _speed_after(2000, gain_mismatch=1.3) / _speed_after(2000, gain_mismatch=1.0)
    assert ratio == pytest.approx(1.3, rel=1e-6)


def test_yaw_rotates_the_motion():
    plant = TruthPlant(yaw=math.pi / 2)  # nose north
    for _ in range(100):
        plant.step(Command(pitch=0.05))
    p = plant.state.position
    assert p[1] > 0.5 and abs(p[0]) < 1e-9


@pytest.mark.parametrize("field, value", [("tilt_max", 0.0), ("dt", -1.0),
                                          ("command_delay", -0.1), ("gain_mismatch", 0.0),
                                          ("battery_drift", 1.0)])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        PlantConfig(**{field: value})


def test_yawing_does_not_turn_the_path():
    """Zero tilt, a yaw rate: the world velocity keeps its direction (only the drag slows it);
    its body components turn the other way."""
    plant = TruthPlant(PlantConfig(), position=(0.0, 0.0, 1.0))
    plant._s.vbx = 1.0
    for _ in range(60):
        plant.step(Command(yaw_rate=1.0))
    s = plant.state
    c, sn = math.cos(s.yaw), math.sin(s.yaw)
    vx = c * s.velocity_body[0] - sn * s.velocity_body[1]
    vy = sn * s.velocity_body[0] + c * s.velocity_body[1]
    assert s.yaw > 1.0  # it turned
    assert math.atan2(vy, vx) == pytest.approx(0.0, abs=1e-9)
    assert math.hypot(vx, vy) == pytest.approx(0.99 ** 60, rel=1e-6)
