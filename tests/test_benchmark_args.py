"""The benchmark scripts check their arguments before any work: a bad one gets one line on
stderr naming it and exit code 2, never a traceback."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.benchmarks

ROOT = Path(__file__).resolve().parents[1]

CASES = [
    ("failing_seeds.py", ["nope", "10"], "scenario 'nope' not found"),
    ("failing_seeds.py", ["s1_wind", "0"], "argument seeds: must be 1"),
    ("failing_seeds.py", ["s1_wind", "10", "--controller", "nope"], "unknown controller 'nope'"),
    ("filter_consistency.py", ["nope"], "scenario 'nope' not found"),
    ("filter_consistency.py", ["s1_wind", "x"], "argument seeds: expected an integer"),
    ("render_vs_model.py", ["s1_wind", "-1"], "argument seeds: must be 1"),
    ("render_vs_model.py", ["s1_wind", "5", "0"], "argument workers: must be 1"),
    ("s1_budget.py", ["--rungs", "1,99"], "rungs are 1 .. "),
    ("s1_budget.py", ["--rungs", "one"], "expected comma-separated integers"),
    ("s1_budget.py", ["--scenario", "nope"], "scenario 'nope' not found"),
    ("s1_budget.py", ["--first-seed", "-1"], "argument --first-seed: must be"),
    ("s1_budget.py", ["--against", "1,2"], "argument --against: one rung, got 2"),
    ("s1_budget.py", ["--against", "0"], "rungs are 1 .. "),
    ("s1_tilt_demand.py", ["--scenario", "nope"], "scenario 'nope' not found"),
    ("cone_ab.py", ["nope"], "scenario 'nope' not found"),
    ("cone_ab.py", ["s1_wind", "10", "2", "--variants", "0.03"], "expected RADIUS:FLOOR"),
    ("cone_ab.py", ["s1_wind", "10", "2", "--variants", "0:x"], "'0:x': "),
    ("cone_ab.py", ["s1_wind", "10", "2", "--variants=-1:0.05"], "final_cone_radius must be"),
    ("altitude_ab.py", ["s1_wind", "10", "2", "--variants", "0.01,x"], "'x': expected a number"),
    ("altitude_ab.py", ["s1_wind", "10", "2", "--variants=-1"], "altitude_std must be in"),
    ("altitude_ab.py", ["s1_wind", "0"], "argument seeds"),
    ("track_bias.py", ["nope"], "scenario 'nope' not found"),
    ("latency_mismatch.py", ["nope"], "scenario 'nope' not found"),
    ("latency_mismatch.py", ["s0_calm", "0"], "argument seeds: must be 1"),
    ("latency_mismatch.py", ["--errors", "0,x"], "expected comma-separated numbers"),
    ("latency_mismatch.py", ["--errors", "1.5"], "errors must be in [0, 1] s"),
    ("latency_mismatch.py", ["--no-spread"], "argument --no-spread: only with --search"),
    ("latency_mismatch.py", ["--first-seed", "x"], "argument --first-seed: expected an integer"),
    ("track_bias.py", ["s2_curves", "0"], "argument seeds: must be 1"),
    ("edges.py", ["0"], "argument seeds: must be 1"),
    ("edges.py", ["10", "2", "nope"], "unknown controller 'nope'"),
    ("edges.py", ["10", "--sweep", "warp:1,2"], "--sweep: unknown key 'warp'"),
    ("edges.py", ["10", "--sweep", "gust_std:a"], "values must be numbers"),
    ("stc_retune.py", ["5", "--tols", "x"], "expected comma-separated numbers"),
    ("stc_retune.py", ["5", "--scales", "-1"], "finite and >= 0"),
    ("sequencer_ab.py", ["nope"], "scenario 'nope' not found"),
    ("loop_ab.py", [".", ".", "--rounds", "0"], "argument --rounds: must be 1"),
    ("loop_ab.py", [".", ".", "--controllers", "mpc,nope"], "unknown controller 'nope'"),
    ("loop_ab.py", [".", ".", "--seconds", "nan"], "argument --seconds: must be finite"),
    ("loop_profile.py", ["--seconds", "-1"], "argument --seconds: must be finite"),
    ("mpc_ldp.py", ["--seconds", "0"], "argument --seconds: must be finite"),
    ("mpc_ldp.py", ["--rounds", "x"], "argument --rounds: expected an integer"),
    ("rehearsal.py", ["5", "nope"], "scenario 'nope' not found"),
    ("rehearsal.py", ["5", "s0_calm", "--max-distance", "-2"], "argument --max-distance"),
    ("rehearsal.py", ["5", "s0_calm", "--video-late", "2"], "argument --video-late"),
    ("detector_faults.py", ["0"], "argument n: must be 1"),
    ("safety_stops.py", ["3", "glider"], "invalid choice: 'glider'"),
    ("study_bench.py", ["x"], "argument n: expected an integer"),
    ("study_kill_resume.py", ["0"], "argument kills: must be 1"),
    ("sitl_truth_gap.py", ["--vehicle", "glider"], "invalid choice: 'glider'"),
    ("sitl_truth_gap.py", ["--speedup", "0"], "argument --speedup: must be finite and in (0, 100]"),
    ("sitl_truth_gap.py", ["--velocity-tau", "-1"], "argument --velocity-tau: must be finite"),
    ("sitl_position_hold.py", ["--vehicle", "glider"], "invalid choice: 'glider'"),
    ("sitl_position_hold.py", ["--speedup", "0.5"], "argument --speedup: must be finite"),
    ("sitl_position_hold.py", ["--step", "nan"], "argument --step: must be finite"),
]


@pytest.mark.parametrize("script, argv, needle", CASES,
                         ids=[f"{s} {' '.join(a)}" for s, a, _ in CASES])
def test_bad_argument_one_line_exit_2(script, argv, needle):
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *argv], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert needle in p.stderr, p.stderr
    assert p.stdout == ""  # nothing ran


def test_edges_plot_joins_csvs_and_refuses_empty_ones(tmp_path):
    """``edges.py --plot A.csv B.csv`` draws both (the oracle's run beside the controllers')
    and writes the joined CSV; CSVs with no rows are one line and exit 2."""
    head = "parameter,value,controller,seeds,success,wilson_low,wilson_high,error_p95_m\n"
    a, b, empty = tmp_path / "a.csv", tmp_path / "b.csv", tmp_path / "e.csv"
    a.write_text(head + "robot_speed,1.0,mpc,10,10,0.72,1.0,0.05\n")
    b.write_text(head + "robot_speed,1.0,mpc oracle,10,9,0.6,0.98,0.04\n")
    empty.write_text(head)
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "edges.py"), "--plot", str(a),
                        str(b), "--out", str(out)], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    rows = (out / "edges.csv").read_text().splitlines()
    assert rows[0] == head.strip() and len(rows) == 3 and "mpc oracle" in rows[2]
    assert (out / "edges.png").stat().st_size > 10_000
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "edges.py"), "--plot",
                        str(empty), "--out", str(out)], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert "hold no rows" in p.stderr


def test_s1_budget_flies_its_rungs():
    """The budget's rungs fly (the oracle's lander, the MPC with changed weights, the lander
    told the plant's gain): 2 seeds of rungs 1, 24 and 12, each a row with its success and
    errors."""
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "s1_budget.py"), "2", "1",
                        "--rungs", "1,24", "--against", "12", "--first-seed", "1000"], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "2 seeds a rung (1000-1001," in p.stdout, p.stdout
    rows = [line for line in p.stdout.splitlines() if line[:3] in ("1. ", "12.", "24.")]
    assert len(rows) == 3 and all("/2" in r and r.count(" mm") == 4 for r in rows), p.stdout
    assert "p95 of rung 1 over rung 12: " in p.stdout, p.stdout


def test_s1_budgets_better_accelerometer_rungs_tell_the_wind_filter():
    """Rungs 22 and 23 make the plant's accelerometer quieter and tell the lander's wind
    filter so; the other rungs fly the lander's own settings."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import s1_budget as b
    from mpc_landing.onboard.lander import LanderSettings

    for rung, std in ((22, 0.05), (23, 0.01)):
        _, changes, oracle, _, wind = b.RUNGS[rung - 1]
        assert changes == {"accel_noise": std} and wind == {"accel_std": std} and not oracle
    b._TunedLander.wind_changes = {"accel_std": 0.05}
    assert b._TunedLander(LanderSettings(controller="mpc")).wind.settings.accel_std == 0.05
    b._TunedLander.wind_changes = {}
    assert b._TunedLander(LanderSettings(controller="mpc")).wind.settings == \
        LanderSettings().wind


