import math

import numpy as np
import pytest

from mpc_landing.control.mpc import (LandingMPC, LandingReference, LandingState, MPCSettings,
                                     default_blocks)
from mpc_landing.control.mpc_qp import lq_gains
from mpc_landing.control.tuning import dlqr
from mpc_landing.model import x_axis_model


def test_first_move_equals_lq_without_active_constraints():
    N = 40
    s = MPCSettings(horizon=N * 0.033, blocks=(1,) * N, tilt_max=0.5, vz_max=2.0,
                    yaw_rate_max=6.0)
    mpc = LandingMPC(s)
    state = LandingState(tilt=(0.01, -0.02), velocity_body=(0.1, 0.2),
                         rel_position=(0.1, -0.07), height=1.5, vz=0.1, yaw_rate=0.2,
                         yaw_offset=0.3)
    ref = LandingReference(height=1.2, fov=False, cone=False)
    u = np.array(mpc.step(0.0, state, ref), dtype=float)
    x0 = mpc.frame_state(state)
    xr = np.zeros(10)
    xr[7] = 1.2
    # Reference LQ gains from python-control, axis by axis (independent of lq_gains).
    m = x_axis_model()
    Kx, _, _ = dlqr(m.F, m.G, np.diag([s.q_tilt, s.q_vel, s.q_pos]), [[s.r_tilt]])
    assert u[0] == pytest.approx(float((-Kx @ x0[:3])[0]), rel=1e-6)
    K_all, _ = lq_gains(s, mpc.F, mpc.G)
    np.testing.assert_allclose(u, -K_all @ (x0 - xr), rtol=1e-6)
    assert mpc.diagnostics.ok and not mpc.diagnostics.fallback


def test_tilt_limit_is_respected_and_a_far_pad_saturates():
    mpc = LandingMPC(MPCSettings())
    cmd = mpc.step(0.0, LandingState(rel_position=(5.0, -5.0), height=2.0),
                   LandingReference(height=2.0, fov=False, cone=False))
    lim = math.radians(12.0)
    assert abs(cmd.pitch) <= lim + 1e-12 and abs(cmd.roll) <= lim + 1e-12
    assert cmd.pitch == pytest.approx(-lim)  # pad behind: nose up, full tilt
    assert cmd.roll == pytest.approx(-lim)  # pad to the left (+y): right side up


def test_field_of_view_and_cone_are_softened_not_infeasible():
    mpc = LandingMPC(MPCSettings())
    # 1 m off at 0.5 m height: the FOV (0.21 m) and the cone (0.35 m) are violated now.
    cmd = mpc.step(0.0, LandingState(rel_position=(1.0, 0.0), height=0.5),
                   LandingReference(height=0.2))
    d = mpc.diagnostics
    assert d.ok and d.slack_fov > 0.3 and d.slack_cone > 0.3
    assert cmd.vz > 0  # it climbs to bring the pad back into view instead of descending


def test_descent_waits_for_the_horizontal_error():
    mpc = LandingMPC(MPCSettings())
    ref = LandingReference(height=0.3)
    vz = [mpc.step(0.0, LandingState(rel_position=(e, 0.0), height=1.0), ref).vz
          for e in (0.0, 0.5, 0.6)]
    # Over the pad it descends at the limit; near the cone's edge (0.1 + 0.5 h = 0.6 m at
    # 1 m) it slows, and at the edge it holds its height until the error has shrunk.
    assert vz[0] == pytest.approx(-0.7)
    assert vz[0] < vz[1] - 0.1
    assert abs(vz[2]) < 0.05


def test_moving_pad_is_followed_with_feed_forward():
    mpc = LandingMPC(MPCSettings())
    ref = LandingReference(height=1.0, fov=False, cone=False)
    # Drone over the pad, moving with it at 1 m/s at the steady tilt: keep that tilt.
    kx, _ = mpc.steady_tilt_per_speed()
    state = LandingState(tilt=(kx * 1.0, 0.0), velocity_body=(1.0, 0.0), height=1.0,
                         pad_velocity=(1.0, 0.0))
    cmd = mpc.step(0.0, state, ref)
    assert cmd.pitch == pytest.approx(kx * 1.0, abs=2e-3)


