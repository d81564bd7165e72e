"""The full landing loop: success paths, repeatability, and the abort paths."""

from dataclasses import replace

import numpy as np
import pytest

from mpc_landing.heliport.link import ModelHeliport
from mpc_landing.trials.simulated import run_landing
from mpc_landing.onboard.sequencer import SequencerSettings
from mpc_landing.world.scenario import Scenario, ScenarioError


@pytest.mark.parametrize("name", ["static", "moving"])
def test_mpc_lands_and_the_heliport_centres(name):
    r = run_landing(Scenario.load(name), "mpc", seed=1)
    assert r.success and r.centered, r.summary()
    assert r.touchdown_error_m < 0.15
    assert r.summary()["events"][-1]["reason"].startswith("centered: measured positions")
    assert r.centering == "measured"
    assert np.max(np.abs(r.tilt)) <= np.radians(12.0) + 1e-9


def test_a_seeded_run_is_bit_for_bit_repeatable():
    a = run_landing(Scenario.load("moving"), "mpc", seed=3, mechanics="surrogate")
    b = run_landing(Scenario.load("moving"), "mpc", seed=3, mechanics="surrogate")
    assert np.array_equal(a.drone, b.drone) and a.states == b.states


def test_camera_blackout_above_the_blind_sink_never_reports_success():
    """No camera from 1.5 m down: the estimate goes stale before the committed sink (0.7 m),
    the target is lost, and no landing is reported.  (From 1.0 m down, a descent under way
    reaches the commit on the estimate of under a second before and lands blind on the
    standing pad, centred as measured: seeds 0-2, 27-64 mm.)"""
    sc = replace(Scenario.load("static"), blackout=(1.5, -1.0))
    r = run_landing(sc, "mpc", seed=2, mechanics="surrogate")
    assert not r.success and not r.centered
    assert "target lost" in r.failure or "timeout" in r.failure
    low = run_landing(replace(sc, blackout=(1.0, -1.0)), "mpc", seed=2, mechanics="surrogate")
    assert low.success == low.centered and (not low.success or low.touchdown_error_m < 0.1)


def test_silent_heliport_is_reported():
    link = ModelHeliport()
    link.silent = True
    r = run_landing(Scenario.load("static"), "mpc", seed=2, heliport=link,
                    mechanics="surrogate")
    assert not r.success and "heliport" in r.failure and "did not answer" in r.failure


def test_a_stuck_flap_is_a_failure_not_a_success():
    link = ModelHeliport()
    link.jam(2)
    r = run_landing(Scenario.load("static"), "mpc", seed=2, heliport=link,
                    mechanics="surrogate")
    assert not r.success and not r.centered
    assert "flap stalled short of closed (3 at 170)" in r.failure  # measured: a jam
    assert any(e[1] == "center" for e in r.states)


def test_without_feedback_or_framed_status_the_centering_is_unverified():
    for link in (ModelHeliport(feedback=False), ModelHeliport(framed=False)):
        r = run_landing(Scenario.load("static"), "mpc", seed=2, heliport=link,
                        mechanics="surrogate")
        assert r.success and r.centering == "unverified"
        assert "flaps commanded closed (unverified)" in r.states[-1][2]
    jammed = ModelHeliport(feedback=False)
    jammed.jam(2)  # unseen without feedback: the thesis's heliport would report it closed
    r = run_landing(Scenario.load("static"), "mpc", seed=2, heliport=jammed,
                    mechanics="surrogate")
    assert r.success and r.centering == "unverified"


def test_result_frame_and_figure(tmp_path):
    r = run_landing(Scenario.load("static"), "mpc", seed=1, mechanics="surrogate")
    df = r.to_dataframe()
    assert len(df) == len(r.t) and {"x", "y", "z", "pad_x", "height"} <= set(df.columns)
    r.plot(tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 10_000


def test_bad_scenario(tmp_path):
    with pytest.raises(ScenarioError, match="not found"):
        Scenario.load("no-such-scenario")
    bad = tmp_path / "bad.toml"
    bad.write_text("speed_of_light = 3\n")
    with pytest.raises(ScenarioError, match="unknown field"):
        Scenario.load(str(bad))


def test_rendered_frames_through_the_detector_land_too():
    r = run_landing(Scenario.load("moving"), "mpc", seed=1, camera="render",
                    mechanics="surrogate")
    assert r.success and r.centered and r.touchdown_error_m < 0.15


def test_land_cli_json(capsys):
    import json

    from mpc_landing.cli import main

    code = main(["land", "--scenario", "static", "--seed", "1", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["success"] and out["centered"]
    assert {"touchdown_error_m", "yaw_offset_deg", "duration_s", "events"} <= out.keys()


@pytest.mark.pool
def test_seed_statistics_on_two_processes_equal_one():
    from mpc_landing.study.seeds import seed_statistics

    sc = Scenario.load("s0_calm")
    a = seed_statistics(sc, "lqr-k3", 4, workers=1)
    b = seed_statistics(sc, "lqr-k3", 4, workers=2)
    assert a == b and a["seeds"] == 4 and 0 <= a["success_wilson95"][0] <= 1


def test_a_gust_in_the_blind_descent_is_flown_out_by_a_go_around():
    # S1 seed 449: a gust in the blind descent holds the tilt at its 12 deg limit; without the
    # miss go-around FINAL's cone holds the drone over the pad, blind, until FINAL's timeout,
    # with it the drone climbs, comes back and lands.  (Seeds 373, 58, 40, 473, 577, then 323
    # showed it as a hull come down outside the working space, a flap jammed on it, until the
    # sequencer's changes: FINAL's cone now keeps those up.)
    sc = Scenario.load("s1_wind")
    blind = run_landing(sc, "mpc", seed=449, mechanics="surrogate",
                        sequencer=SequencerSettings(miss_margin=1e9))
    assert blind.failure == "timeout in final after 8 s"
    r = run_landing(sc, "mpc", seed=449, mechanics="surrogate")
    reasons = [reason for _, _, reason in r.states]
    assert any(x.startswith("touchdown would miss") for x in reasons), reasons
    assert r.success and r.touchdown_error_m < 0.197
