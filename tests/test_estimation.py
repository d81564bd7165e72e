import math

import numpy as np
import pytest
from filterpy.kalman import predict as fp_predict
from filterpy.kalman import update as fp_update
from scipy.stats import chi2

from mpc_landing.onboard.estimation import (EstimatorSettings, Measurement, PadEstimator,
                                            fix_to_measurement)
from mpc_landing.onboard.kalman import GATE_CHI2, blocks_to_matrix, cv_predict, cv_update
from mpc_landing.units import wrap_angle
from mpc_landing.vision.camera import AR_DRONE2_BOTTOM, Pose
from mpc_landing.messages import PadFix

DT = 1 / 30


def _random_blocks(rng):
    """A random covariance with the filter's structure: the position quartet and the yaw pair
    uncorrelated, each block a random SPD matrix."""
    M = rng.normal(size=(4, 4))
    Pr = M @ M.T + 0.1 * np.eye(4)
    N = rng.normal(size=(2, 2))
    Py = N @ N.T + 0.1 * np.eye(2)
    p = (Pr[0, 0], Pr[0, 1], Pr[1, 1], Pr[0, 2], Pr[0, 3], Pr[1, 2], Pr[1, 3], Pr[2, 2],
         Pr[2, 3], Pr[3, 3], Py[0, 0], Py[0, 1], Py[1, 1])
    return tuple(float(v) for v in p)


def _shrunk(om, var):
    """The turn's yaw rate: the estimate weighted by its significance at 2 sigma."""
    return om * (om ** 2 / (om ** 2 + 4.0 * var))


def test_the_turn_counts_a_yaw_rate_by_its_significance():
    from mpc_landing.onboard.kalman import turn
    dt = 0.1
    assert turn(0.15, 0.0, dt) == pytest.approx((math.cos(0.015), math.sin(0.015)))
    c, s = turn(0.15, 0.027 ** 2, dt)  # S2's turn as the filter sees it: 89 % of it
    assert math.atan2(s, c) / dt == pytest.approx(0.15 * 0.0225 / (0.0225 + 4 * 0.027 ** 2))
    assert math.atan2(s, c) / dt > 0.85 * 0.15
    c, s = turn(-0.04, 0.1 ** 2, dt)  # a yaw rate within its noise: almost no turn
    assert abs(math.atan2(s, c) / dt) < 0.04 * 0.05
    assert turn(0.0, 0.0, dt) == (1.0, 0.0)


def test_predict_agrees_with_filterpy():
    """cv_predict against filterpy's full-matrix predict with F = I + dt E, the velocity block
    the rotation by w dt (w the yaw rate x[5] shrunk by its variance, as known over the
    step), B u, Q."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = tuple(float(v) for v in rng.normal(scale=0.5, size=6))
        p = _random_blocks(rng)
        dt = float(rng.uniform(0.01, 0.2))
        u = tuple(float(v) for v in rng.normal(size=3))
        q = tuple(float(v) for v in rng.uniform(0.001, 0.01, 6))
        F = np.eye(6)
        F[0, 2] = F[1, 3] = F[4, 5] = dt
        th = _shrunk(x[5], blocks_to_matrix(p)[5, 5]) * dt
        F[2:4, 2:4] = [[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]]
        Q = np.zeros((6, 6))
        for i, j in ((0, 2), (1, 3)):
            Q[i, i], Q[i, j], Q[j, i], Q[j, j] = q[0], q[1], q[1], q[2]
        Q[4, 4], Q[4, 5], Q[5, 4], Q[5, 5] = q[3], q[4], q[4], q[5]
        Bu = -dt * np.array([u[0], u[1], 0.0, 0.0, u[2], 0.0])
        xr, Pr = fp_predict(np.array(x), blocks_to_matrix(p), F, Q, u=Bu)
        x1, p1 = cv_predict(x, p, dt, u, q)
        np.testing.assert_allclose(x1, xr, atol=1e-12)
        np.testing.assert_allclose(blocks_to_matrix(p1), Pr, atol=1e-12)


@pytest.mark.parametrize("with_yaw", [False, True])
def test_update_agrees_with_filterpy(with_yaw):
    """cv_update against filterpy's full-matrix update (Joseph form), H selecting r (and psi);
    the NIS against y' S^-1 y."""
    rng = np.random.default_rng(1)
    rows = [0, 1, 4] if with_yaw else [0, 1]
    for _ in range(20):
        x = tuple(float(v) for v in rng.normal(scale=0.5, size=6))
        p = _random_blocks(rng)
        M = rng.normal(size=(2, 2))
        Rr = M @ M.T * 0.1 + 0.01 * np.eye(2)
        z = tuple(float(v) for v in rng.normal(scale=0.5, size=2))
        zp, vp = float(rng.normal(scale=0.3)), float(rng.uniform(0.01, 0.1))
        H = np.eye(6)[rows]
        R = np.zeros((len(rows), len(rows)))
        R[:2, :2] = Rr
        zz = list(z)
        if with_yaw:
            R[2, 2] = vp
            zz.append(zp)
        xr, Pr, y, _, S, _ = fp_update(np.array(x), blocks_to_matrix(p), np.array(zz), R, H,
                                       return_all=True)
        x1, p1, y1, nis = cv_update(x, p, z, (Rr[0, 0], Rr[0, 1], Rr[1, 1]),
                                    zp if with_yaw else None, vp if with_yaw else None)
        np.testing.assert_allclose(x1, xr, atol=1e-12)
        np.testing.assert_allclose(blocks_to_matrix(p1), Pr, atol=1e-10)
        np.testing.assert_allclose(y1, y, atol=1e-12)
        assert nis == pytest.approx(float(y @ np.linalg.solve(S, y)), rel=1e-10)


