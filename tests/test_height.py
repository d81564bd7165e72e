"""The lander's height filter (onboard/height.py): against filterpy's Kalman filter on the same
samples and commands, against the simulated plant's true height, its restarts, and the
lander's use of it."""

import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from mpc_landing.messages import Command, ControlState, Navdata, Sensors
from mpc_landing.model import AR_DRONE, VZ_TIME_CONSTANT, VehicleModel
from mpc_landing.onboard.height import HeightFilter
from mpc_landing.onboard.lander import Lander, LanderSettings
from mpc_landing.world.plant import PlantConfig, TruthPlant

TS = 0.033
TAU = VZ_TIME_CONSTANT


def _commands(n):
    return np.where((np.arange(n) // 60) % 2 == 0, -0.3, 0.3)  # 2 s down, 2 s up


def test_the_filter_is_filterpys_kalman_filter_on_the_same_samples():
    rng = np.random.default_rng(3)
    n, delay = 400, 3 * TS
    u = _commands(n)
    a = math.exp(-TS / TAU)
    h, v = [1.0], 0.0  # (the model's own response, off by 2 cm/s a step: no restart)
    for k in range(1, n):
        h.append(h[-1] + TS * v)
        v = a * v + (1 - a) * (u[k - 3] if k >= 3 else 0.0) + 0.02 * rng.standard_normal()
    alt = np.array(h) + 0.01 * rng.standard_normal(n)
    f = HeightFilter(0.01, TAU, delay, speed_walk=0.03)
    kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
    kf.x, kf.P = np.array([[alt[0]], [0.0]]), np.diag([1e-4, 0.25])
    kf.F, kf.B = np.array([[1.0, TS], [0.0, a]]), np.array([[0.0], [1.0 - a]])
    kf.H, kf.Q, kf.R = np.array([[1.0, 0.0]]), np.diag([0.0, 0.03 ** 2 * TS]), np.array([[1e-4]])
    out, ref = [], []
    for k in range(n):
        out.append(f.update(k * TS, alt[k]))
        if k:
            kf.predict(u=np.array([[u[k - 3] if k >= 3 else 0.0]]))
            kf.update(np.array([[alt[k]]]))
        ref.append(kf.x[0, 0])
        f.command(k * TS, u[k])
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-12)


def _plant_run(altitude_noise, n=1800, seed=4):
    plant = TruthPlant(PlantConfig(seed=seed, altitude_noise=altitude_noise, velocity_noise=0.03,
                                   command_delay=0.1, measurement_delay=TS),
                       position=(0.0, 0.0, 2.0))
    f = HeightFilter(altitude_noise, TAU, 0.1)
    truth, raw, filt = [], [], []
    hist = [(plant.position[2], plant.state.vz)]
    for k, u in enumerate(_commands(n)):
        nav = plant.step(Command(0.0, 0.0, float(u), 0.0))
        hist.append((plant.position[2], plant.state.vz))
        filt.append((f.update(nav.t, nav.altitude, vz=99.0), f.speed))  # (vz: not read)
        f.command(nav.t + TS, float(u))  # (issued with this step's navdata in hand)
        raw.append(nav.altitude)
        truth.append(hist[-2])  # (the navdata is one step late)
    (truth, speed), (filt, filt_speed) = np.array(truth).T, np.array(filt).T
    return truth, np.array(raw), filt, speed, filt_speed


def test_it_follows_the_plants_true_height_and_takes_off_most_of_its_noise():
    # (a noise-free altimeter: the model's response alone, the height and the speed)
    truth, _, filt, speed, filt_speed = _plant_run(1e-9)
    assert np.max(np.abs(filt[30:] - truth[30:])) < 1e-4
    err = np.abs(filt_speed[30:] - speed[30:])
    # (to 1e-6 but for one step in each 60, where the command flips by 0.6 m/s: the plant's
    # speed takes the new command a step before the filter's, 0.027 m/s, the height unmoved)
    assert np.percentile(err, 98) < 1e-6 and err.max() < 0.03 < 0.2 < np.max(np.abs(speed))
    truth, raw, filt, _, _ = _plant_run(0.01)
    rms = lambda a: float(np.sqrt(np.mean(np.square(a))))  # noqa: E731
    assert rms(raw[30:] - truth[30:]) == pytest.approx(0.01, rel=0.1)
    assert rms(filt[30:] - truth[30:]) < 0.4 * rms(raw[30:] - truth[30:])  # (3.2 mm)


def test_the_same_sample_again_is_no_news_and_a_jump_or_a_gap_restarts():
    f = HeightFilter(0.01, TAU, 0.1)
    f.update(0.0, 1.0)
    f.update(TS, 1.02)
    h = f.height
    assert f.update(TS, 1.02) == h and 1.0 < h < 1.02  # (15 Hz navdata given again at 30 Hz)
    assert f.update(2 * TS, 1.4) == 1.4  # 0.4 m off: a new surface under the sonar
    assert f.update(2 * TS + 0.6, 0.9) == 0.9  # after a gap
    raw = HeightFilter(0.0, TAU, 0.1)  # an autopilot's fused altitude, read as it is ...
    assert [raw.update(k * TS, a, -0.1 * k) for k, a in enumerate((1.0, 1.02, 0.98))] == \
        [1.0, 1.02, 0.98]
    assert raw.speed == -0.2  # ... with its vertical speed


@pytest.mark.parametrize("name, value", [("altitude_std", -0.01), ("time_constant", 0.0),
                                         ("delay", math.inf), ("speed_walk", True),
                                         ("altitude_std", "0.01")])
def test_bad_settings_name_themselves(name, value):
    kw = {"altitude_std": 0.01, "time_constant": TAU, "delay": 0.1, name: value}
    with pytest.raises(ValueError, match=name):
        HeightFilter(**kw)


def _nav(t, altitude):
    return Navdata(t, 0.0, 0.0, 0.0, (0.0, 0.0), 0.0, altitude, 0.0, ControlState.FLYING, 1.0)


@pytest.mark.parametrize("model, filtered", [(AR_DRONE, True),
                                             (VehicleModel(altitude_std=0.0), False)])
def test_the_sequencer_sees_the_filtered_height_of_a_noisy_altimeter(model, filtered):
    # the AR.Drone's sonar is filtered; an autopilot's fused altitude (its model's
    # altitude_std 0, as identify writes it) reaches the sequencer as it is
    lander = Lander(LanderSettings(controller="lqr-k3", pad_height=0.0, model=model))
    lander.start(0.0, prior_rel=(0.5, 0.0))
    seen = []
    step = lander.sequencer.step
    lander.sequencer.step = lambda t, inp: seen.append(inp.height) or step(t, inp)
    alts = 1.0 + 0.01 * np.random.default_rng(0).standard_normal(200)
    for k, a in enumerate(alts):
        lander.step(k * TS, Sensors(k * TS, _nav(k * TS, a)))
    assert len(seen) == len(alts)
    if filtered:
        assert np.std(seen[100:]) < 0.5 * np.std(alts[100:])
    else:
        np.testing.assert_array_equal(seen, alts)


@pytest.mark.parametrize("model, reads_vz", [(AR_DRONE, False),
                                             (VehicleModel(altitude_std=0.0), True)])
def test_the_ar_drones_lander_never_reads_the_navdatas_vertical_speed(monkeypatch, model,
                                                                       reads_vz):
    """The real AR.Drone 2.0 reports vz = 0: with the AR.Drone's model the landing is the same
    bit for bit whether the navdata's vz is the truth or 0 (the height filter's speed flies);
    an autopilot's model reads its EKF's vz, so there zeroing it changes the flight."""
    from mpc_landing.trials.simulated import run_landing
    from mpc_landing.world.scenario import Scenario

    sc = Scenario.load("s1_wind")
    truth = run_landing(sc, "mpc", 3, model=model)
    navdata = TruthPlant._navdata
    monkeypatch.setattr(TruthPlant, "_navdata",
                        lambda self, n, i: navdata(self, n, i)._replace(vz=0.0))
    zero = run_landing(sc, "mpc", 3, model=model)
    assert truth.success
    same = np.array_equal(truth.drone, zero.drone) and np.array_equal(truth.tilt, zero.tilt)
    assert same != reads_vz
