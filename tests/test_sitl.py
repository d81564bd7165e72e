"""Landings on real autopilots in SITL (issue 32): ArduCopter 4.6 and PX4 1.17 fly the vehicle
with their own physics and EKF; the lander flies it over MAVLink on the autopilot's clock.

These run when ``ARDUPILOT_SITL`` / ``PX4_SITL`` name the binaries (``.ci/run`` sets them to
``../shared/``'s builds when those exist); without them they skip, saying how to get each.
Every socket is on loopback, every wait bounded (the rehearsal's own timeouts).
"""

from __future__ import annotations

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


@pytest.mark.parametrize("kind,mode", [("ardupilot-sitl", "offboard"),
                                       ("ardupilot-sitl", "target"),
                                       ("px4-sitl", "offboard"), ("px4-sitl", "target")])
def test_a_sitl_rehearsal_lands_and_centres(kind, mode):
    """The MPC (offboard) or the autopilot's own precision landing (target) lands on the
    standing pad: the touchdown from SITL's truth within the centering's working space, and
    the flaps' positions measured by the firmware on the simulated MCU."""
    from mpc_landing.trials.sitl import rehearse_sitl

    binary = _binary(kind)
    r = rehearse_sitl(kind, SCENARIO, seed=1, controller="mpc", mode=mode, sitl=binary,
                      speedup=5.0, mechanics="surrogate")
    assert r.trial.success, (r.trial.failure, r.trial.states)
    assert r.trial.centering == "measured"
    assert r.touchdown is not None and r.touchdown["centred"]
    assert r.error_m < 0.15  # m: within the working space at any yaw (Table 2: >= 0.197 m)
    assert r.touchdown["fixes"] > 10  # the camera saw the pad from SITL's truth
