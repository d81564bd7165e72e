import math
from pathlib import Path

import pytest

from mpc_landing.heliport.protocol import FramedStatus, Status
from mpc_landing.onboard.guards import (aligned, centering_verified, go_for_descent,
                                        nearest_alignment, pad_ran_away,
                                        predicted_contact_error, predicted_touchdown_error,
                                        touchdown_would_miss)
from mpc_landing.heliport.workspace import workspace_half_side
from mpc_landing.onboard.sequencer import Inputs, Sequencer, SequencerSettings, State

S = SequencerSettings()


def inp(**kw):
    base = dict(height=1.5, tracking=True, rel=(0.0, 0.0), rel_std=0.01, yaw_offset=0.0)
    base.update(kw)
    return Inputs(**base)


def test_workspace_half_side_follows_the_simulated_table_2():
    assert workspace_half_side(0.0) == pytest.approx(0.197)
    assert workspace_half_side(math.radians(30)) == pytest.approx(0.134)
    assert workspace_half_side(math.radians(90)) == pytest.approx(0.197)  # square hull
    assert workspace_half_side(math.radians(35)) == 0.0


def test_go_no_go_uses_uncertainty_and_error_against_the_working_space():
    assert predicted_touchdown_error(inp(rel=(0.03, 0.04), rel_std=0.01)) == pytest.approx(0.07)
    assert go_for_descent(inp(rel=(0.05, 0.0), rel_std=0.02), S)  # 0.09 < 0.7 x 0.197
    assert not go_for_descent(inp(rel=(0.05, 0.0), rel_std=0.05), S)  # 0.15: too uncertain
    # the same error is a no-go at 30 deg of yaw (smaller working space)
    assert go_for_descent(inp(rel=(0.1, 0.0), rel_std=0.01), S)
    assert not go_for_descent(inp(rel=(0.1, 0.0), rel_std=0.01, yaw_offset=math.radians(30)), S)


def test_guards():
    assert pad_ran_away(inp(rel=(0.5, 0.0)), S) and not pad_ran_away(inp(rel=(0.2, 0.0)), S)
    assert aligned(inp(yaw_offset=math.radians(92)), S)
    assert not aligned(inp(yaw_offset=math.radians(20)), S)
    assert nearest_alignment(math.radians(80)) == pytest.approx(math.pi / 2)
    assert centering_verified(inp(heliport_status="C", heliport_positions=(255,) * 4))
    assert not centering_verified(inp(heliport_status="C", heliport_positions=(255, 255, 250,
                                                                              255)))
    assert not centering_verified(inp(heliport_status="B", heliport_positions=(255,) * 4))


def run(seq, t, i):
    out = seq.step(t, i)
    return out, seq.state


def test_a_full_pass_with_an_injected_clock():
    seq = Sequencer()
    seq.start(0.0)
    out, st = run(seq, 0.1, inp(height=1.0))
    assert st == State.OPEN and out.heliport == "open"
    out, st = run(seq, 0.2, inp(heliport_status="B"))
    assert st == State.OPEN and out.heliport == "status"
    _, st = run(seq, 0.3, inp(heliport_status="O"))
    assert st == State.ACQUIRE
    for k in range(40):
        _, st = run(seq, 0.4 + 0.05 * k, inp())
    assert st == State.APPROACH
    for k in range(30):
        _, st = run(seq, 3.0 + 0.05 * k, inp(yaw_offset=0.3))
    assert st == State.ALIGN
    _, st = run(seq, 5.0, inp(yaw_offset=0.02))
    assert st == State.DESCEND
    out, st = run(seq, 5.1, inp(height=1.0))
    assert out.cone and out.fov and out.height_ref < 1.0
    _, st = run(seq, 8.0, inp(height=0.3))
    assert st == State.FINAL
    _, st = run(seq, 9.0, inp(height=0.0, on_ground=True))
    assert st == State.TOUCHDOWN
    out, st = run(seq, 9.1, inp(height=0.0, on_ground=True))
    assert st == State.CENTER and out.heliport == "close"
    out, st = run(seq, 9.2, inp(on_ground=True))
    assert out.heliport == "framed"
    _, st = run(seq, 9.3, inp(on_ground=True, heliport_framed=framed("C", (254, 255, 255, 253))))
    assert st == State.DONE and seq.centering == "measured"
    assert [e.state for e in seq.events][:3] == [State.TAKEOFF, State.OPEN, State.ACQUIRE]
    assert seq.events[-1].t == 9.3