def test_yaw_frame():
    mpc = LandingMPC(MPCSettings())
    # Pad 1 m north of a drone facing north: the pad is straight ahead in the body frame.
    st = LandingState(rel_position=(0.0, -1.0), yaw=math.pi / 2, height=2.0)
    x = mpc.frame_state(st)
    assert x[2] == pytest.approx(-1.0) and x[5] == pytest.approx(0.0, abs=1e-12)
    cmd = mpc.step(0.0, st, LandingReference(height=2.0, fov=False, cone=False))
    assert cmd.pitch > 0 and abs(cmd.roll) < 1e-6


def test_delay_compensation_uses_the_commands_in_flight():
    s = MPCSettings(command_delay=0.1)
    assert s.delay_steps == 3
    mpc = LandingMPC(s)
    ref = LandingReference(height=1.0, fov=False, cone=False)
    st = LandingState(rel_position=(1.0, 0.0), height=1.0)
    assert np.all(mpc.pending == 0.0) and mpc.pending.shape == (3, 4)
    u1 = mpc.step(0.0, st, ref)
    u2 = mpc.step(0.033, st, ref)
    assert mpc.pending[-2][0] == pytest.approx(u1.pitch)
    assert mpc.pending[-1][0] == pytest.approx(u2.pitch) and np.all(mpc.pending[0] == 0.0)


def test_default_blocks_cover_the_horizon():
    b = default_blocks(121)
    assert sum(b) == 121 and b[:3] == (1, 1, 2)


@pytest.mark.parametrize("field, kw", [("tilt_max", dict(tilt_max=0.0)),
                                       ("horizon", dict(horizon=0.0)),
                                       ("q_pos", dict(q_pos=-1.0)),
                                       ("r_tilt", dict(r_tilt=0.0)),
                                       ("blocks", dict(blocks=(1, 2)))])
def test_infeasible_settings_name_the_field(field, kw):
    with pytest.raises(ValueError, match=field):
        MPCSettings(**kw)


def test_turning_pad_is_anticipated():
    mpc = LandingMPC(MPCSettings())
    ref = LandingReference(height=1.0, fov=False, cone=False)
    kx, _ = mpc.steady_tilt_per_speed()
    base = dict(tilt=(kx, 0.0), velocity_body=(1.0, 0.0), height=1.0, pad_velocity=(1.0, 0.0))
    straight = mpc.step(0.0, LandingState(**base), ref)
    left = mpc.step(0.0, LandingState(**base, pad_yaw_rate=0.3), ref)
    # The pad curves towards +y (left): the drone rolls left (REP-103 roll < 0) ahead of it.
    assert abs(straight.roll) < 1e-6
    assert left.roll < -1e-3
    assert left.yaw_rate > 0.05  # and turns with it


def test_air_velocity_shifts_the_hover_tilt_to_the_closed_form():
    """Hovering still over the pad in a steady wind w (body x): the drag's steady state
    0 = F10 tilt + (1 - F11) w gives the tilt; the MPC told the wind commands it at once."""
    mpc = LandingMPC(MPCSettings(command_delay=0.0))
    F = mpc.F
    w = 0.8
    hold = -(1.0 - F[1, 1]) * w / F[1, 0]
    st = LandingState(tilt=(hold, 0.0), height=1.0, wind=(w, 0.0))
    cmd = mpc.step(0.0, st, LandingReference(height=1.0, fov=False, cone=False))
    assert cmd.pitch == pytest.approx(hold, rel=1e-3)
    # rotated into the body frame: the same wind seen by a drone facing +y is on its -y axis
    st = LandingState(tilt=(0.0, -hold * F[1, 0] / F[4, 3]), height=1.0, wind=(w, 0.0),
                      yaw=math.pi / 2)
    assert mpc.step(0.0, st, LandingReference(height=1.0, fov=False, cone=False)).pitch \
        == pytest.approx(0.0, abs=1e-6)