def test_cone_ab_flies_its_variants_on_the_same_seeds():
    """Two cone variants on 2 seeds: a row each, then the paired comparison."""
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "cone_ab.py"), "s1_wind", "2",
                        "1", "--variants", "0:0.05,0.03:0.05"], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    rows = [line for line in p.stdout.splitlines() if line.startswith("radius ")]
    assert len(rows) == 3 and all("/2 (" in r for r in rows[:2]), p.stdout
    assert "against radius 0 m, floor 0.05 m: " in rows[2] and "McNemar p = " in rows[2], p.stdout


def test_altitude_ab_flies_the_filtered_and_the_raw_altitude_on_the_same_seeds():
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "altitude_ab.py"), "s1_wind",
                        "2", "1"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    rows = [line for line in p.stdout.splitlines() if line.startswith("altitude_std ")]
    assert len(rows) == 3 and all("/2 (" in r for r in rows[:2]), p.stdout
    assert "altitude_std 0 m against altitude_std 0.01 m: " in rows[2], p.stdout


def test_s1_budgets_ratio_and_its_interval():
    """The p95 ratio of two rungs: twice the errors is 2 exactly, resampled or not; a
    failure (NaN) is left out; the interval holds the ratio."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from s1_budget import p95_ratio

    x = np.random.default_rng(3).gamma(2.0, 0.03, size=400)
    x[::7] = np.nan
    assert p95_ratio(2 * x, x) == pytest.approx((2.0, 2.0, 2.0))
    assert p95_ratio(x, x * 0 + 1.0)[0] == pytest.approx(np.nanpercentile(x, 95))
    r, lo, hi = p95_ratio(x + np.random.default_rng(4).normal(0.0, 0.01, size=400), x)
    assert lo < r < hi and lo < 1.0 < hi and hi - lo < 0.3


def test_track_bias_reports_the_offsets_on_the_track():
    """One S2 landing: the true offset, the estimate's error and the pad velocity's error,
    along and across the track (the coordinated turn keeps the mean offset across it small)."""
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "track_bias.py"), "s2_curves",
                        "1", "1"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "1 of 1 landings" in p.stdout, p.stdout
    across = float(p.stdout.split("drone - pad, true")[1].split()[1])
    assert abs(across) < 40.0, p.stdout  # mm (82 outside the turn before it)


def test_latency_mismatch_flies_a_late_camera():
    """Two S0 landings with fixes 0.3 s later than stamped, the latency searched: one line."""
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "latency_mismatch.py"),
                        "s0_calm", "2", "1", "--errors", "0.3", "--search"], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "the latency searched" in p.stdout and "0.30 s" in p.stdout, p.stdout


def test_latency_mismatch_flies_its_ablation_on_the_seeds_asked_for():
    """S0 seed 15, 0.4 s late: the spread left out, it fails in ACQUIRE (one line)."""
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "latency_mismatch.py"),
                        "s0_calm", "1", "1", "--errors", "0.4", "--search", "--no-spread",
                        "--first-seed", "15"], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert "seeds 15-15" in p.stdout and "no spread" in p.stdout, p.stdout
    assert "0/1" in p.stdout and "acquire 1" in p.stdout, p.stdout


def test_the_edges_name_the_points_where_the_mpc_is_behind_lqi():
    """``edges.behind``: fewer landings, or an interval below LQI's; the committed curves
    (docs/edges.csv) have none, issue 34's "never behind"."""
    import csv

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from edges import behind

    def row(key, v, c, k, lo, hi):
        return {"parameter": key, "value": v, "controller": c, "success": k,
                "wilson_low": lo, "wilson_high": hi}
    rows = [row("gust_std", 1.0, "mpc", 90, 0.83, 0.94),
            row("gust_std", 1.0, "lqr-i", 92, 0.85, 0.96),
            row("wind_mean", 2.0, "mpc", 99, 0.95, 1.0),
            row("wind_mean", 2.0, "lqr-i", 99, 0.95, 1.0),
            row("wind_mean", 2.0, "mpc oracle", 10, 0.05, 0.17)]
    assert behind(rows) == [("gust_std", 1.0)]
    with open(ROOT / "docs" / "edges.csv") as f:
        committed = list(csv.DictReader(f))
    assert sum(r["controller"] == "mpc" for r in committed) >= 39
    assert behind(committed) == []


