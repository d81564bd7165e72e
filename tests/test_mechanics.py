import math

import numpy as np
import pytest

from mpc_landing.heliport.mechanics import MechanicsParams, centre
from mpc_landing.heliport.study import (Surrogate, feet_to_pose, pose_to_feet,
                                        read_tables_5_6, simulate_tables_5_6, workspace_table)
from mpc_landing.thesis.reproduce import TABLES_5_6


def test_feet_are_225_mm_apart_in_every_row():
    for n, rec in read_tables_5_6(TABLES_5_6).items():
        for when, (f1, f2) in rec.items():
            assert np.linalg.norm(f2 - f1) == pytest.approx(0.225, abs=0.004), (n, when)


def test_feet_pose_round_trip():
    for x, y, yaw in ((0.0, 0.0, 0.0), (0.1, -0.05, 0.4), (-0.17, 0.12, -0.5)):
        np.testing.assert_allclose(feet_to_pose(*pose_to_feet(x, y, yaw)), (x, y, yaw),
                                   atol=1e-12)
    # centred feet sit on the reference marks of Fig. 24
    f1, f2 = pose_to_feet(0.0, 0.0, 0.0)
    np.testing.assert_allclose(f1, [0, 0], atol=1e-12)
    np.testing.assert_allclose(f2, [0, 0.225], atol=1e-12)


def test_centred_drone_stays_centred_and_an_offset_one_is_centred():
    p = MechanicsParams()
    r = centre(0.0, 0.0, 0.0, p)
    assert r.success and math.hypot(*r.final[:2]) < 0.01
    r = centre(0.12, -0.08, math.radians(12), p)
    assert r.success and abs(math.degrees(r.final[2])) % 90 < 6 or \
        abs(math.degrees(r.final[2])) % 90 > 84


def test_far_outside_the_working_space_fails():
    # a corner placement far out: the hull's corner hangs beyond the flaps' reach
    assert not centre(0.26, 0.26, 0.0, MechanicsParams()).success


def test_working_space_within_10_percent_of_table_2():
    for row in workspace_table(MechanicsParams()):
        assert row["side_mm"] == pytest.approx(row["thesis_mm"], rel=0.10), row


def test_thesis_placements_mostly_succeed_in_simulation():
    placements = simulate_tables_5_6(TABLES_5_6)
    assert len(placements) == 32
    assert sum(p.success for p in placements) >= 28


def test_surrogate_interpolation_and_symmetry():
    t = np.zeros((2, 3, 3))
    t[:, 1, 1] = 1.0  # success only at the centre
    s = Surrogate(0.2, (0.0, 30.0), t)
    assert s.success(0.0, 0.0, 0.0) and s.success(0.09, 0.0, 0.0)
    assert not s.success(0.11, 0.0, 0.0)
    assert not s.success(0.0, 0.0, math.radians(35))  # beyond the last yaw bin
    assert s.success(0.0, 0.0, math.radians(90)) and s.success(0.0, 0.0, math.radians(-20))


def test_bad_params():
    with pytest.raises(ValueError, match="base"):
        MechanicsParams(base=0.5)


@pytest.mark.stats
def test_surrogate_agrees_with_the_physics_on_held_out_poses():
    from mpc_landing.heliport.study import fit_surrogate, validate_surrogate

    s = fit_surrogate(MechanicsParams(), n=9, yaws=(0, 15, 30, 45))
    v = validate_surrogate(s, MechanicsParams(), n=80, seed=3)
    assert v["agreement"] >= 0.8, v


def test_the_working_space_cache_keeps_a_result_only_for_the_same_inputs(tmp_path, monkeypatch):
    """reproduce's cache (issue 33): a second call with the same code and inputs reads the
    table; another tolerance, sequence or a damaged file recomputes."""
    from mpc_landing.heliport import study

    calls = []

    def fake(yaw, params, tol, sequence):
        calls.append((yaw, tol, sequence))
        return 0.1 + yaw + tol

    monkeypatch.setattr(study, "working_space", fake)
    first = study.workspace_table(tol=0.004, cache=tmp_path)
    assert len(calls) == 4
    assert study.workspace_table(tol=0.004, cache=tmp_path) == first and len(calls) == 4
    study.workspace_table(tol=0.002, cache=tmp_path)
    study.workspace_table(tol=0.004, sequence="improved", cache=tmp_path)
    assert len(calls) == 12
    for f in tmp_path.glob("workspace-*.json"):
        f.write_text("{damaged")
    assert study.workspace_table(tol=0.004, cache=tmp_path) == first and len(calls) == 16
    assert study.workspace_table(tol=0.004) == first and len(calls) == 20  # (no cache)


