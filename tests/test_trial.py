"""Live trials: the safety stops against the emulator, the wall clock's phase lock, and one
rehearsal through both real links (the emulator as a child process, the firmware on the
simulated MCU) whose flight log replays bit for bit.

Reaction times are bounded loosely here (a broken stop fails; a slow machine does not);
``benchmarks/safety_stops.py`` measures them.  Loopback only; every loop bounded."""

import json
import sqlite3
import time

import numpy as np
import pytest

from mpc_landing.trials import live as trial
from mpc_landing.cli import main
from mpc_landing.trials.flightlog import FlightLog, FlightLogError, replay, trial_result
from mpc_landing.trials.live import TrialSettings
from mpc_landing.trials.wallclock import WallClock

pytest.importorskip("av")


# --- the safety stops -------------------------------------------------------------------------

@pytest.fixture(scope="module")
def drill():
    from mpc_landing.trials.drills import run_drill

    cache = {}

    def get(kind):
        if kind not in cache:
            cache[kind] = run_drill(kind, address="127.0.0.7")
        return cache[kind]
    return get


@pytest.mark.rehearsal
def test_unplugged_link_the_drone_hovers_then_lands_by_itself(drill):
    r = drill("unplug")
    assert r.reaction("HOVERING") < 1.0  # the firmware: 250 ms without commands
    assert 1.5 < r.reaction("LANDING") < 3.0  # com lost after 2 s: it lands
    assert r.reaction("LANDED") is not None
    assert [k for _, k in r.client_stops][:2] == ["hover", "land"]
    assert "navdata silent" in r.trial.failure


@pytest.mark.rehearsal
def test_silent_navdata_the_link_hovers_then_lands(drill):
    r = drill("silence")
    assert r.reaction("HOVERING") < 1.0  # the client's hover at 250 ms of silence
    assert 1.5 < r.reaction("LANDING") < 3.0  # and its land at 2 s
    assert [k for _, k in r.client_stops][:2] == ["hover", "land"]


@pytest.mark.rehearsal
def test_ctrl_c_lands_and_a_second_one_cuts_the_motors(drill):
    r = drill("interrupt")
    assert r.reaction("LANDING") < 0.5
    assert r.reaction("EMERGENCY") is not None and r.reaction("EMERGENCY") < 1.5
    kinds = [k for _, k, _ in r.trial.stops]
    assert kinds == ["land", "emergency"]
    assert not r.trial.success


@pytest.mark.rehearsal
def test_geofence_lands(drill):
    r = drill("geofence")
    assert r.reaction("LANDING") < 0.5  # from the fence crossed (truth) to landing
    assert "geofence" in r.trial.stops[0][2]
    assert r.reaction("LANDED") is not None


@pytest.mark.rehearsal
def test_low_battery_lands(drill):
    r = drill("battery")
    assert r.reaction("LANDING") < 0.5
    assert "battery" in r.trial.stops[0][2]


@pytest.mark.rehearsal
def test_sequencer_abort_hovers_reports_then_lands(drill):
    r = drill("abort")
    kinds = [k for _, k, _ in r.trial.stops]
    assert kinds == ["hover", "land"]
    assert "heliport" in r.trial.stops[0][2] and "heliport" in r.trial.failure
    states = [s for _, s in r.transitions]
    i = states.index("HOVERING", states.index("FLYING"))
    assert states[i:] == ["HOVERING", "LANDING", "LANDED"]


# --- the wall clock ---------------------------------------------------------------------------

class VirtualTime:
    def __init__(self):
        self.t = 0.0

    def now(self):
        return self.t

    def sleep(self, s):
        self.t += max(0.0, s)


class FakeCamera:
    """Frames every 1/15 s (rate 0.3 % off), decoded and detected in 2-6 ms."""

    def __init__(self, rng, phase):
        self.frames = [(phase + k / 15.0 * 1.003, rng.uniform(0.002, 0.006))
                       for k in range(2000)]
        self.frame_times = []
        self.i = 0

    def hand_out(self, now):
        out = []
        while self.i < len(self.frames) and sum(self.frames[self.i]) <= now:
            a, p = self.frames[self.i]
            out.append((a, a + p))
            self.i += 1
        self.frame_times = out
        return out