def test_robot_odometry_update_agrees_with_filterpy():
    """The velocity update (the position update on the r <-> v swapped state)."""
    est = PadEstimator()
    est.prior(0.0, (0.4, -0.2), (0.3, 0.1))
    for k in range(1, 10):
        est.predict(k * DT, (0.1, 0.0), 0.02)
    x0, P0 = est.x, est.P
    R = np.eye(2) * est.settings.robot_odometry_std ** 2
    d = est.update_robot_odometry(est.t, (0.5, 0.0))
    xr, Pr = fp_update(x0, P0, np.array([0.5, 0.0]), R, np.eye(6)[[2, 3]])
    assert d.accepted
    np.testing.assert_allclose(est.x, xr, atol=1e-12)
    np.testing.assert_allclose(est.P, Pr, atol=1e-12)


def _fix(t, r, sigma, rng, psi=None):
    return Measurement(t, r + rng.normal(0, sigma, 2), np.eye(2) * sigma ** 2, psi,
                       None if psi is None else 0.01 ** 2)


def test_tracks_a_constant_velocity_pad():
    rng = np.random.default_rng(1)
    v_pad = np.array([0.5, -0.2])
    est = PadEstimator()
    r0 = np.array([1.0, 0.5])
    for k in range(1, 601):
        t = k * DT
        est.predict(t, (0.0, 0.0), 0.0)
        if k % 2 == 0:  # 15 Hz fixes
            est.update_camera(_fix(t, r0 + v_pad * t, 0.03, rng, psi=0.3))
    truth = np.concatenate([r0 + v_pad * 600 * DT, v_pad])
    err = est.x[:4] - truth
    sd = np.sqrt(np.diag(est.P)[:4])
    assert np.all(np.abs(err) < 4 * sd), (err, sd)
    assert np.linalg.norm(est.x[2:4] - v_pad) < 0.1
    assert est.x[4] == pytest.approx(0.3, abs=0.01)
    assert est.status == "tracking"


@pytest.mark.parametrize("bias_std", [0.0, 0.17])
def test_a_forgotten_velocity_is_unknown_again_and_relearnt(bias_std):
    """forget_velocity (a latency switch: the fixes it was learnt from were cast wrongly): the
    pad's velocity the one given, with the re-initialisation's variance, uncorrelated; the
    position and its variance kept; the next fixes learn the velocity again."""
    rng = np.random.default_rng(3)
    v_pad, r0 = np.array([0.5, -0.2]), np.array([1.0, 0.5])
    est = PadEstimator(EstimatorSettings(odometry_bias_std=bias_std))
    k = 0
    for k in range(1, 301):
        est.predict(k * DT, (0.0, 0.0), 0.0)
        if k % 2 == 0:
            est.update_camera(_fix(k * DT, r0 + v_pad * k * DT, 0.03, rng, psi=0.3))
    x0, P0 = est.x, est.P
    est.forget_velocity((0.1, 0.2))
    x, P = est.x, est.P
    iv = EstimatorSettings().init_velocity_std ** 2
    assert tuple(x[2:4]) == (0.1, 0.2) and np.allclose(np.diag(P)[2:4], iv)
    others = [i for i in range(len(x)) if i not in (2, 3)]
    assert np.all(P[2:4][:, others] == 0.0) and np.all(P[others][:, 2:4] == 0.0)
    np.testing.assert_array_equal(x[others], x0[others])
    np.testing.assert_array_equal(P[np.ix_(others, others)], P0[np.ix_(others, others)])
    for k in range(301, 451):
        est.predict(k * DT, (0.0, 0.0), 0.0)
        if k % 2 == 0:
            est.update_camera(_fix(k * DT, r0 + v_pad * k * DT, 0.03, rng, psi=0.3))
    assert np.linalg.norm(est.x[2:4] - v_pad) < 0.1


