import math

import numpy as np
import pytest

from identification.arx import ArxModel, fit_arx, regressor
from identification.rls import RLS
from identification.stepfit import fit_axis_step, nrmse_fit
from mpc_landing.model import THESIS_P, plant32
from mpc_landing.world.plant import Command, PlantConfig, TruthPlant
from mpc_landing.units import MDEG_PER_RAD, pitch_to_navdata

A32, B32 = plant32()
THETA32 = np.concatenate([A32[1:], B32[1:]])


def arx_data(steps, rng, noise=0.0, theta_of_k=None):
    u = rng.choice([-1.0, 1.0], size=steps)
    y = np.zeros(steps)
    for k in range(steps):
        th = THETA32 if theta_of_k is None else theta_of_k(k)
        y[k] = regressor(y, u, k, 3, 3) @ th + noise * rng.standard_normal()
    return u, y


def test_fit_arx_noiseless_exact():
    u, y = arx_data(300, np.random.default_rng(0))
    m = fit_arx(u, y, 3, 3)
    np.testing.assert_allclose(m.theta, THETA32, atol=1e-9)
    np.testing.assert_allclose(ArxModel.from_theta(THETA32, 3).simulate(u), y, atol=1e-9)


def test_rls_equals_batch_least_squares():
    rng = np.random.default_rng(1)
    u, y = arx_data(2000, rng, noise=1e-3)
    rls = RLS(6, lam=1.0, P0=1e8)
    for k in range(len(y)):
        rls.update(regressor(y, u, k, 3, 3), y[k])
    Phi = np.array([regressor(y, u, k, 3, 3) for k in range(len(y))])
    batch, *_ = np.linalg.lstsq(Phi, y, rcond=None)
    np.testing.assert_allclose(rls.theta, batch, rtol=1e-4, atol=1e-8)
    # and agrees with the true parameters within 4 standard errors of least squares,
    # sigma^2 (Phi' Phi)^-1 (the a-parameters of (32) are poorly conditioned: poles close
    # together near 0.92 make the lagged outputs nearly collinear).
    std = 1e-3 * np.sqrt(np.diag(np.linalg.inv(Phi.T @ Phi)))
    assert np.all(np.abs(rls.theta - THETA32) < 4 * std)


def test_rls_forgetting_tracks_a_parameter_step():
    rng = np.random.default_rng(2)
    jump = THETA32.copy()
    jump[3:] *= 1.5
    u, y = arx_data(3000, rng, noise=1e-4, theta_of_k=lambda k: THETA32 if k < 1500 else jump)
    est = {}
    for lam in (1.0, 0.995):
        rls = RLS(6, lam=lam, P0=1e6)
        for k in range(len(y)):
            rls.update(regressor(y, u, k, 3, 3), y[k])
        est[lam] = rls.theta
    # With forgetting the new b-parameters are found; without, the estimate averages.
    np.testing.assert_allclose(est[0.995][3:], jump[3:], rtol=0.02)
    assert np.max(np.abs(est[1.0][3:] - jump[3:]) / jump[3:]) > 0.1


def test_rls_bad_settings():
    with pytest.raises(ValueError, match="lam"):
        RLS(2, lam=1.5)


def test_step_fit_recovers_thesis_parameters():
    att, vel = math.radians(0.2), 0.03  # rad, m/s noise
    plant = TruthPlant(PlantConfig(attitude_noise=att, velocity_noise=vel, seed=7))
    n = 300
    u = np.full(n, math.radians(5.0))
    th, v = [0.0], [0.0]
    for k in range(n - 1):
        nd = plant.step(Command(pitch=float(u[k])))
        th.append(nd.pitch)
        v.append(nd.velocity_body[0])
    fit = fit_axis_step(pitch_to_navdata(u), pitch_to_navdata(np.array(th)),
                        np.array(v) * 1e3, att * MDEG_PER_RAD, vel * 1e3)
    # Output error is the ML estimate under white measurement noise: the truth must lie
    # within 4 standard errors (a 1e-4 two-sided chance per parameter of a false alarm).
    z = (fit.p - np.array(THESIS_P)) / fit.p_std
    assert np.all(np.abs(z) < 4), z
    assert fit.fit_velocity > 85.0
    # the standard errors are small enough for this to mean something
    assert np.all(fit.p_std / np.abs(THESIS_P) < 0.05)


def test_nrmse_fit():
    y = np.array([0.0, 1.0, 2.0, 3.0])
    assert nrmse_fit(y, y) == pytest.approx(100.0)
    assert nrmse_fit(y, np.full(4, y.mean())) == pytest.approx(0.0)


def test_the_odometrys_error_against_a_truth_gives_its_size_and_correlation_time():
    """odometry_error on a record whose velocity is the truth's plus a Gauss-Markov error of
    known size (0.25 m/s) and correlation time (1.5 s), in a turning body frame."""
    from mpc_landing.trials.identify import StepRecord, odometry_error

    rng = np.random.default_rng(5)
    dt, n = 0.033, 3000
    t = np.arange(n) * dt
    phi = math.exp(-dt / 1.5)
    e = np.zeros((n, 2))
    for k in range(1, n):
        e[k] = phi * e[k - 1] + 0.25 * math.sqrt(1 - phi * phi) * rng.standard_normal(2)
    vt = np.column_stack([np.sin(0.3 * t), np.cos(0.2 * t)])  # m/s, ENU
    yaw = 0.5 * np.sin(0.1 * t)
    vw = vt + e
    c, s = np.cos(yaw), np.sin(yaw)
    vb = np.column_stack([c * vw[:, 0] + s * vw[:, 1], -s * vw[:, 0] + c * vw[:, 1]])
    z = np.zeros(n)
    rec = StepRecord(t, np.array(["level"] * n), np.zeros((n, 4)), np.zeros((n, 2)), vb, z, z,
                     yaw)
    rms, tau = odometry_error(rec, np.column_stack([t, vt]))
    assert rms == pytest.approx(np.sqrt(np.mean(e ** 2)), rel=1e-9)
    assert rms == pytest.approx(0.25, rel=0.2)
    assert tau == pytest.approx(1.5, rel=0.35)