def test_descent_waits_while_no_go():
    seq = Sequencer()
    seq.state, seq.entered = State.DESCEND, 0.0
    out = seq.step(1.0, inp(height=0.3, rel=(0.12, 0.0), rel_std=0.02))
    assert seq.state == State.DESCEND and out.height_ref == pytest.approx(0.3)


def test_timeouts_battery_heliport_silence_and_bad_positions():
    for st, t in ((State.OPEN, 11.0), (State.CENTER, 13.0)):
        seq = Sequencer()
        seq.state, seq.entered = st, 0.0
        seq.step(t, inp())
        assert seq.state == State.FAILED and "timeout" in seq.failure
    seq = Sequencer()
    seq.state, seq.entered = State.APPROACH, 0.0
    seq.step(1.0, inp(battery=0.1))
    assert seq.state == State.FAILED and "battery" in seq.failure
    seq = Sequencer()
    seq.state, seq.entered = State.CENTER, 0.0
    seq.step(1.0, inp(heliport_error="heliport did not answer S"))
    assert seq.state == State.FAILED and "did not answer" in seq.failure
    seq = Sequencer()
    seq.state, seq.entered = State.CENTER, 0.0
    seq.step(1.0, inp(heliport_status="C", heliport_positions=(255, 0, 255, 255),
                      heliport_framed_unsupported=True))
    assert seq.state == State.FAILED and "not verified" in seq.failure


def framed(letter, positions=(255,) * 4, feedback=True, jammed=()):
    return FramedStatus(Status(letter), positions, feedback, True, jammed)


def center(**kw):
    seq = Sequencer()
    seq.state, seq.entered = State.CENTER, 0.0
    out = seq.step(1.0, inp(on_ground=True, **kw))
    return seq, out


def test_centering_is_measured_not_assumed():
    seq, out = center(heliport_framed=framed("B", (200, 255, 255, 255)))
    assert seq.state == State.CENTER and out.heliport == "framed"  # still closing
    seq, _ = center(heliport_framed=framed("J", (170, 255, 255, 255), jammed=(0,)))
    assert seq.state == State.FAILED and "flap stalled" in seq.failure and "1 at 170" in \
        seq.failure
    seq, _ = center(heliport_framed=framed("C", (255, 240, 255, 255)))
    assert seq.state == State.FAILED and "measured positions" in seq.failure
    # no feedback: commanded closed, said so
    seq, _ = center(heliport_framed=framed("C", feedback=False))
    assert seq.state == State.DONE and seq.centering == "unverified"
    assert "unverified" in seq.events[-1].reason
    # the thesis firmware (no F): S and P, unverified
    seq, out = center(heliport_framed_unsupported=True)
    assert out.heliport == "status"
    seq, _ = center(heliport_framed_unsupported=True, heliport_status="C",
                    heliport_positions=(255,) * 4)
    assert seq.state == State.DONE and seq.centering == "unverified"


def test_target_loss_retries_are_bounded():
    seq = Sequencer(SequencerSettings(max_retries=2))
    seq.state, seq.entered = State.APPROACH, 0.0
    t = 0.0
    for k in range(3):
        t += 1.0
        seq.step(t, inp(tracking=False))
        if k < 2:
            assert seq.state == State.ACQUIRE
            seq.state = State.APPROACH
    assert seq.state == State.FAILED and "retries" in seq.failure


def test_acquire_spirals_out_when_nothing_is_seen():
    seq = Sequencer()
    seq.state, seq.entered = State.ACQUIRE, 0.0
    assert seq.step(1.0, inp(tracking=False)).offset == (0.0, 0.0)
    out = seq.step(10.0, inp(tracking=False))
    r = math.hypot(*out.offset)
    # radius grows at search_growth after search_delay
    assert r == pytest.approx(S.search_growth * (10.0 - 1.0 - S.search_delay))
    assert seq.step(10.1, inp(tracking=True)).offset == (0.0, 0.0)