def test_a_turning_pad_is_tracked_without_lag():
    """A pad on S2's circle (1.5 m/s, 0.15 rad/s): its velocity turns with the estimated yaw
    rate (the coordinated turn), so the estimate keeps up with it.  As random walks the
    velocity lagged the turn, 0.095 m/s outward here (on S2 0.07 m/s, which held the drone
    8 cm outside the turn)."""
    rng = np.random.default_rng(4)
    speed, om = 1.5, 0.15
    est = PadEstimator()
    cross = []
    for k in range(1, 901):
        t = k * DT
        est.predict(t, (0.0, 0.0), 0.0)
        th = om * t
        if k % 2 == 0:  # 15 Hz fixes of the position and the heading (the drone at yaw 0)
            r = np.array([math.sin(th), 1.0 - math.cos(th)]) * speed / om
            est.update_camera(_fix(t, r, 0.03, rng, psi=wrap_angle(th)))
        if k > 600:  # the last 10 s: the velocity error across the track (+ inward)
            v_true = speed * np.array([math.cos(th), math.sin(th)])
            cross.append((est.x[2:4] - v_true) @ np.array([-math.sin(th), math.cos(th)]))
    assert est.x[5] == pytest.approx(om, abs=0.01)
    assert abs(np.mean(cross)) < 0.01  # no lag (its noise: 0.03 m/s rms)


def test_late_fixes_cost_no_accuracy():
    rng = np.random.default_rng(2)
    fixes = {}
    for k in range(2, 301, 2):
        t = k * DT
        fixes[k] = _fix(t, np.array([0.8 - 0.3 * t, 0.1 * t]), 0.02, rng)
    fixed = EstimatorSettings(pad_accel_std_min=EstimatorSettings().pad_accel_std)
    on_time, late = PadEstimator(fixed), PadEstimator(fixed)  # (a late fix moves the
    # adjustable level's change by its lateness; the replay itself is exact)
    delay = 3  # steps (100 ms)
    for k in range(1, 301 + delay):
        t = k * DT
        vd = (0.3 * math.sin(t), 0.1)
        on_time.predict(t, vd, 0.0)
        late.predict(t, vd, 0.0)
        if k in fixes and k <= 300:
            on_time.update_camera(fixes[k])
        if k - delay in fixes:
            d = late.update_camera(fixes[k - delay])
            assert d.delay == pytest.approx(delay * DT)
    np.testing.assert_allclose(late.x, on_time.x, atol=1e-9)
    np.testing.assert_allclose(late.P, on_time.P, atol=1e-9)


def test_gate_rejects_injected_outliers():
    rng = np.random.default_rng(3)
    gated, open_ = PadEstimator(), PadEstimator(EstimatorSettings(gate=False))
    bad = []
    for k in range(1, 401):
        t = k * DT
        for e in (gated, open_):
            e.predict(t, (0.0, 0.0), 0.0)
        if k % 2 == 0:
            m = _fix(t, np.array([0.2, -0.1]), 0.02, rng)
            if k % 40 == 0:  # an outlier every 1.3 s: 1.5 m off
                m = Measurement(t, m.r + np.array([1.5, 0.0]), m.R_r)
            dg = gated.update_camera(m)
            open_.update_camera(m)
            if k % 40 == 0:
                bad.append(dg)
    assert bad and not any(d.accepted for d in bad)
    assert all(d.nis > GATE_CHI2[2] for d in bad)
    assert np.linalg.norm(gated.x[:2] - [0.2, -0.1]) < 0.02
    assert np.linalg.norm(open_.x[:2] - [0.2, -0.1]) > np.linalg.norm(gated.x[:2] - [0.2, -0.1])


def test_target_lost_after_timeout_and_reacquired_from_three_fixes():
    est = PadEstimator(EstimatorSettings(lost_after=2.0, lost_after_max=2.0))
    rng = np.random.default_rng(4)
    for k in (1, 2):
        est.predict(k * DT, (0, 0), 0)
        d = est.update_camera(_fix(k * DT, np.array([0.5, 0.5]), 0.02, rng))
        assert not d.accepted and d.note == "candidate" and est.status == "searching"
    est.predict(3 * DT, (0, 0), 0)
    d = est.update_camera(_fix(3 * DT, np.array([0.5, 0.5]), 0.02, rng))
    assert d.accepted and d.reinitialised and est.status == "tracking"
    assert d.note == "acquired from 3 fixes"
    for k in range(4, 100):
        est.predict(k * DT, (0, 0), 0)
    assert est.status == "lost"
    for k in (98, 99):
        est.update_camera(_fix(k * DT, np.array([-1.0, 2.0]), 0.02, rng))
    est.predict(100 * DT, (0, 0), 0)
    d = est.update_camera(_fix(100 * DT, np.array([-1.0, 2.0]), 0.02, rng))
    assert d.reinitialised and est.status == "tracking"
    assert np.linalg.norm(est.x[:2] - [-1.0, 2.0]) < 0.1


