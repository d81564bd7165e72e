"""The wind estimator against the truth plant (the air velocity it reports is the plant's) and
against filterpy's full-matrix Kalman filter on the same model."""

import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from mpc_landing.model import THESIS_TS, x_axis_model, y_axis_model

from mpc_landing.onboard.wind import WindEstimator, WindSettings
from mpc_landing.world.plant import PlantConfig, TruthPlant
from mpc_landing.messages import Command


def _fly(config, steps, yaw=0.0, seed=0, every=1, settings=WindSettings()):
    """``every``: a navdata sample every that many steps (2: the AR.Drone's 15 Hz demo
    navdata), the last one given again in between (as the live loop does)."""
    plant = TruthPlant(config, position=(0.0, 0.0, 1.0), yaw=yaw)
    est = WindEstimator(settings)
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
    for accelerometer in (False, True):  # noise-free: exact from the velocity alone, too
        cfg = PlantConfig(wind_mean=(0.7, -0.4), accelerometer=accelerometer, seed=1)
        assert _fly(cfg, 600, yaw=1.0)[-1][0] == pytest.approx((0.7, -0.4), abs=1e-4)


def test_15_hz_navdata_given_twice_finds_the_wind_too():
    # the old estimator restarted on every sample not one period after the last: at 15 Hz
    # it almost never updated the air velocity, and the rare updates left it biased
    noise_free = _fly(PlantConfig(wind_mean=(0.7, -0.4), seed=1), 600, yaw=1.0, every=2)
    assert noise_free[-1][0] == pytest.approx((0.7, -0.4), abs=0.02)
    calm = _fly(PlantConfig(velocity_noise=0.03, attitude_noise=0.002, seed=3), 1800, every=2)
    w = np.array([e for e, _, _ in calm[300:]])
    assert np.sqrt(np.mean(w ** 2)) < 0.3 and abs(w.mean(axis=0)).max() < 0.1


def _gust_error(accelerometer: bool, gain: float = 1.0) -> tuple[float, float]:
    """RMS error of the air velocity (m/s) and the mean reported sigma, in 1 m/s gusts."""
    cfg = PlantConfig(gust_std=1.0, gust_tau=2.0, velocity_noise=0.03, wind_mean=(0.0, 1.0),
                      accelerometer=accelerometer, accel_noise=0.1, accel_bias=(0.15, -0.2),
                      gain_mismatch=gain, seed=2)
    got = _fly(cfg, 3000)
    e = np.array([[a[0] - b[0], a[1] - b[1]] for a, b, _ in got[300:]])
    return float(np.sqrt(np.mean(e ** 2))), float(np.mean([s for _, _, s in got[300:]]))


def test_gusts_are_tracked_within_the_reported_uncertainty():
    rms, std = _gust_error(accelerometer=False)
    assert rms < 0.6  # against 1 m/s of gusts
    assert 0.5 < rms / std < 2.0  # the reported sigma is honest to a factor 2
    # the accelerometer sees a gust at once: a third less error, with a 20 % gain mismatch
    # and a biased sensor too (the velocity channel calibrates the bias)
    for gain in (1.0, 0.8):
        rms_a, std_a = _gust_error(accelerometer=True, gain=gain)
        assert rms_a < 0.75 * rms
        assert 0.5 < rms_a / std_a < 2.0


def test_the_accelerometer_bias_is_found():
    cfg = PlantConfig(velocity_noise=0.03, accel_noise=0.1, accel_bias=(0.15, -0.2),
                      wind_mean=(0.5, 0.3), seed=4)
    plant = TruthPlant(cfg, position=(0.0, 0.0, 1.0), yaw=0.5)
    est = WindEstimator()
    nav = plant.measure()
    for k in range(1800):  # 60 s, turning: the bias stays in the body frame
        est.update(nav)
        nav = plant.step(Command(pitch=0.05 * math.sin(0.3 * k * 0.033), yaw_rate=0.3))
    assert est.accel_bias == pytest.approx((0.15, -0.2), abs=0.03)


def test_the_plants_accelerometer_reads_its_velocity_change_at_zero_tilt():
    # with no tilt (no thrust tilt) the body acceleration is the drag alone: the reading is
    # the finite difference of the body velocity, here checked at zero yaw rate
    cfg = PlantConfig(wind_mean=(1.2, -0.7), gust_std=0.5, accel_bias=(0.1, 0.0), seed=5)
    plant = TruthPlant(cfg, position=(0.0, 0.0, 1.0), yaw=0.8)
    nav = plant.step(Command())
    for _ in range(50):
        nxt = plant.step(Command())
        dv = [(b - a) / cfg.dt for a, b in zip(nav.velocity_body, nxt.velocity_body)]
        assert nav.accel_body[0] - 0.1 == pytest.approx(dv[0], abs=1e-12)
        assert nav.accel_body[1] == pytest.approx(dv[1], abs=1e-12)
        nav = nxt
    assert TruthPlant(PlantConfig(accelerometer=False)).measure().accel_body is None
    # at rest in a steady wind it reads c1 w (body), scaled by a drag mismatch
    f11 = float(x_axis_model().resample(THESIS_TS).F[1, 1])
    for k in (1.0, 1.3):
        calm = TruthPlant(PlantConfig(wind_mean=(0.0, 1.0), drag_mismatch=k), yaw=math.pi / 2)
        assert calm.measure().accel_body == pytest.approx((k * (1 - f11) / THESIS_TS, 0.0))