def test_offset_free_in_steady_wind_on_the_truth_plant():
    """Closed loop on the truth plant in a 1 m/s wind: with the wind known the position error
    goes to zero; without it the MPC keeps an offset."""
    from mpc_landing.world.plant import PlantConfig, TruthPlant

    def hover(wind_known):
        plant = TruthPlant(PlantConfig(wind_mean=(1.0, 0.0)), position=(0.0, 0.0, 1.35))
        mpc = LandingMPC(MPCSettings(command_delay=0.0))
        for _ in range(900):
            s = plant.state
            st = LandingState(tilt=(s.pitch, s.roll), velocity_body=s.velocity_body,
                              rel_position=s.position[:2], yaw=s.yaw, height=1.0,
                              wind=(1.0, 0.0) if wind_known else (0.0, 0.0))
            plant.step(mpc.step(0.0, st, LandingReference(height=1.0, fov=False, cone=False)))
        return plant.state.position[0]

    assert abs(hover(True)) < 1e-3
    assert abs(hover(False)) > 0.01


def test_on_a_steady_turn_the_first_move_is_the_inverted_model_reference():
    """Drone on the reference of a pad turning at w: the zero-cost plan exists (no blocking,
    no constraint), so the first move is the closed-form command that keeps it there:
    tilt(k) = (v(k+1) - F11 v(k)) / F10 and u(0) = (tilt(1) - F00 tilt(0)) / G0."""
    N = 40
    mpc = LandingMPC(MPCSettings(horizon=N * 0.033, blocks=(1,) * N, command_delay=0.0))
    F, G, Ts = mpc.F, mpc.G, 0.033
    v, w = 1.2, 0.3
    vx = [v * math.cos(w * Ts * k) for k in range(3)]
    vy = [v * math.sin(w * Ts * k) for k in range(3)]

    def tilt(i0, vs, k):
        return (vs[k + 1] - F[i0 + 1, i0 + 1] * vs[k]) / F[i0 + 1, i0]

    def u0(i0, vs, j):
        return (tilt(i0, vs, 1) - F[i0, i0] * tilt(i0, vs, 0)) / G[i0, j]

    st = LandingState(tilt=(tilt(0, vx, 0), tilt(3, vy, 0)), velocity_body=(v, 0.0),
                      height=1.0, yaw_rate=w, pad_velocity=(v, 0.0), pad_yaw_rate=w)
    cmd = mpc.step(0.0, st, LandingReference(height=1.0, fov=False, cone=False))
    assert cmd.pitch == pytest.approx(u0(0, vx, 0), abs=1e-5)
    assert cmd.roll == pytest.approx(u0(3, vy, 1), abs=1e-5)
    assert cmd.yaw_rate == pytest.approx(w, abs=1e-5)


@pytest.mark.parametrize("case, gain", [("far pad", 1.0), ("pad out of view, low", 1.0),
                                        ("descent in the cone", 1.0), ("far pad", 0.8)])
