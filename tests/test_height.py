"""The lander's height filter (onboard/height.py): against filterpy's Kalman filter on the same
samples, exact on consistent data, its restarts, and what it takes off the simulated plant's
altitude noise."""

import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from mpc_landing.messages import Command, Navdata, Sensors, ControlState
from mpc_landing.model import AR_DRONE, VehicleModel
from mpc_landing.onboard.height import HeightFilter
from mpc_landing.onboard.lander import Lander, LanderSettings
from mpc_landing.world.plant import PlantConfig, TruthPlant

TS = 0.033


def test_the_filter_is_filterpys_kalman_filter_on_the_same_samples():
    rng = np.random.default_rng(3)
    n = 400
    t = np.arange(n) * TS
    vz = 0.3 * np.sin(t) + 0.03 * rng.standard_normal(n)
    alt = 1.0 - 0.3 * np.cos(t) + 0.01 * rng.standard_normal(n)
    f = HeightFilter(0.01, 0.03)
    kf = KalmanFilter(dim_x=1, dim_z=1, dim_u=1)
    kf.x, kf.P = np.array([[alt[0]]]), np.array([[1e-4]])
    kf.F, kf.B, kf.H = np.eye(1), np.array([[TS]]), np.eye(1)
    kf.Q, kf.R = np.array([[(0.03 * TS) ** 2]]), np.array([[1e-4]])
    out = [f.update(t[0], alt[0], vz[0])]
    ref = [alt[0]]
    for k in range(1, n):
        out.append(f.update(t[k], alt[k], vz[k]))
        kf.predict(u=np.array([[0.5 * (vz[k - 1] + vz[k])]]))
        kf.update(np.array([[alt[k]]]))
        ref.append(kf.x[0, 0])
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-12)


def test_consistent_samples_come_through_exactly():
    f = HeightFilter(0.01, 0.03)
    for k in range(100):  # a constant sink: the mean speed integrates exactly
        h = 1.0 - 0.4 * k * TS
        assert f.update(k * TS, h, -0.4) == pytest.approx(h, abs=1e-12)


def test_the_same_sample_again_is_no_news_and_a_jump_or_gap_restarts():
    f = HeightFilter(0.01, 0.03)
    f.update(0.0, 1.0, 0.0)
    f.update(TS, 1.02, 0.0)
    h = f.height
    assert f.update(TS, 1.02, 0.0) == h  # (the 15 Hz navdata given again at 30 Hz)
    assert h < 1.02
    assert f.update(2 * TS, 1.4, 0.0) == 1.4  # 0.4 m off: a new surface under the sonar
    assert f.update(2 * TS + 0.6, 0.9, 0.0) == 0.9  # after a gap
    raw = HeightFilter(0.0, 0.03)  # an autopilot's fused altitude, read as it is
    assert [raw.update(k * TS, a, 0.0) for k, a in enumerate((1.0, 1.02, 0.98))] == \
        [1.0, 1.02, 0.98]


@pytest.mark.parametrize("name, value", [("altitude_std", -0.01), ("vz_std", math.inf),
                                         ("altitude_std", True), ("vz_std", "0.03")])
def test_bad_settings_name_themselves(name, value):
    kw = {"altitude_std": 0.01, "vz_std": 0.03, name: value}
    with pytest.raises(ValueError, match=name):
        HeightFilter(**kw)


def test_it_takes_most_of_the_plants_altitude_noise_off_a_descent():
    # the plant's navdata: 1 cm of altitude noise, 0.03 m/s on the vertical speed; the
    # filter's steady error is the scalar Riccati equation's, P = (-q + sqrt(q^2 + 4 q r)) / 2
    # after the update (3.1 mm), against the raw 10 mm
    plant = TruthPlant(PlantConfig(seed=4, altitude_noise=0.01, velocity_noise=0.03),
                       position=(0.0, 0.0, 2.0))
    f = HeightFilter(0.01, 0.03)
    raw, filt = [], []
    for k in range(3000):
        nav = plant.step(Command(0.0, 0.0, 0.3 * math.sin(0.2 * k * TS), 0.0))
        h = f.update(nav.t, nav.altitude, nav.vz)
        if k > 60:
            raw.append(nav.altitude - plant.position[2])
            filt.append(h - plant.position[2])
    q, r = (0.03 * TS) ** 2, 0.01 ** 2
    p = (-q + math.sqrt(q * q + 4 * q * r)) / 2
    rms = lambda a: float(np.sqrt(np.mean(np.square(a))))  # noqa: E731
    assert rms(raw) == pytest.approx(0.01, rel=0.1)
    assert rms(filt) == pytest.approx(math.sqrt(p), rel=0.1)


def _nav(t, altitude, vz):
    return Navdata(t, 0.0, 0.0, 0.0, (0.0, 0.0), vz, altitude, 0.0, ControlState.FLYING, 1.0)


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
    rng = np.random.default_rng(0)
    alts = 1.0 + 0.01 * rng.standard_normal(200)
    for k, a in enumerate(alts):
        lander.step(k * TS, Sensors(k * TS, _nav(k * TS, a, 0.0)))
    assert len(seen) == len(alts)
    if filtered:
        assert np.std(seen[100:]) < 0.5 * np.std(alts[100:])
    else:
        np.testing.assert_array_equal(seen, alts)