@pytest.mark.parametrize("phase", [0.0, 0.011, 0.029])
def test_the_wall_clock_locks_onto_the_camera(monkeypatch, phase):
    vt = VirtualTime()
    monkeypatch.setattr(trial.time, "sleep", vt.sleep)
    cam = FakeCamera(np.random.default_rng(3), phase + 0.5)
    dt = 0.033
    clock = WallClock(dt, vt.now, cam)
    ticks, waits = [], []
    for k in range(1500):
        ticks.append(clock.tick(k))
        vt.t += 0.001  # (the step's own work)
        waits += [ticks[-1] - a for a, _ in cam.hand_out(ticks[-1])]
    periods = np.diff(ticks)[30:]  # (the first frame, at 0.5 s, sets the phase at once)
    # every period after that within the lock's bound of dt
    assert np.all(np.abs(periods - dt) <= clock.max_shift + 1e-9)
    late = np.array(waits[100:])  # after locking on
    # each frame taken within the lead (p90 of 2..6 ms, + 2 ms) of its arrival, none a
    # whole step late
    assert np.percentile(late, 50) < 0.0085 and late.max() < 0.012


class LateFrames(FakeCamera):
    """Frames of which one in five arrives 1-2.5 ms late (the link's jitter), with the
    client's ``wait_frame`` in virtual time."""

    def __init__(self, rng, phase, vt):
        super().__init__(rng, phase)
        self.vt = vt
        self.frames = [(a + (rng.uniform(0.001, 0.0025) if rng.random() < 0.2 else 0.0), p)
                       for a, p in self.frames]

    def wait_frame(self, arrived_after, timeout):
        nxt = next(((a, p) for a, p in self.frames[self.i:] if a > arrived_after), None)
        if nxt is not None and sum(nxt) <= self.vt.t + timeout:
            self.vt.t = max(self.vt.t, sum(nxt))
        elif nxt is None or sum(nxt) > self.vt.t:
            self.vt.t += timeout


def test_the_step_due_to_take_a_late_frame_waits_for_it(monkeypatch):
    vt = VirtualTime()
    monkeypatch.setattr(trial.time, "sleep", vt.sleep)
    dt = 0.033
    for waiting in (True, False):
        vt.t = 0.0
        cam = LateFrames(np.random.default_rng(5), 0.5, vt)
        clock = WallClock(dt, vt.now, cam, frame_wait=0.003 if waiting else 0.0)
        ticks, waits = [], []
        for k in range(1500):
            ticks.append(clock.tick(k))
            vt.t += 0.001
            waits += [ticks[-1] - a for a, _ in cam.hand_out(ticks[-1])]
        late = np.array(waits[100:])
        periods = np.diff(ticks)[30:]
        if waiting:  # no frame waits a whole step; a period grows by the wait at most
            assert late.max() < 0.015
            assert np.all(np.abs(periods - dt) <= clock.max_shift + 0.003 + 1e-9)
        else:  # (without the wait, some do: the test can fail)
            assert late.max() > 0.025


# --- a rehearsal through both real links, its flight log, replay -------------------------------

@pytest.fixture(scope="module")
def rehearsal(tmp_path_factory):
    """`mpc-landing rehearse` once, its JSON read back."""
    import contextlib
    import io

    folder = tmp_path_factory.mktemp("rehearsal")
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["rehearse", "--scenario", "s0_calm", "--seed", "3", "--address",
                     "127.0.0.10", "--log", str(folder), "--json"])
    report = json.loads(out.getvalue())
    (run,) = report["trials"]
    return code, report, run


@pytest.mark.simavr
@pytest.mark.rehearsal
def test_a_rehearsal_lands_with_measured_centering(rehearsal):
    code, report, run = rehearsal
    assert code == 0 and report["success_measured"] == 1, run
    assert run["success"] and run["centering"] == "measured"
    assert run["touchdown"]["centred"] and run["touchdown_error_m"] < 0.15
    assert run["frames"] > 100 and run["latencies"] > 30
    assert run["stops"] == [] and run["control_state"] == "LANDED"