def test_an_outlier_cannot_start_the_filter():
    """The first fix is an outlier 3 m off: its set disagrees, and the filter starts from
    the next three good fixes instead."""
    est = PadEstimator()
    rng = np.random.default_rng(5)
    truth = np.array([0.4, -0.2])
    for k, r in enumerate([truth + [3.0, 0.0], truth, truth, truth], start=1):
        est.predict(k * DT, (0, 0), 0)
        d = est.update_camera(_fix(k * DT, r, 0.02, rng))
        if k == 3:
            assert not d.accepted and "disagreed" in d.note
    assert est.status == "tracking" and np.linalg.norm(est.x[:2] - truth) < 0.05


def test_a_pair_with_one_bad_fix_cannot_set_the_velocity():
    """S0 seed 309 (two-fix acquisition): the drone flies at 0.7 m/s over a standing pad at
    15 fixes/s, and the second fix of the first pair is 11 cm off.  Two fixes 1/15 s apart
    read that as a 1 m/s pad velocity, and every later fix was gated out.  The third fix of
    the set disagrees, the set drops its oldest, and the next set starts the filter with the
    pad's velocity right to 0.15 m/s; no later fix is refused."""
    dt = 1 / 15
    est = PadEstimator()
    rng = np.random.default_rng(6)
    v_drone = np.array([0.7, -0.4])
    for k in range(1, 20):
        t = k * dt
        est.predict(t, tuple(v_drone), 0.0)
        r = np.array([0.8, 0.3]) - v_drone * t  # pad - drone
        if k == 2:
            r = r + [0.10, 0.05]
        d = est.update_camera(_fix(t, r, 0.01, rng))
        if k == 3:
            assert not d.accepted and "disagreed" in d.note
    assert est.status == "tracking" and d.accepted
    assert np.linalg.norm(est.x[2:4]) < 0.15  # the pad's velocity: 0
    assert not any(x.kind == "camera" and not x.accepted and x.t > 5 * dt
                   for x in est.diagnostics)

    two = PadEstimator(EstimatorSettings(acquire_fixes=2))  # the old rule locks out
    rng = np.random.default_rng(6)
    rejected = 0
    for k in range(1, 12):
        t = k * dt
        two.predict(t, tuple(v_drone), 0.0)
        r = np.array([0.8, 0.3]) - v_drone * t
        if k == 2:
            r = r + [0.10, 0.05]
        rejected += not two.update_camera(_fix(t, r, 0.01, rng)).accepted
    assert rejected == 10  # the candidate, then every fix


def test_no_lock_out_after_a_run_of_rejections():
    """The pad jumps 2 m (the filter had converged elsewhere): every fix is gated out; after
    ``reinit_after`` of them in a row the filter re-acquires and says so."""
    est = PadEstimator(EstimatorSettings(reinit_after=5))
    rng = np.random.default_rng(6)
    k = 0
    for r in [np.array([0.3, 0.3])] * 20 + [np.array([2.3, 0.3])] * 12:
        k += 1
        est.predict(k * DT, (0, 0), 0)
        est.update_camera(_fix(k * DT, r, 0.02, rng))
    notes = [x.note for x in est.diagnostics]
    assert any("re-acquired after 5 rejections" in n for n in notes)
    assert est.status == "tracking" and np.linalg.norm(est.x[:2] - [2.3, 0.3]) < 0.1


def test_a_fix_older_than_the_history_is_refused():
    est = PadEstimator(EstimatorSettings(history=0.5))
    rng = np.random.default_rng(7)
    for k in range(1, 40):
        est.predict(k * DT, (0, 0), 0)
        est.update_camera(_fix(k * DT, np.array([0.2, 0.1]), 0.02, rng))
    before = est.mean
    d = est.update_camera(_fix(39 * DT - 0.7, np.array([1.2, 0.1]), 0.02, rng))
    assert not d.accepted and d.note == "too old" and est.mean == before