def test_retry_climbs_stop_below_the_cameras_range():
    s = SequencerSettings(max_retries=5, search_climb=0.7, search_height=2.3,
                          max_search_height=2.6)
    seq = Sequencer(s)
    seq.state, seq.entered = State.DESCEND, 0.0
    out = seq.step(1.0, inp(height=2.4, tracking=False))  # lost at 2.4 m: climb to 2.6, not 3.1
    assert seq.state == State.ACQUIRE and out.height_ref == pytest.approx(2.6)
    seq.state = State.DESCEND
    out = seq.step(2.0, inp(height=1.0, tracking=False))
    assert out.height_ref == pytest.approx(1.7)
    with pytest.raises(ValueError, match="max_search_height"):
        SequencerSettings(search_height=2.3, max_search_height=2.0)


def test_a_descent_under_way_holds_on_within_the_hold_margin():
    """Hysteresis: the go starts a sink at go_margin x the working space; once sinking, it goes
    on while the predicted error stays under go_hold_margin x (an error between the two holds
    only a descent that has not begun), and stops above it.  Without it, at 0.9 s of camera
    latency the go came on single steps and the MPC held at 1.7 m for 30 s."""
    half = workspace_half_side(0.0)
    s = SequencerSettings(go_margin=0.7, go_hold_margin=0.85)
    between = inp(height=1.5, rel=(0.78 * half - 0.02, 0.0))  # 2 sigma 0.02: 0.78 x
    above = inp(height=1.4, rel=(0.9 * half - 0.02, 0.0))
    seq = Sequencer(s)
    seq.state, seq.entered = State.DESCEND, 0.0
    assert seq.step(1.0, between).height_ref == pytest.approx(1.5)  # not begun: holds
    assert seq.step(1.1, inp(height=1.5)).height_ref == pytest.approx(1.0)  # the go
    assert seq.step(1.2, between).height_ref == pytest.approx(1.0)  # goes on
    assert seq.step(1.3, above).height_ref == pytest.approx(1.4)  # past the hold margin
    # a new go is needed; meanwhile it holds where the pause began
    assert seq.step(1.4, between).height_ref == pytest.approx(1.4)
    same = Sequencer(SequencerSettings(go_margin=0.7, go_hold_margin=0.7))
    same.state, same.entered = State.DESCEND, 0.0
    same.step(1.0, inp(height=1.5))
    assert same.step(1.1, between).height_ref == pytest.approx(1.5)  # (no hysteresis)
    with pytest.raises(ValueError, match="go_hold_margin"):
        SequencerSettings(go_margin=0.8, go_hold_margin=0.75)


def test_a_paused_descent_holds_the_height_it_paused_at_while_the_height_drifts():
    # PX4 SITL: the pause held the present height, so nothing held it; under the EKF's biased
    # vertical speed the vehicle climbed 2.1 -> 2.9 m and the geofence landed it
    seq = Sequencer(SequencerSettings(approach_height=3.0))
    seq.state, seq.entered = State.DESCEND, 0.0
    far = (0.3, 0.0)  # no go
    refs = [seq.step(1.0 + 0.1 * k, inp(height=2.1 + 0.1 * k, rel=far)).height_ref
            for k in range(8)]
    assert refs == pytest.approx([2.1] * 8)
    assert seq.step(2.0, inp(height=2.8)).height_ref == pytest.approx(2.3)  # the go: 0.5 m down
    seq.step(2.1, inp(height=2.5, rel=far))  # paused again: holds there
    assert seq.step(2.2, inp(height=2.7, rel=far)).height_ref == pytest.approx(2.5)