@pytest.mark.simavr
@pytest.mark.rehearsal
def test_the_rehearsal_replays_bit_for_bit(rehearsal):
    r = replay(rehearsal[2]["log"])
    assert r.steps > 200 and r.identical == r.steps and r.events_identical
    assert r.first_difference is None and r.max_abs_difference == 0.0
    # the accelerometer came through the link (phys_measures) and is in the log
    db = sqlite3.connect(rehearsal[2]["log"])
    n, with_accel = db.execute("SELECT count(*), count(ax) FROM steps WHERE mode = 'track'"
                               ).fetchone()
    assert n > 100 and with_accel == n


@pytest.mark.simavr
@pytest.mark.rehearsal
def test_a_format_1_log_without_the_accelerometer_is_read(rehearsal, tmp_path):
    path = tmp_path / "format1.sqlite"
    src, dst = sqlite3.connect(rehearsal[2]["log"]), sqlite3.connect(path)
    src.backup(dst)
    src.close()
    dst.execute("ALTER TABLE steps DROP COLUMN ax")
    dst.execute("ALTER TABLE steps DROP COLUMN ay")
    dst.execute("UPDATE meta SET value = '1' WHERE key = 'format'")
    dst.commit()
    dst.close()
    r = replay(path)  # the lander flies on without it: its wind estimate differs
    assert r.steps == replay(rehearsal[2]["log"]).steps and r.identical < r.steps