def test_nees_and_nis_within_95_percent_bounds():
    """Truth drawn from the filter's own model: a consistent filter has E[NEES] = 6 and
    E[NIS] = dof; averaged over M seeded runs the means fall in the chi^2 95 % bounds.
    (The level fixed: the model's truth is white acceleration, which no manoeuvre shows.)"""
    s = EstimatorSettings(pad_accel_std_min=EstimatorSettings().pad_accel_std)
    M, steps, sigma = 40, 240, 0.03
    nees, nis = [], []
    for run in range(M):
        rng = np.random.default_rng(100 + run)
        est = PadEstimator(s)
        r = np.array([0.5, -0.3])
        v = np.array([0.3, 0.1])
        psi, om = 0.2, 0.0
        run_nis = []
        for k in range(1, steps + 1):
            vd_true = np.array([0.2 * math.sin(0.5 * k * DT), 0.1])
            rd_true = 0.05
            # truth propagates exactly as the filter's model
            a = rng.normal(0, s.pad_accel_std, 2)
            al = rng.normal(0, s.pad_yaw_accel_std)
            r = r + DT * (v - vd_true) + 0.5 * DT * DT * a
            v = v + DT * a
            psi = psi + DT * (om - rd_true) + 0.5 * DT * DT * al
            om = om + DT * al
            vd_meas = vd_true + rng.normal(0, s.odometry_velocity_std, 2)
            rd_meas = rd_true + rng.normal(0, s.odometry_yaw_rate_std)
            est.predict(k * DT, vd_meas, rd_meas)
            m = Measurement(k * DT, r + rng.normal(0, sigma, 2), np.eye(2) * sigma ** 2,
                            psi + rng.normal(0, 0.02), 0.02 ** 2)
            d = est.update_camera(m)
            if k > 30 and not d.reinitialised:
                run_nis.append(d.nis)
        e = np.array([r[0], r[1], v[0], v[1], psi, om]) - est.x
        nees.append(float(e @ np.linalg.solve(est.P, e)))
        nis.extend(run_nis)
    lo, hi = chi2.ppf([0.025, 0.975], M * 6) / M
    assert lo < np.mean(nees) < hi, np.mean(nees)
    n = len(nis)
    lo, hi = chi2.ppf([0.025, 0.975], n * 3) / n
    assert lo < np.mean(nis) < hi, np.mean(nis)


def test_fix_to_measurement_inverts_the_camera():
    cam = AR_DRONE2_BOTTOM
    r_true = np.array([0.3, -0.2])
    pose = Pose(0, 0, 1.5, 0.05, -0.03, 0.7)
    px, _ = cam.ground_to_pixel([r_true], pose)
    fix = PadFix(1.0, px[0], 0.4, np.eye(2) * 0.5, 0.01, ("ring",), "blob")
    m = fix_to_measurement(fix, cam, 1.5, 0.05, -0.03, 0.7)
    np.testing.assert_allclose(m.r, r_true, atol=1e-9)
    assert m.psi == 0.4 and m.t == 1.0
    # about (0.7 px at 1.5 m / 700 px) per axis
    assert 0.5e-3 < math.sqrt(m.R_r[0][0]) < 20e-3
    # the covariance, from a Jacobian by central differences of the vectorised ray cast
    h = 1e-3
    g = [cam.pixel_to_ground([px[0] + d], pose)[0] for d in ([h, 0], [-h, 0], [0, h], [0, -h])]
    J = np.column_stack([g[0] - g[1], g[2] - g[3]]) / (2 * h)
    R = J @ (np.eye(2) * 0.5 + np.eye(2) * 0.25) @ J.T + np.eye(2) * (1.5 * 0.005) ** 2 \
        + np.outer(r_true, r_true) * (0.02 / 1.5) ** 2
    np.testing.assert_allclose(m.R_r, R, rtol=1e-4)


def test_predict_refuses_time_going_back():
    est = PadEstimator()
    est.predict(1.0, (0, 0), 0)
    with pytest.raises(ValueError, match="backwards"):
        est.predict(0.5, (0, 0), 0)


def test_lost_when_the_prediction_is_too_uncertain_not_after_a_fixed_time():
    """Without fixes the filter predicts on odometry: with the robot reporting its velocity the
    estimate stays good past lost_after (not lost); without, its sigma grows past lost_std."""
    def run(odometry):
        est = PadEstimator(EstimatorSettings(lost_after=1.0, lost_std=0.25, lost_after_max=6.0))
        rng = np.random.default_rng(8)
        for k in range(1, 31):
            est.predict(k * DT, (0, 0), 0)
            est.update_camera(_fix(k * DT, np.array([0.3, 0.2]), 0.02, rng))
        states = []
        for k in range(31, 31 + 150):  # 5 s without fixes
            est.predict(k * DT, (0, 0), 0)
            if odometry and k % 3 == 0:
                est.update_robot_odometry(k * DT, (0.0, 0.0))
            states.append(est.status)
        return states

    with_odo, without = run(True), run(False)
    assert all(s == "tracking" for s in with_odo)
    first_lost = without.index("lost") * DT
    assert 1.0 < first_lost < 5.0


