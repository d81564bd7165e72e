"""The truth firewall: the part that flies (onboard/, control/) imports nothing of the
simulated world, and the lander flies from plain sensor data alone."""

import ast
import math
from pathlib import Path

import pytest

from mpc_landing.messages import HeliportReplies
from mpc_landing.messages import Decision, Sensors
from mpc_landing.onboard.lander import Lander, LanderSettings
from mpc_landing.messages import Command, ControlState, Navdata

PKG = Path(__file__).resolve().parents[1] / "mpc_landing"
FORBIDDEN = ("mpc_landing.world", "mpc_landing.thesis", "mpc_landing.trials.loop")


def _imports(path: Path) -> set[str]:
    """The mpc_landing modules ``path`` imports (absolute names), at any depth of the file."""
    mod = ".".join(("mpc_landing",) + path.relative_to(PKG).with_suffix("").parts)
    pkg = mod.split(".")[:-1] if path.name != "__init__.py" else mod.split(".")
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("mpc_landing")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[:len(pkg) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name.startswith("mpc_landing"):
                out.add(name)
                out |= {f"{name}.{a.name}" for a in node.names}
    return out


def _file(module: str) -> Path | None:
    rel = Path(*module.split(".")[1:])
    for p in (PKG / rel.with_suffix(".py"), PKG / rel / "__init__.py"):
        if p.is_file():
            return p
    return None


def _closure(start: Path) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for name in _imports(todo.pop()):
            f = _file(name)
            if f is not None and name not in seen:
                seen.add(name)
                todo.append(f)
    return seen


@pytest.mark.parametrize("path", sorted((PKG / "onboard").glob("*.py"))
                         + sorted((PKG / "control").glob("*.py")), ids=lambda p: p.name)
def test_the_part_that_flies_imports_nothing_of_the_simulator(path):
    bad = sorted(m for m in _closure(path) if m.startswith(FORBIDDEN))
    assert not bad, f"{path.name} imports (directly or through others) {bad}"


def test_the_walk_sees_a_forbidden_import(tmp_path):
    # the checker itself: the loop (which builds the world) is caught
    assert any(m.startswith("mpc_landing.world") for m in _closure(PKG / "loop.py"))


def _nav(t, altitude, state=ControlState.FLYING, yaw_rate=0.0):
    return Navdata(t, 0.0, 0.0, 0.0, (0.0, 0.0), 0.0, altitude, yaw_rate, state, 1.0)


def test_the_lander_flies_from_plain_sensor_data():
    lander = Lander(LanderSettings(controller="lqr-k3", pad_height=0.35))
    lander.start(0.0, prior_rel=(0.5, 0.0))
    d = lander.step(0.0, Sensors(0.0, _nav(0.0, 0.4)))
    assert isinstance(d, Decision) and isinstance(d.command, Command)
    assert d.command.vz > 0 and lander.sequencer.state.value == "takeoff"  # climbs
    # at take-off height it asks the heliport to open, then polls the status
    d = lander.step(0.033, Sensors(0.033, _nav(0.033, 1.35)))
    assert d.heliport == "open"
    d = lander.step(0.066, Sensors(0.066, _nav(0.066, 1.35), heliport=HeliportReplies()))
    assert d.heliport == "status"
    d = lander.step(0.1, Sensors(0.1, _nav(0.1, 1.35), heliport=HeliportReplies(status="O")))
    assert [e.state.value for e in d.events] == ["acquire"]


def test_the_lander_uses_the_navdata_yaw_rate():
    # the filter's relative yaw integrates the drone's yaw rate from navdata, nothing else
    lander = Lander(LanderSettings(controller="lqr-k3"))
    lander.start(0.0, prior_rel=(0.5, 0.0))
    for k in range(31):
        lander.step(k * 0.033, Sensors(k * 0.033, _nav(k * 0.033, 1.0, yaw_rate=0.5)))
    psi = lander.estimator.mean[4]  # pad yaw - drone yaw
    assert psi == pytest.approx(-0.5 * 30 * 0.033, rel=1e-9)


@pytest.mark.parametrize("field, value", [("controller", "nope"), ("pad_height", -1.0),
                                          ("tilt_max", 0.0), ("command_delay", math.nan),
                                          ("navdata_history", 0.0)])
def test_lander_settings_name_the_bad_field(field, value):
    with pytest.raises(ValueError, match=field if field != "controller" else "unknown"):
        LanderSettings(**{field: value})


@pytest.mark.parametrize("field, value", [("frame_rate", -15.0), ("frame_rate", 0.0),
                                          ("latency", -0.1), ("outlier_rate", 1.5),
                                          ("min_height", 5.0), ("latency", math.inf)])
def test_fix_model_params_name_the_bad_field(field, value):
    from mpc_landing.vision.fixmodel import FixModelParams

    with pytest.raises(ValueError, match=field):
        FixModelParams(**{field: value})


@pytest.mark.parametrize("field, value", [("approach_height", -1.0), ("final_height", 0.0),
                                          ("max_retries", -1), ("max_retries", 1.5),
                                          ("go_margin", 2.0), ("min_battery", 1.0),
                                          ("timeouts", {})])
def test_sequencer_settings_name_the_bad_field(field, value):
    from mpc_landing.onboard.sequencer import SequencerSettings

    with pytest.raises(ValueError, match=field):
        SequencerSettings(**{field: value})


def test_settings_are_frozen_and_hold_no_mutable_containers():
    import dataclasses

    from mpc_landing.onboard.sequencer import SequencerSettings, State

    s = SequencerSettings()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.approach_height = 2.0
    assert hash(s) == hash(SequencerSettings())  # every field hashable: nothing mutable
    t = s.with_timeout(State.APPROACH, math.inf)
    assert dict(t.timeouts)[State.APPROACH] == math.inf and dict(s.timeouts)[State.APPROACH] == 30


@pytest.mark.parametrize("field, value, message", [
    ("start", "abc", "start: must be 3 numbers"), ("start", (1.0, 2.0), "start: must be 3"),
    ("start", (1.0, 2.0, 3.0, 4.0), "start: must be 3"), ("blackout", (1.0,), "blackout"),
    ("duration", "long", "duration: must be a number"), ("duration", math.nan, "finite"),
    ("duration", 0.0, r"duration: must be in \(0"), ("camera_latency", -3.0, "camera_latency"),
    ("camera_outliers", -0.5, "camera_outliers"), ("robot_speed", 1e12, "robot_speed"),
    ("robot", "hovercraft", "robot: must be one of"), ("duration", True, "a number")])
def test_scenario_names_the_bad_field(field, value, message):
    from mpc_landing.world.scenario import Scenario, ScenarioError

    with pytest.raises(ScenarioError, match=message):
        Scenario(**{field: value})


def test_land_json_records_seed_scenario_and_controller(capsys):
    import json

    from mpc_landing.cli import main

    main(["land", "--scenario", "static", "--seed", "4", "--controller", "lqr-k3", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert out["seed"] == 4 and out["controller"] == "lqr-k3" and out["scenario"] == "static"
    assert out["scenario_values"]["camera_latency"] == 0.075
    assert out["scenario_values"]["start"] == [-1.0, 0.6, 0.4]