def test_the_batched_centering_is_the_frame_by_frame_one_bit_for_bit():
    """centre() runs the closing schedule computed once and MuJoCo's steps in batches; the
    reference here steps the firmware model and MuJoCo one step at a time, as before."""
    import mujoco

    from mpc_landing.heliport import mechanics as m
    from mpc_landing.heliport.protocol import PULSE_MIN_US

    p = MechanicsParams()
    x, y, yaw = 0.12, -0.07, math.radians(17.0)
    model = m._model(p)
    data = mujoco.MjData(model)
    data.qpos[4:7] = (x, y, p.hull_height / 2 + 0.02)
    data.qpos[7:11] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    fw = m.FirmwareModel()
    fw.write(b"O")
    fw.settle()
    data.qpos[0:4] = data.ctrl[:] = m._angle(p, PULSE_MIN_US)
    for _ in range(int(0.3 / p.timestep)):
        mujoco.mj_step(model, data)
    fw.write(b"C")
    while fw.status == "B":
        fw.advance(0.02)
        data.ctrl[:] = [m._angle(p, w) for w in fw.pulse_widths]
        for _ in range(int(round(0.02 / p.timestep))):
            mujoco.mj_step(model, data)
    for _ in range(int(0.8 / p.timestep)):
        mujoco.mj_step(model, data)
    got = m.centre(x, y, yaw, p, rest_speed=None)
    assert got.final[:2] == (float(data.qpos[4]), float(data.qpos[5]))
    assert got.final[2] == m._yaw_of(data.qpos[7:11])


@pytest.mark.parametrize("sequence", [b"C", b"M\x01C"])
def test_ending_the_settle_at_rest_moves_no_outcome(sequence):
    """centre() stops settling once the hull is at rest; against the whole 0.8 s settle on
    touchdowns over the working space and past its edge, every success is the same and the
    end within 1e-6 m and 1e-5 rad."""
    rng = np.random.default_rng(7)
    diffs = 0
    for x, y, yaw_deg in zip(rng.uniform(-0.26, 0.26, 12), rng.uniform(-0.26, 0.26, 12),
                             rng.uniform(0, 45, 12)):
        yaw = math.radians(yaw_deg)
        a = centre(x, y, yaw, sequence=sequence)
        b = centre(x, y, yaw, sequence=sequence, rest_speed=None)
        assert a.success == b.success
        assert np.allclose(a.final[:2], b.final[:2], rtol=0, atol=1e-6)
        assert abs(a.final[2] - b.final[2]) < 1e-5 and abs(a.tilt - b.tilt) < 1e-5
        assert a.duration <= b.duration
        diffs += a.duration < b.duration
    assert diffs >= 6  # (it does end early)


def test_the_boundary_first_bisection_gives_the_whole_lattice_bisection():
    """working_space bisects on the lattice's boundary and checks the result whole; the
    definition bisects on whole lattices. Same answer (a coarse lattice and tolerance: the
    definition's cost), at a yaw where success is not monotone in the square's size."""
    from mpc_landing.heliport.mechanics import centre, working_space

    def definition(yaw, grid, tol, d_max=0.30):
        def ok(d):
            g = np.linspace(-d, d, grid)
            return all(centre(px, py, yaw).success for px in g for py in g)

        lo, hi = 0.0, d_max
        if not ok(lo):
            return 0.0
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        return 2.0 * lo

    for yaw in (math.radians(30.0), math.radians(10.0)):
        assert working_space(yaw, grid=3, tol=0.02) == definition(yaw, 3, 0.02)


def test_a_centering_starts_no_subprocess_of_its_own():
    """MuJoCo's default GL probe (glfw) forks a Python child that shares the terminal's
    process group: a Ctrl-C or a terminated pool worker printed that child's traceback (the
    second-Ctrl-C study test, on CI).  A centering imports MuJoCo without it."""
    import subprocess
    import sys

    code = ("import os, sys; os.environ.pop('MUJOCO_GL', None)\n"
            "from mpc_landing.heliport.mechanics import centre\n"
            "centre(0.0, 0.0, 0.0)\n"
            "assert 'glfw' not in sys.modules, 'glfw imported'\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