def test_measurements_out_of_order_agree_with_a_filter_fed_in_time_order():
    """Camera fixes and robot odometry arriving in any order within the history give the
    estimate of filterpy's full-matrix filter fed every measurement in time order.  (Before,
    a late odometry message replayed from a record that did not hold the camera fixes fused
    since, and dropped them: with an on-time camera most fixes were lost.)"""
    s = EstimatorSettings(gate=False, pad_accel_std_min=EstimatorSettings().pad_accel_std)
    rng = np.random.default_rng(4)
    est = PadEstimator(s)
    for t in (0.0, DT, 2 * DT):  # acquired from three fixes on time; the reference starts here
        est.predict(t, (0.0, 0.0), 0.0)
        est.update_camera(Measurement(t, (0.6, -0.3), np.eye(2) * 0.02 ** 2))
    assert est.status == "tracking"
    x_ref, P_ref = est.x, est.P
    steps = 200
    odo = [(float(rng.uniform(0, 1)), float(rng.uniform(-1, 1))) for _ in range(steps + 1)]
    arrivals = {}  # step of arrival -> [(kind, step of the measurement, value)]
    for k in range(3, steps + 1):
        t = k * DT
        if k % 2 == 0:  # camera at 15 Hz, 0 to 4 steps late
            z = (0.6 - 0.3 * t + rng.normal(0, 0.02), -0.3 + 0.1 * t + rng.normal(0, 0.02))
            arrivals.setdefault(k + int(rng.integers(0, 5)), []).append(("camera", k, z))
        if k % 3 == 0:  # robot odometry at 10 Hz, 3 to 6 steps late
            v = (0.2 + rng.normal(0, 0.05), 0.1 + rng.normal(0, 0.05))
            arrivals.setdefault(k + int(rng.integers(3, 7)), []).append(("odometry", k, v))
    by_time = {}
    for msgs in arrivals.values():
        for kind, k, z in msgs:
            by_time.setdefault(k, []).append((kind, z))
    R_cam = np.eye(2) * 0.02 ** 2
    q_a, q_y = s.pad_accel_std ** 2, s.pad_yaw_accel_std ** 2
    g = np.array([0.5 * DT * DT, DT])
    Q = np.zeros((6, 6))
    for i, j in ((0, 2), (1, 3)):
        Q[np.ix_([i, j], [i, j])] = np.outer(g, g) * q_a
        Q[i, i] += (DT * s.odometry_velocity_std) ** 2
    Q[np.ix_([4, 5], [4, 5])] = np.outer(g, g) * q_y
    Q[4, 4] += (DT * s.odometry_yaw_rate_std) ** 2
    F = np.eye(6)
    F[0, 2] = F[1, 3] = F[4, 5] = DT
    late = 0
    for k in range(3, steps + 7):
        t = k * DT
        u = odo[k] if k <= steps else (0.0, 0.0)
        est.predict(t, u, 0.0)
        for kind, km, z in arrivals.get(k, ()):
            late += km != k
            m_t = km * DT
            if kind == "camera":
                est.update_camera(Measurement(m_t, z, R_cam))
            else:
                est.update_robot_odometry(m_t, z)
        # the reference, in time order
        x_ref, P_ref = fp_predict(x_ref, P_ref, F, Q,
                                  u=-DT * np.array([u[0], u[1], 0.0, 0.0, 0.0, 0.0]))
        for kind, z in by_time.get(k, ()):
            rows, R = ([0, 1], R_cam) if kind == "camera" else \
                ([2, 3], np.eye(2) * s.robot_odometry_std ** 2)
            x_ref, P_ref = fp_update(x_ref, P_ref, np.array(z), R, np.eye(6)[rows])
    assert late > 100
    np.testing.assert_allclose(est.x, x_ref, atol=1e-9)
    np.testing.assert_allclose(est.P, P_ref, atol=1e-9)


def _level_after(accel, seconds=6.0, odometry_jump=None):
    """The adjustable level after a pad accelerating at ``accel`` (m/s^2, along x) seen by
    camera fixes at 15 Hz and the robot's odometry at 10 Hz (optionally jumping by
    ``odometry_jump`` m/s at the end)."""
    est = PadEstimator()
    rng = np.random.default_rng(4)
    v0 = 0.5
    for k in range(1, int(seconds / DT) + 1):
        t = k * DT
        est.predict(t, (0.0, 0.0), 0.0)
        pos = (1.0 + v0 * t + 0.5 * accel * t * t, 0.2)
        if k % 2 == 0:
            est.update_camera(Measurement(t, np.array(pos) + rng.normal(0, 0.01, 2),
                                          np.eye(2) * 1e-4))
        if k % 3 == 0:
            est.update_robot_odometry(t, (v0 + accel * t + rng.normal(0, 0.02), 0.0))
    if odometry_jump is not None:
        est.update_robot_odometry(seconds, (v0 + accel * seconds + odometry_jump, 0.0))
    return est._accel_std