def test_a_descent_paused_above_the_approach_height_holds_the_approach_height():
    # ALIGN can end while the drone still comes down from a search (2.7 m); holding there, at
    # 1.4 s of camera latency, LQI paused 30 s at 2 m (edges: 99 -> 29 of 100, c095142)
    seq = Sequencer(SequencerSettings(approach_height=1.5))
    seq.state, seq.entered = State.DESCEND, 0.0
    far = (0.3, 0.0)
    assert seq.step(1.0, inp(height=2.1, rel=far)).height_ref == pytest.approx(1.5)
    assert seq.step(1.1, inp(height=1.9, rel=far)).height_ref == pytest.approx(1.5)
    seq.step(1.2, inp(height=1.5))  # the go, then a pause below: that height holds
    assert seq.step(1.3, inp(height=1.2, rel=far)).height_ref == pytest.approx(1.2)


def test_committed_descent_sinks_through_the_blind_zone():
    s = SequencerSettings(final_height=0.35, final_sink_depth=1.0)
    seq = Sequencer(s)
    seq.state, seq.entered = State.DESCEND, 0.0
    assert seq.step(1.0, inp(height=1.2)).height_ref == pytest.approx(0.7)  # 0.5 m steps
    far = inp(height=0.6, rel=(0.3, 0.0))  # no-go: hold
    assert seq.step(1.1, far).height_ref == pytest.approx(0.6)
    assert seq.step(1.2, inp(height=0.6)).height_ref == pytest.approx(-1.0)  # committed
    seq.step(1.3, inp(height=0.34))
    assert seq.state == State.FINAL
    assert seq.step(1.4, inp(height=0.2)).height_ref == pytest.approx(-1.0)


def test_search_spiral_offset_and_its_velocity_feed_forward():
    s = SequencerSettings(search_delay=1.0, search_growth=0.1, search_rate=0.5)
    seq = Sequencer(s)
    seq.state, seq.entered = State.ACQUIRE, 0.0
    seq.step(0.0, inp(tracking=False))
    out = seq.step(3.0, inp(tracking=False))  # 2 s into the spiral: r = 0.2 m, a = 1 rad
    assert out.offset == pytest.approx((0.2 * math.cos(1.0), 0.2 * math.sin(1.0)))
    h = 1e-6  # its velocity is the derivative of the offset
    nxt = seq.step(3.0 + h, inp(tracking=False)).offset
    assert out.offset_velocity == pytest.approx(((nxt[0] - out.offset[0]) / h,
                                                 (nxt[1] - out.offset[1]) / h), rel=1e-4)


def test_open_tracks_the_pad_estimate_while_the_flaps_open():
    seq = Sequencer()
    seq.state, seq.entered = State.OPEN, 0.0
    out = seq.step(0.5, inp(height=1.0))
    assert out.mode == "track" and out.height_ref == pytest.approx(1.0) and not out.fov


def test_a_committed_descent_keeps_sinking_and_its_contact_is_a_touchdown():
    s = SequencerSettings(final_height=0.35)
    seq = Sequencer(s)
    seq.state, seq.entered = State.DESCEND, 0.0
    assert seq.step(1.0, inp(height=0.6)).height_ref == pytest.approx(-s.final_sink_depth)
    # a momentary no-go does not stop the committed sink
    assert seq.step(1.1, inp(height=0.5, rel=(0.3, 0.0))).height_ref == \
        pytest.approx(-s.final_sink_depth)
    seq.step(1.2, inp(height=0.0, rel=(0.3, 0.0), on_ground=True))
    assert seq.state == State.TOUCHDOWN and "contact" in seq.events[-1].reason


def test_the_contact_point_is_extrapolated_over_the_time_to_contact():
    # 0.3 m above the pad sinking at 0.75 m/s: contact in 0.4 s, 0.1 m/s of drift adds 0.04 m
    d = inp(height=0.3, vz=-0.75, rel=(0.03, 0.0), rel_velocity=(0.1, 0.0))
    assert predicted_contact_error(d, S) == pytest.approx(0.07)
    # a sink slower than final_sink (just started) counts as final_sink: 0.3 / 0.6 = 0.5 s
    d = inp(height=0.3, vz=-0.1, rel=(0.0, 0.03), rel_velocity=(0.0, -0.2))
    assert predicted_contact_error(d, S) == pytest.approx(0.07)
    # drifting back towards the centre is no miss, however far off it is now
    assert not touchdown_would_miss(inp(height=0.3, vz=-0.6, rel=(0.25, 0.0),
                                        rel_velocity=(-0.5, 0.0)), S)
    assert touchdown_would_miss(inp(height=0.3, vz=-0.6, rel=(0.1, 0.0),
                                    rel_velocity=(0.3, 0.0)), S)  # 0.25 > 0.197
    # below miss_floor the contact comes before any climb
    assert not touchdown_would_miss(inp(height=0.1, vz=-0.6, rel=(0.3, 0.0)), S)
    with pytest.raises(ValueError, match="final_sink"):
        SequencerSettings(final_sink=0.0)