def test_qp_solution_is_optimal_for_the_qp_as_posed(case, gain):
    """The solver gets the least-distance form of the QP (mpc_qp: H = R'R, z = R^-1 y); its
    solution must solve the QP as posed, min 1/2 z'Hz + g'z s.t. A z <= uba, lbx <= z <= ubx:
    feasible, and the KKT conditions hold with multipliers >= 0 on the binding rows (found by
    scipy's NNLS), which for a convex QP certifies the optimum."""
    from scipy.optimize import nnls

    from mpc_landing.control.mpc_qp import _problem

    p = _problem(MPCSettings(command_delay=0.1))
    x0 = {"far pad": [0.0, 0.0, -3.0, 0.0, 0.0, 2.0, 0.0, 1.5, 0.0, 0.2],
          "pad out of view, low": [0.05, 0.3, 0.4, 0.0, -0.2, -0.3, -0.2, 0.5, 0.0, 0.0],
          "descent in the cone": [0.0, 0.1, 0.15, 0.0, 0.0, -0.1, -0.3, 0.6, 0.0, 0.0]}[case]
    args = [np.array(x0, dtype=float), np.tile([0.02, -0.01, -0.1, 0.0], 3),
            np.array([0.5, 0.1]), np.array([0.05]), np.array([0.2]), np.array([0.1]),
            np.array([1.0, 1.0]), np.array([0.1, 0.9]), np.array([0.1]), np.array([gain])]
    z = np.array(p.function(*args, np.zeros(p._n))[0]).ravel()
    g, uba, lbx, ubx = (np.array(v).ravel() for v in p.qp_data(*args))
    s = MPCSettings()  # (the tilt's bounds scale with the gain, the others' do not)
    np.testing.assert_allclose(ubx[:4], [gain * s.tilt_max, gain * s.tilt_max, s.vz_max,
                                         s.yaw_rate_max], rtol=1e-15)
    np.testing.assert_array_equal(lbx[:-2], -ubx[:-2])
    n = len(z)
    lo, hi = np.isfinite(lbx), np.isfinite(ubx)
    C = np.vstack([p._A, -np.eye(n)[lo], np.eye(n)[hi]])  # C z <= d
    d = np.concatenate([uba, -lbx[lo], ubx[hi]])
    assert np.all(C @ z <= d + 1e-8)
    binding = np.abs(C @ z - d) <= 1e-7
    assert binding[:len(uba)].any() and binding[len(uba):].any()  # rows and bounds bind
    grad = p.H @ z + g
    lam, res = nnls(C[binding].T, -grad)  # H z + g + C_b' lam = 0, lam >= 0
    assert res <= 1e-7 * np.linalg.norm(grad)


def test_the_references_cone_radius_moves_only_the_cone_rows():
    """The cone's radius at the pad is a parameter (the sequencer narrows it in FINAL): it
    shifts the bounds of the cone rows by exactly its change and leaves the FOV rows; None is
    the settings' radius; a narrower cone over an offset drone slows the sink."""
    from mpc_landing.control.mpc_qp import _problem

    s = MPCSettings(command_delay=0.1)
    p = _problem(s)
    args = [np.array([0.0, 0.1, 0.1, 0.0, 0.0, -0.05, -0.5, 0.15, 0.0, 0.0]),
            np.tile([0.0, 0.0, -0.5, 0.0], 3), np.array([0.5, 0.0]), np.array([0.0]),
            np.array([-1.0]), np.array([0.0]), np.array([1.0, 1.0]), np.array([0.0, 0.5])]
    wide, narrow = (np.array(p.qp_data(*args, np.array([r]), np.ones(1))[1]).ravel()
                    for r in (0.1, 0.03))
    cone = p._A[:, -1] != 0  # (the rows of the cone's slack)
    np.testing.assert_allclose(wide[cone] - narrow[cone], 0.07, atol=1e-12)
    np.testing.assert_array_equal(wide[~cone], narrow[~cone])
    state = LandingState(tilt=(0.0, 0.0), velocity_body=(0.6, 0.0), rel_position=(0.1, -0.05),
                         height=0.15, vz=-0.5, pad_velocity=(0.5, 0.0))
    sinks = {r: LandingMPC(s).step(0.0, state, LandingReference(-1.0, 0.0, False, True, r)).vz
             for r in (None, 0.1, 0.03)}
    assert sinks[None] == sinks[0.1] and sinks[0.03] > sinks[0.1] + 0.05