def _reference(navs, s=WindSettings(), Ts=THESIS_TS):
    """The same model as a real 6-state filter: [vx, vy, wx, wy, bx, by], body frame."""
    mx, my = x_axis_model().resample(Ts), y_axis_model().resample(Ts)
    f = float(mx.F[1, 1])
    g, c1 = 1.0 - f, (1.0 - f) / Ts
    eye = np.eye(2)
    kf = KalmanFilter(dim_x=6, dim_z=2, dim_u=2)
    kf.F = np.block([[f * eye, g * eye, 0 * eye], [0 * eye, eye, 0 * eye],
                     [0 * eye, 0 * eye, eye]])
    kf.B = np.zeros((6, 2))
    kf.B[0, 0], kf.B[1, 1] = float(mx.F[1, 0]), float(my.F[1, 0])
    kf.Q = np.diag(np.repeat([s.model_std ** 2, s.gust_std ** 2 * 2 * Ts / s.gust_tau,
                              s.bias_walk ** 2 * Ts], 2))
    hv = np.hstack([eye, 0 * eye, 0 * eye])
    ha = np.hstack([-c1 * eye, c1 * eye, eye])
    first = navs[0]
    kf.x = np.array([*first.velocity_body, 0, 0, 0, 0], float)
    kf.P = np.diag(np.repeat([s.velocity_std ** 2, s.initial_std ** 2, s.bias_std ** 2], 2))
    yaw, out = first.yaw, []
    for i, nav in enumerate(navs):
        if i:
            last = navs[i - 1]
            k = round((nav.t - last.t) / Ts)
            for j in range(k):
                a = j / k
                kf.predict(u=np.array([last.pitch + a * (nav.pitch - last.pitch),
                                       last.roll + a * (nav.roll - last.roll)]))
            c, sn = math.cos(nav.yaw - yaw), math.sin(nav.yaw - yaw)
            rot = np.array([[c, sn], [-sn, c]])  # world-fixed vectors, body components
            T = np.block([[rot, 0 * eye, 0 * eye], [0 * eye, rot, 0 * eye],
                          [0 * eye, 0 * eye, eye]])
            kf.x, kf.P, yaw = T @ kf.x, T @ kf.P @ T.T, nav.yaw
        kf.update(np.array(nav.velocity_body), R=s.velocity_std ** 2 * eye, H=hv)
        if nav.accel_body is not None:
            kf.update(np.array(nav.accel_body), R=s.accel_std ** 2 * eye, H=ha)
        c, sn = math.cos(yaw), math.sin(yaw)
        out.append((c * kf.x[2] - sn * kf.x[3], sn * kf.x[2] + c * kf.x[3],
                    math.sqrt(kf.P[2, 2])))
    return out


@pytest.mark.parametrize("accelerometer", [True, False])
def test_the_complex_filter_agrees_with_a_full_matrix_filter(accelerometer):
    # (without the accelerometer the bias is unobservable and this is the 2-state filter of
    # the velocity alone)
    cfg = PlantConfig(gust_std=1.0, velocity_noise=0.03, attitude_noise=0.002,
                      accelerometer=accelerometer, accel_noise=0.1, accel_bias=(0.1, -0.1),
                      seed=6)
    plant = TruthPlant(cfg, position=(0.0, 0.0, 1.0), yaw=0.4)
    rng = np.random.default_rng(6)
    navs = [plant.measure()]
    for k in range(400):
        nav = plant.step(Command(pitch=0.1 * rng.normal(), roll=0.1 * rng.normal(),
                                 yaw_rate=0.8 * math.sin(0.02 * k)))
        if k % 3 != 1:  # one sample in three missing: gaps of two periods
            navs.append(nav)
    est = WindEstimator()
    for nav, (wx, wy, sw) in zip(navs, _reference(navs)):
        est.update(nav)
        assert est.wind == pytest.approx((wx, wy), abs=1e-9)
        assert est.wind_std == pytest.approx(sw, abs=1e-12)


def test_settings_are_checked():
    with pytest.raises(ValueError, match="gust_tau"):
        WindSettings(gust_tau=0.0)