def test_a_blind_descent_that_would_miss_goes_around():
    seq = Sequencer(SequencerSettings(miss_hold=0.1))
    seq.state, seq.entered = State.FINAL, 0.0
    drift = inp(height=0.3, vz=-0.5, rel=(0.12, 0.0), rel_velocity=(0.25, 0.0))
    seq.step(0.05, drift)
    assert seq.state == State.FINAL  # not held long enough yet
    seq.step(0.10, inp(height=0.28, vz=-0.5))  # a step back on course resets the hold
    seq.step(0.15, drift)
    seq.step(0.22, drift)
    assert seq.state == State.FINAL
    out = seq.step(0.26, drift)
    assert seq.state == State.ACQUIRE and "touchdown would miss" in seq.events[-1].reason
    assert out.height_ref == pytest.approx(0.3 + S.search_climb)
    assert seq.retries == 1


def test_contact_during_a_retry_climb_is_a_touchdown_the_centering_judges():
    seq = Sequencer()
    seq.state, seq.entered = State.ACQUIRE, 0.0
    out = seq.step(0.1, inp(height=0.0, tracking=False, on_ground=True))
    assert [e.state for e in seq.events[-2:]] == [State.TOUCHDOWN, State.CENTER]
    assert seq.events[-2].reason == "contact in acquire" and out.heliport == "close"


def test_a_committed_descent_below_the_camera_does_not_lose_the_target():
    s = SequencerSettings(final_height=0.35)
    seq = Sequencer(s)
    seq.state, seq.entered = State.DESCEND, 0.0
    seq.step(1.0, inp(height=0.6))  # go, below twice the final height: committed
    seq.step(1.1, inp(height=0.3, rel=(0.3, 0.0), tracking=False))  # no-go, blind, no fix
    assert seq.state == State.DESCEND
    seq.step(1.2, inp(height=0.0, on_ground=True))
    assert seq.state == State.TOUCHDOWN
    # above the final height the camera should see the pad: a loss is a loss
    seq = Sequencer(s)
    seq.state, seq.entered = State.DESCEND, 0.0
    seq.step(1.0, inp(height=0.6))
    seq.step(1.1, inp(height=0.5, tracking=False))
    assert seq.state == State.ACQUIRE and "target lost" in seq.events[-1].reason


def test_acquire_times_out_when_the_chase_stops_closing_not_while_it_closes():
    """Issue 34's pad-speed and wind cliffs: a chase closing at 0.1 m/s (the pad 3 m/s away
    from a drone at its 12-degree top speed) is not a timeout; one that stops closing times out
    30 s after its last 0.5 m of progress; no ACQUIRE outlasts acquire_max."""
    def acquire(distance, until, s=S):
        seq = Sequencer(s)
        seq.state, seq.entered = State.ACQUIRE, 0.0
        t = 0.0
        while t < until and seq.state == State.ACQUIRE:
            seq.step(t, inp(tracking=False, rel=(distance(t), 0.0)))
            t += 0.1
        return seq, t

    seq, t = acquire(lambda t: 12.0 - 0.1 * t, 100.0)  # (closing 0.5 m every 5 s)
    assert seq.state == State.ACQUIRE
    seq, t = acquire(lambda t: max(12.0 - 0.1 * t, 9.0), 100.0)  # closes for 30 s, then stalls
    assert seq.state == State.FAILED and "without closing on the pad" in seq.failure
    assert t == pytest.approx(25.5 + 30.0, abs=0.25)  # (its 5th 0.5 m of progress at 25.5 s)
    seq, t = acquire(lambda t: 12.0 - 0.1 * t, 200.0, SequencerSettings(acquire_max=60.0))
    assert seq.state == State.FAILED and "still chasing" in seq.failure
    assert t == pytest.approx(60.0, abs=0.25)
    with pytest.raises(ValueError, match="acquire_progress"):
        SequencerSettings(acquire_progress=-1.0)


