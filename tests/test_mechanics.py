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