@pytest.mark.simavr
@pytest.mark.rehearsal
def test_replay_finds_a_changed_command_and_plots(rehearsal, tmp_path, capsys):
    path = tmp_path / "tampered.sqlite"
    log = rehearsal[2]["log"]
    src = sqlite3.connect(log)
    dst = sqlite3.connect(path)
    src.backup(dst)
    src.close()
    k = dst.execute("SELECT k FROM steps WHERE mode = 'track' LIMIT 1 OFFSET 50").fetchone()[0]
    dst.execute("UPDATE steps SET cmd_pitch = cmd_pitch + 1e-12 WHERE k = ?", (k,))
    dst.commit()
    dst.close()
    r = replay(path)
    assert r.identical == r.steps - 1 and f"step {k} " in r.first_difference
    png = tmp_path / "trial.png"
    assert main(["replay", str(path), "--plot", str(png), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["identical"] == r.steps - 1 and png.stat().st_size > 10000
    res = trial_result(log)
    assert res.success and res.states[-1][1] == "done"


def test_the_flight_log_refuses_to_overwrite_and_foreign_files(tmp_path):
    p = tmp_path / "x.sqlite"
    FlightLog(p).close()
    with pytest.raises(FlightLogError, match="exists already"):
        FlightLog(p)
    junk = tmp_path / "junk.sqlite"
    rng = np.random.default_rng(0)
    for n in (0, 10, 100, 5000):
        junk.write_bytes(rng.integers(0, 256, n, dtype=np.uint8).tobytes())
        with pytest.raises(FlightLogError):
            replay(junk)
    other = tmp_path / "other.sqlite"
    db = sqlite3.connect(other)
    db.execute("CREATE TABLE t (a)")
    db.commit()
    db.close()
    with pytest.raises(FlightLogError, match="not a flight log"):
        replay(other)
    with pytest.raises(FlightLogError, match="never started"):
        replay(p)


def test_trial_settings_are_validated():
    for field, bad in (("dt", 0.0), ("max_height", -1.0), ("land_battery", 1.5),
                       ("duration", float("inf")), ("min_frames", -1), ("land_rise", 0.0),
                       ("land_retries", 11)):
        with pytest.raises(ValueError, match=field):
            TrialSettings(**{field: bad})


@pytest.mark.rehearsal
def test_the_emulator_process_takes_faults_on_stdin():
    from mpc_landing.links.ardrone import ARDroneClient
    from mpc_landing.trials.rehearsal import EmulatorProcess

    with EmulatorProcess("127.0.0.11", "s0_calm", 0, video=False) as em:
        assert em.ready["prior"]["std"] > 0 and len(em.ready["prior"]["rel"]) == 2
        with ARDroneClient("127.0.0.11", video=False) as c:
            assert c.navdata().battery > 0.9
            em.command("battery 0.12")
            deadline = time.monotonic() + 3.0
            while c.navdata().battery > 0.2 and time.monotonic() < deadline:
                time.sleep(0.05)
            assert c.navdata().battery == pytest.approx(0.12, abs=0.011)
            em.command("silence")
            time.sleep(0.5)
            assert c.navdata_age > 0.3
    assert any(e.get("fault") == "battery 0.12" for e in em.events)


@pytest.mark.simavr
@pytest.mark.rehearsal
def test_fly_command_lands_the_emulator_on_the_simulated_mcu(tmp_path, capsys):
    """`mpc-landing fly` itself, against the emulator (in this process) and the firmware on
    the simulated MCU (its pty is the serial port a real heliport's USB adapter would be)."""
    from mpc_landing.heliport.client import HeliportClient
    from mpc_landing.heliport.firmware import SimulatedHeliport
    from mpc_landing.heliport.protocol import Status
    from mpc_landing.world.scenario import Scenario
    from mpc_landing.world.emulators.drone import EmulatedDrone
    from mpc_landing.world.emulators.ardrone import DroneEmulator
    from mpc_landing.world.emulators.base import EventHeliport

    with SimulatedHeliport(speed=1.0) as sim:
        with HeliportClient(sim.port, timeout=3.0) as hc:
            hc.wait_for(Status.CLOSED, 20.0)  # the power-up sequence
        events = []

        def on_event(e):
            events.append(e)
            if e.get("event") == "jam":
                sim.jam(int(e["flap"]), 1800.0)

        drone = EmulatedDrone(Scenario.load("s0_calm"), 4, heliport=EventHeliport(on_event))
        pr = drone.world.prior
        with DroneEmulator(drone, "127.0.0.12", on_event=on_event, seed=4):
            code = main(["fly", "--drone", "127.0.0.12", "--heliport", sim.port, "--log",
                         str(tmp_path), "--prior", ",".join(f"{v:.3f}" for v in
                                                            (*pr.rel, *pr.velocity)),
                         "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["success"] and out["centering"] == "measured", out
    assert out["control_state"] == "LANDED" and out["stops"] == []
    assert any(e.get("event") == "touchdown" and e["centred"] for e in events)
    r = replay(out["log"])
    assert r.identical == r.steps and r.events_identical


def test_the_autopilot_clock_after_a_stall_starts_again_without_a_burst():
    # PX4 SITL at 5x: behind from its take-off, the loop ran steps 16 ms of simulated time
    # apart for seconds, each of which the controllers took as 33 ms
    from mpc_landing.trials.wallclock import AutopilotClock

    class Vehicle:  # the autopilot's time: it passes while the loop waits
        t = 100.0

        def now(self):
            return self.t

        def wait_until(self, t, timeout):
            self.t = max(self.t, t)
            return True

    v = Vehicle()
    clock = AutopilotClock(0.033, v)
    times = [clock.tick(k) for k in range(5)]
    v.t += 0.5  # a stall of 15 steps
    times += [clock.tick(k) for k in range(5, 12)]
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert gaps[:4] == pytest.approx([0.033] * 4)
    assert gaps[4] == pytest.approx(0.5)  # the stall, once
    assert gaps[5:] == pytest.approx([0.033] * 6)  # then dt again, not back-to-back steps


def test_the_trials_expected_gusts_reach_the_wind_filter(capsys):
    """``--wind-gust-std``: the site's gusts as the lander's wind filter models them (its
    Gauss-Markov air velocity), the rest of the filter's noise model kept."""
    from mpc_landing.onboard.lander import Lander
    from mpc_landing.onboard.wind import WindSettings

    assert trial.lander_settings(TrialSettings()).wind == WindSettings()
    lander = Lander(trial.lander_settings(TrialSettings(wind_gust_std=0.2)))
    assert lander.wind.settings == WindSettings(gust_std=0.2)
    with pytest.raises(ValueError, match="wind_gust_std must be in"):
        TrialSettings(wind_gust_std=0.0)
    # the flight log keeps it for the replay (a log without it: the default)
    from mpc_landing.trials.flightlog import lander_from

    meta = {"lander": {"controller": "mpc", "pad_height": 0.35, "tilt_max": 0.21,
                       "command_delay": 0.1, "wind_gust_std": 0.2}, "start": {"t": 0.0}}
    assert lander_from(meta).wind.settings.gust_std == 0.2
    del meta["lander"]["wind_gust_std"]
    assert lander_from(meta).wind.settings.gust_std == WindSettings().gust_std


def test_a_trial_searches_the_cameras_latency_and_its_log_replays_the_search():
    """A live trial's lander searches 0 .. 0.5 s of unmodelled camera latency (a simulation's
    takes its exact stamps); the flight log keeps the candidates for the replay, a log from
    before the search replays without it, and a damaged list is named."""
    from mpc_landing.onboard.lander import Lander, LanderSettings
    from mpc_landing.onboard.latency import default_extras
    from mpc_landing.trials.flightlog import FlightLogError, lander_from

    assert Lander(trial.lander_settings(TrialSettings())).latency.extras == default_extras()
    assert Lander(LanderSettings()).latency is None
    assert Lander(trial.lander_settings(TrialSettings(latency_search=()))).latency is None
    with pytest.raises(ValueError, match="latency_search"):
        TrialSettings(latency_search=(0.3, 0.1))
    meta = {"lander": {"controller": "mpc", "pad_height": 0.35, "tilt_max": 0.21,
                       "command_delay": 0.1, "latency_search": [0.0, 0.1, 0.2]},
            "start": {"t": 0.0}}
    assert lander_from(meta).latency.extras == (0.0, 0.1, 0.2)
    for bad in ("x", 3, [0.2, 0.1]):
        meta["lander"]["latency_search"] = bad
        with pytest.raises(FlightLogError, match="lander settings or start are damaged"):
            lander_from(meta)
    del meta["lander"]["latency_search"]
    assert lander_from(meta).latency is None
    # the command line's --latency-search: the largest extra latency looked for, 0 for none
    from argparse import Namespace

    from mpc_landing.cli.drone import _settings

    args = Namespace(controller="mpc", max_height=3.0, max_distance=4.0, land_battery=0.2,
                     duration=60.0, command_delay=0.1, mode="offboard", wind_gust_std=1.0,
                     model=None, latency_search=0.2)
    assert _settings(args).latency_search == (0.0, 0.05, 0.1, 0.15, 0.2)
    assert _settings(Namespace(**{**vars(args), "latency_search": 0.0})).latency_search == ()


def test_a_rehearsals_late_camera_changes_the_emulators_latency_only(tmp_path):
    """``rehearse(video_late=...)``: the emulator's scenario is a copy with the camera's latency
    raised, every other value as it was (the link keeps the scenario's latency)."""
    import dataclasses

    from mpc_landing.trials.rehearsal import RehearsalError, _later_camera, rehearse
    from mpc_landing.world.scenario import Scenario

    for name in ("s0_calm", "s1_wind"):
        sc = Scenario.load(name)
        late = Scenario.load(str(_later_camera(name, sc.camera_latency + 0.4, tmp_path)))
        assert late.camera_latency == pytest.approx(sc.camera_latency + 0.4)
        assert dataclasses.replace(late, camera_latency=sc.camera_latency) == sc
    with pytest.raises(RehearsalError, match="video_late must be in"):
        rehearse("s0_calm", video_late=-0.1)


def test_the_guard_asks_for_the_land_mode_only_after_the_settle():
    """Decision mode "sink" (on the pad, settling: SequencerSettings.touchdown_settle) flies the
    lander's level sink and leaves the vehicle in its mode; "land" asks for its landing."""
    from mpc_landing.messages import Command, Decision, Navdata, Sensors
    from mpc_landing.trials.live import TrialSettings
    from mpc_landing.trials.safety import SafetyGuard

    class Drone:
        landed = 0

        def land(self):
            Drone.landed += 1

        def now(self):
            return 0.0

    guard = SafetyGuard(Drone(), TrialSettings(), lambda *a: None)
    nav = Navdata(0.0, 0.0, 0.0, 0.0, (0.0, 0.0), 0.0, 0.03)
    sink = Command(0.0, 0.0, -0.7, 0.0)
    for mode, landed in (("sink", 0), ("sink", 0), ("land", 1)):
        assert guard(0.0, Sensors(0.0, nav), Decision(sink, None, (), (0.0, 0.0), mode)) == sink
        assert Drone.landed == landed


class ClimbingVehicle:
    """A vehicle on a virtual clock (0.05 s a look) that climbs at ``rate`` m/s in each of its
    first ``faulty`` land modes, holds its height in a hold and sinks at 0.5 m/s in a sound
    land mode, down at 0 m."""

    def __init__(self, faulty: int, rate: float = 3.0):
        self.t, self.h, self.mode, self.faulty, self.rate = 0.0, 0.1, "land", faulty, rate
        self.asked = ["land"]

    def now(self):
        self.t += 0.05
        if self.mode == "land":
            self.h = max(0.0, self.h + 0.05 * (self.rate if self.faulty > 0 else -0.5))
        return self.t

    def navdata(self):
        from mpc_landing.messages import Navdata

        return Navdata(0.0, 0.0, 0.0, 0.0, (0.0, 0.0), 0.0, self.h)

    @property
    def control_state(self):
        from mpc_landing.messages import ControlState

        return ControlState.LANDED if self.h == 0.0 and self.mode == "land" else \
            ControlState.FLYING

    def hover(self):
        self.mode, self.faulty = "hold", self.faulty - 1
        self.asked.append("hold")

    def land(self):
        self.mode = "land"
        self.asked.append("land")


@pytest.mark.parametrize("faulty,asked,climbed,last", [
    (0, ["land"], False, None),
    (1, ["land", "hold", "land"], True, "land"),
    (3, ["land", "hold", "land", "hold", "land", "hold"], True, "warning")])
def test_a_vehicle_climbing_in_its_land_mode_is_held_then_landed_afresh(
        faulty, asked, climbed, last):
    """come_down: a climb of land_rise above the lowest height since the request -> hold for
    land_hold, then land afresh, at most land_retries (2) times; then left holding."""
    v, stops = ClimbingVehicle(faulty), []
    guard = trial.SafetyGuard(v, TrialSettings(), lambda *a: stops.append(a))
    assert trial.come_down(v, guard, TrialSettings(landed_timeout=10.0)) is climbed
    assert v.asked == asked
    assert (stops[-1][1] if stops else None) == last
    assert all("climbing in its land mode" in d for _, k, d in stops if k == "hover")
    if faulty <= 2:
        assert v.control_state.name == "LANDED"
    else:  # (left holding: each of its 3 climbs stopped within land_rise and 4 looks)
        assert v.mode == "hold" and v.h < 0.1 + 3 * (0.5 + 4 * 0.15)


def test_the_guard_holds_a_vehicle_that_climbs_while_it_asks_for_the_land_mode():
    """On the pad the lander asks for the land mode every step ("land"); a vehicle that rises
    land_rise above its lowest since is held, and the flight ends (come_down goes on)."""
    from mpc_landing.messages import Command, Decision, Navdata, Sensors

    v, stops = ClimbingVehicle(1), []
    guard = trial.SafetyGuard(v, TrialSettings(), lambda *a: stops.append(a))
    land = Command()
    for k, altitude in enumerate((0.05, 0.02, 0.02, 0.3, 0.5, 0.55)):
        nav = Navdata(0.0, 0.0, 0.0, 0.0, (0.0, 0.0), 0.0, altitude)
        out = guard(0.1 * k, Sensors(0.1 * k, nav), Decision(land, None, (), (0.0, 0.0), "land"))
        assert (out is None) == (altitude == 0.55)
    assert guard.stop == "hold" and v.asked[-1] == "hold"
    assert [k for _, k, _ in stops] == ["hover"] and "0.53 m above" in stops[0][2]


def test_the_cli_geofence_default_is_the_trials_and_clears_the_search():
    """`fly --max-height`'s default is TrialSettings.max_height, above the sequencer's highest
    search with room for an autopilot's overshoot (PX4 overshot a 3 m fence by 0.18 m)."""
    import argparse

    from mpc_landing.cli.drone import _trial_options
    from mpc_landing.onboard.states import SequencerSettings

    p = argparse.ArgumentParser()
    _trial_options(p)
    args, _ = p.parse_known_args([])
    assert args.max_height == TrialSettings().max_height
    assert TrialSettings().max_height >= SequencerSettings().max_search_height + 0.5