def test_a_final_descent_held_at_the_pads_height_is_a_contact_before_the_vehicle_says_so():
    # PX4 1.17 SITL: the rangefinder read 0.03 m on the pad for 0.4 s while the EKF said -0.7
    # m/s and PX4's land detector said nothing; then the fallback height drifted to -0.87 m
    # (its model's contact height, experiments/models/px4-sitl.toml)
    seq = Sequencer(SequencerSettings(contact_height=0.06))
    seq.state, seq.entered = State.FINAL, 0.0
    seq.step(0.05, inp(height=0.03, vz=-0.7, tracking=False))
    seq.step(0.15, inp(height=0.03, vz=-0.7, tracking=False))
    assert seq.state == State.FINAL  # (0.1 s of 0.2)
    seq.step(0.20, inp(height=0.2, vz=-0.6, tracking=False))  # a bounce: the hold restarts
    seq.step(0.30, inp(height=0.02, vz=-0.7, tracking=False))
    seq.step(0.45, inp(height=0.02, vz=-0.7, tracking=False))
    assert seq.state == State.FINAL
    out = seq.step(0.50, inp(height=0.03, vz=-0.7, tracking=False))
    assert seq.state == State.TOUCHDOWN and out.mode == "land"
    assert seq.events[-1].reason == "contact (0.03 m above the pad for 0.2 s)"
    out = seq.step(0.6, inp(height=0.0, on_ground=True))  # the autopilot's LAND: landed
    assert seq.state == State.CENTER and out.heliport == "close"


def test_a_hover_a_few_centimetres_over_the_pad_is_no_contact():
    # FINAL's cone holds the drone 3-5 cm over a driving pad while it corrects: at the old
    # 0.06 m that was a contact, "land" levelled the drone and the pad drove out from under it
    seq = Sequencer()
    seq.state, seq.entered = State.FINAL, 0.0
    out = seq.step(0.05, inp(height=0.2, vz=-0.3, tracking=False))
    assert out.mode == "track" and out.cone  # the cone, narrowed ...
    assert out.cone_radius == SequencerSettings().final_cone_radius == 0.0
    for k in range(2, 31):
        out = seq.step(0.05 * k, inp(height=0.04, vz=0.0, tracking=False))
    assert seq.state == State.FINAL and out.mode == "track"
    assert not out.cone  # ... down to its floor (0.05 m): below it a plain sink
    for t in (1.6, 1.7, 1.85):  # resting: the sonar reads the pad's top
        seq.step(t, inp(height=0.005, vz=0.0, tracking=False))
    assert seq.state == State.TOUCHDOWN


def test_the_vehicle_models_contact_height_reaches_the_sequencer():
    from mpc_landing.model import VehicleModel
    from mpc_landing.onboard.lander import Lander, LanderSettings

    assert Lander().sequencer.s.contact_height == SequencerSettings().contact_height == 0.02
    px4 = VehicleModel.load(Path(__file__).parents[1] / "experiments/models/px4-sitl.toml")
    assert px4.contact_height == 0.06
    assert Lander(LanderSettings(model=px4)).sequencer.s.contact_height == 0.06
    with pytest.raises(ValueError, match="contact_height"):
        VehicleModel(contact_height=0.0)
    # and its touchdown settle (the AR.Drone's none); saved and loaded again
    assert Lander().sequencer.s.touchdown_settle == 0.0
    assert px4.touchdown_settle == 0.5
    assert Lander(LanderSettings(model=px4)).sequencer.s.touchdown_settle == 0.5
    with pytest.raises(ValueError, match=r"touchdown_settle must be in \[0, 5\] s"):
        VehicleModel(touchdown_settle=-0.1)
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        px4.save(Path(d) / "m.toml")
        assert VehicleModel.load(Path(d) / "m.toml") == px4
        VehicleModel().save(Path(d) / "a.toml")
        assert "touchdown_settle" not in (Path(d) / "a.toml").read_text()


