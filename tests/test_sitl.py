"""Landings on real autopilots in SITL (issue 32): ArduCopter 4.6 and PX4 1.17 fly the vehicle
with their own physics and EKF; the lander flies it over MAVLink on the autopilot's clock.

These run when ``ARDUPILOT_SITL`` / ``PX4_SITL`` name the binaries (``.ci/run`` sets them to
the CI machine's builds when those exist); without them they skip, saying how to get each.
Every socket is on loopback, every wait bounded (the rehearsal's own timeouts).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from mpc_landing.world.sitl import KINDS, SitlError, SitlProcess, sitl_binary

pytestmark = pytest.mark.sitl
SCENARIO = Path(__file__).parent.parent / "experiments" / "sitl_standing.toml"
DECK = SCENARIO.with_name("sitl_deck.toml")  # ArduPilot's moving deck (SIM_SHIP_*)


def _binary(kind: str):
    try:
        return sitl_binary(kind)
    except SitlError as exc:
        pytest.skip(str(exc))


def test_a_missing_binary_says_how_to_build_one(monkeypatch, tmp_path):
    for kind, k in KINDS.items():
        monkeypatch.delenv(k.env, raising=False)
        with pytest.raises(SitlError, match=f"set {k.env}.*{'waf' if 'ardu' in kind else 'make px4_sitl_default'}"):
            sitl_binary(kind)
        with pytest.raises(SitlError, match="not an executable"):
            sitl_binary(kind, tmp_path / "nothing")


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_the_autopilot_ends_with_its_parent(kind, tmp_path):
    """A parent killed outright (SIGKILL: no atexit, no finally) takes the SITL with it, and a
    stopped SITL leaves no scratch directory."""
    binary = _binary(kind)
    script = tmp_path / "parent.py"
    script.write_text(textwrap.dedent(f"""
        import sys, time
        from mpc_landing.world.sitl import SitlProcess
        p = SitlProcess({kind!r}, {str(binary)!r}, instance=7).start()
        print(p.proc.pid, p.scratch, flush=True)
        time.sleep(60)
    """))
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    try:
        pid, scratch = parent.stdout.readline().split()
        pid = int(pid)
        os.kill(pid, 0)  # (running)
        parent.send_signal(signal.SIGKILL)
        parent.wait(5)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and _alive(pid):
            time.sleep(0.05)
        assert not _alive(pid), "the SITL outlived its parent"
    finally:
        parent.kill()
        parent.wait(5)
    p = SitlProcess(kind, binary, instance=8).start()
    scratch = p.scratch
    assert p.alive() and scratch.is_dir()
    p.stop()
    assert not p.alive() and not scratch.exists()
    p.stop()  # (twice is fine)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


MODELS = Path(__file__).parent.parent / "experiments" / "models"


@pytest.mark.parametrize("pad", ["standing", "deck"])
@pytest.mark.parametrize("mode", ["offboard", "target"])
def test_ardupilot_sitl_lands_and_centres(mode, pad):
    """ArduCopter 4.6 SITL: the MPC on the vehicle's identified model (offboard), or
    ArduPilot's own precision landing on the streamed pad (target), lands on the standing pad
    and on ArduPilot's moving deck: the touchdown from SITL's truth within the centering's
    working space, the flaps' positions measured by the firmware on the simulated MCU."""
    from mpc_landing.model import VehicleModel
    from mpc_landing.trials.sitl import rehearse_sitl

    binary = _binary("ardupilot-sitl")
    model = VehicleModel.load(MODELS / "ardupilot-sitl.toml") if mode == "offboard" else None
    samples = []
    r = rehearse_sitl("ardupilot-sitl", SCENARIO if pad == "standing" else DECK, seed=1,
                      controller="mpc", mode=mode, sitl=binary, speedup=5.0, instance=3,
                      mechanics="surrogate", model=model, observe=samples.append)
    assert r.trial.success, (r.trial.failure, r.trial.states)
    if pad == "deck":
        # the deck carried the vehicle before its take-off (0.5 m/s from the boot), and the
        # vehicle came down moving with it (SITL's truth)
        assert math.hypot(samples[0].x - samples[-1].x, samples[0].y - samples[-1].y) > 10.0
        down = next(s for s in samples if s.t >= r.touchdown["t"])
        assert math.hypot(down.vx, down.vy) == pytest.approx(0.5, abs=0.1)
        assert r.touchdown["speed"] < 0.2  # m/s, relative to the deck
    assert r.trial.centering == "measured"
    assert r.touchdown is not None and r.touchdown["centred"]
    assert r.error_m < 0.1  # m: half the working space at 0 deg (Table 2: 0.197 m)
    assert r.touchdown["fixes"] > 10  # the camera saw the pad from SITL's truth


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_identify_gives_a_quadrotor_unlike_the_ar_drone(kind):
    """Step responses on the real autopilot, fitted in the thesis's form: a tilt loop far
    faster than the AR.Drone's (1.08 s) with a speed per tilt near what g tan(tilt) and drag
    give, and fits good enough to fly on.  The reference is physics, not this code: a
    quadrotor accelerates at g per rad of tilt, so speed/tilt = g x its velocity time
    constant."""
    from mpc_landing.model import AR_DRONE
    from mpc_landing.trials.identify import identify_sitl

    binary = _binary(kind)
    # (on the EKF's own velocity: with the link's aid from the local position, PX4 SIH's
    # roll-velocity fit at speed-up 5 fell to 18-27 % and its acceleration per tilt spread
    # over 10.8-12.1 m/s^2, 7.2-8.1 at 2; the physics is checked on the plain signal)
    model, fits, rec = identify_sitl(kind, binary, 5.0, instance=4, velocity_tau=0.0)
    assert 0.05 < model.tilt_time_constant < 0.5 < AR_DRONE.tilt_time_constant
    accel_per_tilt = model.speed_per_tilt / model.velocity_time_constant  # m/s^2 per rad
    assert accel_per_tilt == pytest.approx(9.81, rel=0.25)
    assert min(fits["pitch_fit_tilt_pct"], fits["roll_fit_tilt_pct"]) > 80
    assert 0 <= model.delay <= 0.2 and 0.1 < model.vz_time_constant < 2
    assert len(rec.t) > 300
    # the odometry against SITL's own truth: PX4 SIH's EKF velocity is off by tenths of a m/s
    # (the pad filter then carries it as states), ArduCopter's within the white noise
    from mpc_landing.trials.identify import ODOMETRY_WHITE
    rms = fits["odometry_error_rms_m_s"]
    if kind == "px4-sitl":
        assert rms > ODOMETRY_WHITE and model.odometry_bias_std == pytest.approx(rms)
    else:
        assert rms < ODOMETRY_WHITE and model.odometry_bias_std == 0.0
    # and its attitude's (a camera fix is cast with it): PX4 SIH's EKF 0.02-0.03 rad off,
    # ArduCopter's within the AR.Drone's assumed 0.005
    from mpc_landing.trials.identify import ATTITUDE_STD
    att = fits["attitude_error_rms_rad"]
    if kind == "px4-sitl":
        assert att > 2 * ATTITUDE_STD and model.attitude_std == pytest.approx(att)
    else:
        assert att < ATTITUDE_STD and model.attitude_std == ATTITUDE_STD
    # its altitude is its EKF's fusion: the lander reads it as it is (no sonar filter)
    assert model.altitude_std == 0.0
    # its contact by height: an autopilot's EKF height on the pad, not the AR.Drone's sonar
    from mpc_landing.links.mavlink.client import MavlinkVehicle
    assert model.contact_height == MavlinkVehicle.contact_height == 0.06
