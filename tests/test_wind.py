"""The wind estimator against the truth plant: the air velocity it reports is the plant's."""

import math

import numpy as np
import pytest

from mpc_landing.onboard.wind import WindEstimator, WindSettings
from mpc_landing.sim.plant import PlantConfig, TruthPlant
from mpc_landing.vehicle.base import Command


def _fly(config, steps, yaw=0.0, seed=0, every=1):
    """``every``: a navdata sample every that many steps (2: the AR.Drone's 15 Hz demo
    navdata), the last one given again in between (as the live loop does)."""
    plant = TruthPlant(config, position=(0.0, 0.0, 1.0), yaw=yaw)
    est = WindEstimator()
    rng = np.random.default_rng(seed)
    nav = given = plant.measure()
    out = []
    for k in range(steps):
        if k % every == 0:
            given = nav
        est.update(given)
        nav = plant.step(Command(pitch=0.05 * math.sin(0.3 * k * 0.033) + 0.01 * rng.normal(),
                                 roll=0.02 * rng.normal(), yaw_rate=0.2))
        out.append((est.wind, plant.wind, est.wind_std))
    return out


def test_steady_wind_is_found_in_any_heading():
    cfg = PlantConfig(wind_mean=(0.7, -0.4), velocity_noise=0.03, attitude_noise=0.002,
                      measurement_delay=0.033, command_delay=0.1, seed=1)
    got = _fly(cfg, 900, yaw=1.0)  # 30 s, turning at 0.2 rad/s
    err = [np.hypot(e[0] - t[0], e[1] - t[1]) for e, t, _ in got[-300:]]
    # the navdata noise (0.03 m/s) enters the air velocity divided by 1 - F11 = 0.01: with the
    # default gust model (1 m/s in 2 s) the estimate keeps ~0.3 m/s of noise, as reported
    assert np.mean(err) < 0.35 and np.sqrt(np.mean(np.square(err))) < 2 * got[-1][2]
    noise_free = _fly(PlantConfig(wind_mean=(0.7, -0.4), seed=1), 300, yaw=1.0)
    assert noise_free[-1][0] == pytest.approx((0.7, -0.4), abs=1e-6)


def test_15_hz_navdata_given_twice_finds_the_wind_too():
    # the old estimator restarted on every sample not one period after the last: at 15 Hz
    # it almost never updated the air velocity, and the rare updates left it biased
    noise_free = _fly(PlantConfig(wind_mean=(0.7, -0.4), seed=1), 600, yaw=1.0, every=2)
    assert noise_free[-1][0] == pytest.approx((0.7, -0.4), abs=0.02)
    calm = _fly(PlantConfig(velocity_noise=0.03, attitude_noise=0.002, seed=3), 1800, every=2)
    w = np.array([e for e, _, _ in calm[300:]])
    assert np.sqrt(np.mean(w ** 2)) < 0.3 and abs(w.mean(axis=0)).max() < 0.1


def test_gusts_are_tracked_within_the_reported_uncertainty():
    cfg = PlantConfig(gust_std=1.0, gust_tau=2.0, velocity_noise=0.03, seed=2)
    got = _fly(cfg, 3000)
    e = np.array([[a[0] - b[0], a[1] - b[1]] for a, b, _ in got[300:]])
    std = np.mean([s for _, _, s in got[300:]])
    rms = float(np.sqrt(np.mean(e ** 2)))
    assert rms < 0.6  # against 1 m/s of gusts
    assert 0.5 < rms / std < 2.0  # the reported sigma is honest to a factor 2


def test_settings_are_checked():
    with pytest.raises(ValueError, match="gust_tau"):
        WindSettings(gust_tau=0.0)