def test_a_descent_or_a_climb_held_at_the_pads_height_is_a_contact_too():
    for state, why, tracking in ((State.DESCEND, "contact during the committed descent", True),
                                 (State.ACQUIRE, "contact in acquire", False)):
        seq = Sequencer()
        seq.state, seq.entered = state, 0.0
        for t in (0.05, 0.15, 0.25, 0.3):
            seq.step(t, inp(height=0.01, vz=0.3, tracking=tracking, rel_std=0.5))
        assert seq.state == State.TOUCHDOWN, state
        assert seq.events[-1].reason == why + " (0.01 m above the pad for 0.2 s)"


def test_target_mode_keeps_landing_until_the_pad_is_well_off():
    # PX4 1.17 SITL starts its precision landing afresh on every mode change: flipping
    # between "land" and "goto" at 0.3 m, it hovered 120 s and never descended
    from types import SimpleNamespace

    from mpc_landing.messages import Navdata
    from mpc_landing.onboard.lander import Lander, LanderSettings

    lander = Lander(LanderSettings(mode="target"))
    lander.start(0.0, (0.0, 0.0))
    est, seq = lander.estimator, lander.sequencer
    seq._go(0.0, State.APPROACH, "test")
    nav = Navdata(0.0, 0.0, 0.0, 0.0, (0.0, 0.0), 0.0, 1.5)
    out = SimpleNamespace(offset=(0.0, 0.0), yaw_offset_ref=0.0)

    def action(x, seen=True):
        est.last_accepted = est.t if seen else None  # (a fix just now, or none yet)
        return lander._target_setpoint(0.0, nav, (x, 0.0), 0.0, out, False).action

    assert action(0.5) == "goto"  # over the estimate first
    assert action(0.2) == "land"  # within target_land_radius: land
    assert action(0.5) == "land"  # and it goes on landing ...
    assert action(0.9) == "land"
    assert action(1.1) == "goto"  # ... until the pad is target_leave_radius off
    assert action(0.5) == "goto"
    assert action(0.2) == "land"
    assert action(0.2, seen=False) == "goto"  # or lost
    assert action(0.2) == "land"
    low = Navdata(0.0, 0.0, 0.0, 0.0, (0.0, 0.0), 0.0, 0.2)  # (below the camera's view)
    est.last_accepted = None
    assert lander._target_setpoint(0.0, low, (0.2, 0.0), 0.0, out, False).action == "land"
    with pytest.raises(ValueError, match="target_leave_radius"):
        LanderSettings(target_land_radius=0.5, target_leave_radius=0.4)


def test_an_autopilot_sinks_on_the_pad_before_it_is_told_to_land():
    """touchdown_settle: PX4 1.17 SIH's land mode, asked for at the touchdown's impact, took
    the impact's acceleration as its start and climbed to 11-12 m.  After the contact the
    sequencer asks for a level sink ("sink") for the settle, then the vehicle's own landing;
    a vehicle that says it landed meanwhile goes on to the centering."""
    seq = Sequencer(SequencerSettings(contact_height=0.06, touchdown_settle=0.5))
    seq.state, seq.entered = State.FINAL, 0.0
    modes = [(t, seq.step(t, inp(height=0.03, vz=-0.4, tracking=False)).mode)
             for t in (0.1, 0.2, 0.35, 0.6, 0.84, 0.86, 0.9)]
    assert seq.state == State.TOUCHDOWN and seq.entered == pytest.approx(0.35)
    assert [m for _, m in modes] == ["track", "track", "sink", "sink", "sink", "land", "land"]
    out = seq.step(1.0, inp(height=0.0, on_ground=True))
    assert seq.state == State.CENTER and out.heliport == "close"
    # without a settle (the AR.Drone's: "land" is its motors off on the pad) at once
    seq = Sequencer(SequencerSettings(contact_height=0.06))
    seq.state, seq.entered = State.FINAL, 0.0
    assert [seq.step(t, inp(height=0.03, tracking=False)).mode for t in (0.1, 0.35)] == \
        ["track", "land"]