def test_s1_budgets_gain_told_wind_filter_finds_the_air_of_a_weaker_plant():
    """Rung 24's wind filter predicts with the plant's own tilt coupling: on a noise-free plant
    of gain 0.8 in a steady wind it finds the air, where the lander's filter (the identified
    coupling) reads the tilt's missing fifth as air; it hands the gain to the MPC."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import math
    from types import SimpleNamespace

    import s1_budget as b
    from mpc_landing.messages import Command
    from mpc_landing.onboard.wind import WindEstimator
    from mpc_landing.world.plant import PlantConfig, TruthPlant

    assert b.RUNGS[23][2] == "gain"
    plant = TruthPlant(PlantConfig(wind_mean=(0.7, -0.4), gain_mismatch=0.8, seed=1),
                       position=(0.0, 0.0, 1.0))
    b._RecordedWorld.last = SimpleNamespace(plant=plant)
    told, own = b._GainToldWind(WindEstimator().settings), WindEstimator()
    nav, errors = plant.measure(), []
    for k in range(600):
        told.update(nav)
        own.update(nav)
        errors.append([math.dist(f.wind, plant.wind) for f in (told, own)])
        nav = plant.step(Command(pitch=0.08 * math.sin(0.5 * k * 0.033),
                                 roll=0.06 * math.cos(0.4 * k * 0.033)))
    told_err, own_err = np.max(np.array(errors[-300:]), axis=0)
    assert told_err < 1e-3 < 0.05 < own_err
    assert told.gain == pytest.approx(0.8 * plant.battery_gain())