def test_the_process_noise_follows_the_pads_acceleration():
    """Bar-Shalom's adjustable level: a pad driving straight is predicted with the least
    white acceleration, one accelerating at a with manoeuvre_gain x a (clipped), and a robot
    odometry the gate refuses (a manoeuvre) puts the level at its most."""
    s = EstimatorSettings()
    assert _level_after(0.0) == pytest.approx(s.pad_accel_std_min)
    # 0.12 m/s^2: the estimated velocity's change over the 1 s window, within its noise
    assert _level_after(0.12) == pytest.approx(s.manoeuvre_gain * 0.12, rel=0.25)
    assert _level_after(1.0) == s.pad_accel_std
    assert _level_after(0.0, odometry_jump=1.0) == s.pad_accel_std
    with pytest.raises(ValueError, match="pad_accel_std_min"):
        EstimatorSettings(pad_accel_std_min=0.6)


# --- the filter with the odometry's correlated velocity error (issue 32) -----------------
def _random_cov8(rng):
    M = rng.normal(size=(8, 8))
    P = M @ M.T + 0.1 * np.eye(8)
    return P


def test_biased_predict_agrees_with_filterpy():
    """cvb_predict against filterpy's predict with r' = v + b - u, v' = R(omega dt) v and
    b' = phi b."""
    from mpc_landing.onboard.kalman import cvb_predict
    rng = np.random.default_rng(2)
    for _ in range(20):
        x = tuple(float(v) for v in rng.normal(scale=0.5, size=8))
        P = _random_cov8(rng)
        dt = float(rng.uniform(0.01, 0.2))
        u = tuple(float(v) for v in rng.normal(size=3))
        q = tuple(float(v) for v in rng.uniform(0.001, 0.01, 6))
        phi, qbb = math.exp(-dt / 2.0), float(rng.uniform(0.001, 0.01))
        F = np.eye(8)
        F[0, 2] = F[1, 3] = F[0, 6] = F[1, 7] = F[4, 5] = dt
        F[6, 6] = F[7, 7] = phi
        th = _shrunk(x[5], P[5, 5]) * dt
        F[2:4, 2:4] = [[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]]
        Q = np.zeros((8, 8))
        for i, j in ((0, 2), (1, 3)):
            Q[i, i], Q[i, j], Q[j, i], Q[j, j] = q[0], q[1], q[1], q[2]
        Q[4, 4], Q[4, 5], Q[5, 4], Q[5, 5] = q[3], q[4], q[4], q[5]
        Q[6, 6] = Q[7, 7] = qbb
        Bu = -dt * np.array([u[0], u[1], 0.0, 0.0, u[2], 0.0, 0.0, 0.0])
        xr, Pr = fp_predict(np.array(x), P, F, Q, u=Bu)
        x1, P1 = cvb_predict(x, P, dt, u, (*q, phi, qbb))
        np.testing.assert_allclose(x1, xr, atol=1e-12)
        np.testing.assert_allclose(P1, Pr, atol=1e-12)


@pytest.mark.parametrize("kind", ["position", "position+yaw", "velocity"])
def test_biased_updates_agree_with_filterpy(kind):
    from mpc_landing.onboard.kalman import cvb_update, cvb_update_velocity
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = tuple(float(v) for v in rng.normal(scale=0.5, size=8))
        P = _random_cov8(rng)
        z = tuple(float(v) for v in rng.normal(scale=0.5, size=2))
        if kind == "velocity":
            var = float(rng.uniform(0.001, 0.01))
            rows, R = [2, 3], np.eye(2) * var
            x1, P1, y1, nis = cvb_update_velocity(x, P, z, var)
            zz = list(z)
        else:
            M = rng.normal(size=(2, 2))
            Rr = M @ M.T * 0.1 + 0.01 * np.eye(2)
            yaw = kind.endswith("yaw")
            zp, vp = float(rng.normal(scale=0.3)), float(rng.uniform(0.01, 0.1))
            rows = [0, 1, 4] if yaw else [0, 1]
            R = np.zeros((len(rows), len(rows)))
            R[:2, :2] = Rr
            zz = list(z) + ([zp] if yaw else [])
            if yaw:
                R[2, 2] = vp
            x1, P1, y1, nis = cvb_update(x, P, z, (Rr[0, 0], Rr[0, 1], Rr[1, 1]),
                                         zp if yaw else None, vp if yaw else None)
        xr, Pr, y, _, S, _ = fp_update(np.array(x), P, np.array(zz), R, np.eye(8)[rows],
                                       return_all=True)
        if kind.endswith("yaw"):  # (the filter wraps psi; these stay inside [-pi, pi))
            assert abs(xr[4]) < math.pi
        np.testing.assert_allclose(x1, xr, atol=1e-12)
        np.testing.assert_allclose(P1, Pr, atol=1e-10)
        np.testing.assert_allclose(y1, y, atol=1e-12)
        assert nis == pytest.approx(float(y @ np.linalg.solve(S, y)), rel=1e-10)