def test_qpoases_gets_the_qp_as_posed_and_agrees_with_daqp():
    """daqp is handed the least-distance form, the other solvers the QP as posed: the two
    paths of mpc_qp, solved by two independent solvers, agree on a constrained case."""
    state = LandingState(tilt=(0.02, -0.01), velocity_body=(0.3, -0.2),
                         rel_position=(0.4, -0.3), height=0.5, vz=-0.2)
    ref = LandingReference(height=0.2)
    cmds = [LandingMPC(MPCSettings(command_delay=0.1, qp_solver=qp)).step(0.0, state, ref)
            for qp in ("daqp", "qpoases")]
    np.testing.assert_allclose(cmds[0], cmds[1], atol=1e-7)


def _fly_gain(plant_gain: float, told: float, steps: int = 120, start=(0.08, -0.05),
              tilt_max: float = MPCSettings().tilt_max):
    """The MPC over the noise-free truth plant (0.1 s command delay, 0.3 m/s wind), the state
    from the plant's truth: per step the body velocity and the commanded tilt."""
    from mpc_landing.world.plant import PlantConfig, TruthPlant

    plant = TruthPlant(PlantConfig(command_delay=0.1, gain_mismatch=plant_gain,
                                   wind_mean=(0.0, 0.3), tilt_max=tilt_max),
                       position=(*start, 1.2))
    mpc = LandingMPC(MPCSettings(command_delay=0.1, tilt_max=tilt_max))
    ref = LandingReference(height=1.0, fov=False, cone=False)
    nav, out = plant.measure(), []
    for k in range(steps):
        x, y, z = plant.position
        cmd = mpc.step(k * 0.033, LandingState((nav.pitch, nav.roll), nav.velocity_body,
                                               (x, y), nav.yaw, nav.vz, z, wind=(0.0, 0.3),
                                               gain=told), ref)
        out.append((*nav.velocity_body, cmd.pitch, cmd.roll))
        nav = plant.step(cmd)
    return np.array(out)


def test_a_known_gain_scales_the_tilt_and_leaves_the_flight():
    """LandingState.gain k: the model's tilt is the airframe's times k, exact for a plant of
    gain k.  Told its plant's gain, the MPC flies a plant of gain 0.8 or 1.2 as it flies the
    identified one: the same velocities, every tilt command divided by k (no limit reached).
    Told nothing, it flies the 0.8 plant differently."""
    nominal = _fly_gain(1.0, 1.0)
    assert np.abs(nominal[:, 2:]).max() < 0.15  # (below the 12 deg limit throughout)
    for k in (0.8, 1.2):
        known = _fly_gain(k, k)
        np.testing.assert_allclose(known[:, :2], nominal[:, :2], atol=1e-9)
        np.testing.assert_allclose(known[:, 2:], nominal[:, 2:] / k, atol=1e-9)
    unknown = _fly_gain(0.8, 1.0)
    assert np.abs(unknown[:, :2] - nominal[:, :2]).max() > 0.01


def test_a_known_gain_scales_the_tilt_limit_too():
    """At the tilt limit: a plant of gain k whose commands saturate at L is the identified
    plant saturating at k L (its tilt k times the command), so the MPC told k over the first
    must fly the nominal MPC with the limit k L over the second -- the same velocities, the
    commands divided by k.  (Before, the MPC told k kept its model's tilt within L: a plant of
    gain 1.2 flew with 10 deg of its 12, one of gain 0.8 was planned with authority it lacks.)"""
    L = MPCSettings().tilt_max
    for k in (0.8, 1.2):
        known = _fly_gain(k, k, start=(2.0, -1.5))
        reference = _fly_gain(1.0, 1.0, start=(2.0, -1.5), tilt_max=k * L)
        assert np.abs(known[:, 2:]).max() == pytest.approx(L)  # (the limit is reached)
        np.testing.assert_allclose(known[:, :2], reference[:, :2], atol=1e-9)
        np.testing.assert_allclose(known[:, 2:], reference[:, 2:] / k, atol=1e-9)