def _biased_flight(settings, seed, n=900):
    """A standing pad (the robot reports 0 m/s at 10 Hz), the drone's odometry off its true
    velocity by a Gauss-Markov error (0.25 m/s, 2 s), 15 Hz fixes of 3 cm: per step the
    position error, its covariance, and the odometry's error."""
    rng = np.random.default_rng(seed)
    est = PadEstimator(settings)
    r = np.array([0.8, -0.4])
    est.prior(0.0, r, r_std=0.3)
    b, phi = np.zeros(2), math.exp(-DT / 2.0)
    out = []
    for k in range(1, n + 1):
        t = k * DT
        v_true = 0.3 * np.array([math.sin(0.7 * t), math.cos(0.5 * t)])
        b = phi * b + 0.25 * math.sqrt(1 - phi * phi) * rng.standard_normal(2)
        r = r - DT * v_true
        est.predict(t, v_true + b, 0.0)
        if k % 2 == 0:
            est.update_camera(_fix(t, r, 0.03, rng))
        if k % 3 == 0:
            est.update_robot_odometry(t, rng.normal(0.0, 0.02, 2))
        if k > 150:
            e = est.x[:2] - r
            out.append((float(e @ np.linalg.solve(est.P[:2, :2], e)), b.copy(),
                        est.x[6:8].copy() if est.biased else None))
    return out


def test_the_odometrys_correlated_error_as_states_keeps_the_filter_consistent():
    """Against a Gauss-Markov odometry error (PX4 SIH's EKF, issue 32) the plain filter's
    position NEES is far above its 2 degrees of freedom; with the error as states it is near
    2 and the states follow the error (an independent check: the simulated error itself)."""
    plain = [e[0] for s in range(3) for e in _biased_flight(EstimatorSettings(), s)]
    rows = [e for s in range(3) for e in _biased_flight(
        EstimatorSettings(odometry_bias_std=0.25, odometry_bias_tau=2.0), s)]
    nees = np.mean([e[0] for e in rows])
    assert np.mean(plain) > 5.0, np.mean(plain)
    assert 1.2 < nees < 3.0, nees
    b = np.array([e[1] for e in rows])
    be = np.array([e[2] for e in rows])
    assert np.sqrt(np.mean((be - b) ** 2)) < 0.5 * np.sqrt(np.mean(b ** 2))


def test_the_biased_filter_has_eight_states_and_the_odometrys_view_of_the_pad():
    est = PadEstimator(EstimatorSettings(odometry_bias_std=0.2))
    assert est.biased and est.x.shape == (8,) and est.P.shape == (8, 8)
    est.prior(0.0, (0.5, 0.0), (0.1, 0.0))
    est.mean = est.mean[:6] + (0.05, -0.02)
    assert est.apparent_velocity == pytest.approx((0.15, -0.02))
    assert PadEstimator().apparent_velocity == (0.0, 0.0)
    with pytest.raises(ValueError, match="odometry_bias_tau"):
        EstimatorSettings(odometry_bias_std=0.2, odometry_bias_tau=0.0)


def test_a_fix_is_as_uncertain_as_the_vehicles_attitude():
    # PX4 1.17 SIH's attitude 0.02-0.03 rad off SITL's truth (the AR.Drone's assumed 0.005):
    # at 2.5 m a fix is off by ~6 cm, which the filter must expect, not gate out
    from mpc_landing.messages import PadFix
    from mpc_landing.onboard.lander import Lander, LanderSettings
    from mpc_landing.model import VehicleModel
    from mpc_landing.vision.camera import AR_DRONE2_BOTTOM

    cam = AR_DRONE2_BOTTOM
    fix = PadFix(0.0, np.array([cam.cx, cam.cy]), None, np.eye(2) * 0.5, None, ("ring",), "t")
    tight = fix_to_measurement(fix, cam, 2.5, 0.0, 0.0, 0.0)
    loose = fix_to_measurement(fix, cam, 2.5, 0.0, 0.0, 0.0, attitude_std=0.025)
    # (the attitude's share: (height x std)^2 per axis, the rest unchanged)
    assert loose.R_r[0][0] - tight.R_r[0][0] == pytest.approx((2.5 * 0.025) ** 2 - (2.5 * 0.005) ** 2)
    # and the lander casts its fixes with its model's
    model = VehicleModel("quad", (0.17, 0.83, -0.0055, 0.99), attitude_std=0.025)
    lander = Lander(LanderSettings(model=model, pad_height=0.0))
    got = []
    lander.estimator.update_camera = lambda m: got.append(m)
    from mpc_landing.messages import Navdata, Sensors
    nav = Navdata(0.0, 0.0, 0.0, 0.0, (0.0, 0.0), 0.0, 2.5)
    lander.track(0.0, Sensors(0.0, nav, (fix,)))
    assert got and got[0].R_r[0][0] == pytest.approx(loose.R_r[0][0])
