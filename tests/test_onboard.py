"""The layers (docs/architecture.md): the part that flies (onboard/, control/) imports neither
the links nor the simulated world nor pyserial; the links never import the world or its
emulators; no import runs from a lower layer to a higher one, and no files import each other
in a circle.  The walk reads the imports (at any depth of a file, lazy ones included); a fresh
interpreter checks what an import really loads.  And the lander flies from plain sensor data."""

import ast
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from mpc_landing.messages import (Command, ControlState, Decision, HeliportReplies, Navdata,
                                  Sensors)
from mpc_landing.onboard.lander import Lander, LanderSettings

PKG = Path(__file__).resolve().parents[1] / "mpc_landing"
# what the part that flies must not reach (the world, the links, orchestration, the thesis's
# reproduction, the serial port)
FORBIDDEN = ("mpc_landing.world", "mpc_landing.links", "mpc_landing.trials",
             "mpc_landing.thesis", "mpc_landing.study", "mpc_landing.cli", "serial")
# bottom to top; a module may import its own layer and those below
LAYERS = (("__init__", "units", "tomlfile", "stats"), ("messages",), ("model",),
          ("control", "vision", "protocols", "heliport"), ("onboard",), ("links",), ("world",),
          ("trials",), ("study", "thesis", "bench"), ("cli",))  # (__init__: the face, DATA)
THIRD_PARTY = ("serial",)  # outside packages the walk follows too


def _module(path: Path) -> str:
    parts = path.relative_to(PKG).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(("mpc_landing",) + parts)


def _imports(path: Path) -> set[str]:
    """The modules ``path`` imports (absolute names; mpc_landing's and :data:`THIRD_PARTY`),
    at any depth of the file."""
    mod = _module(path)
    pkg = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
    out = set()

    def keep(name):
        return name.startswith("mpc_landing") or name.split(".")[0] in THIRD_PARTY

    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if keep(a.name)}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[:len(pkg) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if keep(name):
                out.add(name)
                out |= {f"{name}.{a.name}" for a in node.names
                        if _file(f"{name}.{a.name}") is not None}
    return out


def _file(module: str) -> Path | None:
    if not module.startswith("mpc_landing"):
        return None
    parts = module.split(".")[1:]
    if not parts:
        return PKG / "__init__.py"
    rel = Path(*parts)
    for p in (PKG / rel.with_suffix(".py"), PKG / rel / "__init__.py"):
        if p.is_file():
            return p
    return None


def _closure(start: Path) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for name in _imports(todo.pop()):
            if name in seen:
                continue
            seen.add(name)
            f = _file(name)
            if f is not None:
                todo.append(f)
    return seen


FLIES = sorted((PKG / "onboard").glob("*.py")) + sorted((PKG / "control").glob("*.py"))
LINKS = sorted((PKG / "links").rglob("*.py"))


@pytest.mark.parametrize("path", FLIES, ids=lambda p: p.name)
def test_the_part_that_flies_imports_neither_links_nor_world_nor_pyserial(path):
    bad = sorted(m for m in _closure(path) if m.startswith(FORBIDDEN))
    assert not bad, f"{path.name} imports (directly or through others) {bad}"


@pytest.mark.parametrize("path", LINKS, ids=lambda p: str(p.relative_to(PKG)))
def test_the_links_never_import_the_world_or_its_emulators(path):
    bad = sorted(m for m in _closure(path)
                 if m.startswith(("mpc_landing.world", "mpc_landing.trials")) or "emulat" in m)
    assert not bad, f"{path.relative_to(PKG)} imports (directly or through others) {bad}"


def test_the_walk_sees_a_forbidden_import():
    # the checker itself: the simulated landing (which builds the world) and the heliport's
    # serial driver are caught
    assert any(m.startswith("mpc_landing.world") for m in _closure(PKG / "trials/simulated.py"))
    assert "serial" in _closure(PKG / "heliport/link.py")


def _layer(module: str) -> int:
    top = module.split(".")[1] if module.count(".") else "__init__"
    for i, names in enumerate(LAYERS):
        if top in names:
            return i
    raise AssertionError(f"{module}: in no layer of LAYERS (add it)")


def _graph() -> dict[str, set[str]]:
    files = sorted(PKG.rglob("*.py"))
    return {_module(f): {m for m in _imports(f) if _file(m) is not None} - {_module(f)}
            for f in files}


def test_no_import_runs_up_a_layer():
    up = sorted(f"{a} -> {b}" for a, deps in _graph().items() for b in deps
                if _layer(b) > _layer(a) and not b.startswith(a + "."))
    assert not up, "imports from a lower layer to a higher one:\n" + "\n".join(up)


def test_no_circle_of_files():
    graph = _graph()
    # a package's __init__ importing its own modules is its face, not a circle
    edges = {a: {b for b in deps if not b.startswith(a + ".")} for a, deps in graph.items()}
    index, low, stack, on, circles = {}, {}, [], set(), []

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    assert not circles, f"files importing each other in a circle: {circles}"


# What an import really loads, in a fresh interpreter.  The modules are found by the class they
# define, so the same check runs on any layout (it fails on 30cb691's: the AR.Drone client
# loaded the simulated world, the lander pyserial).
ROLES = {"Lander": "serial", "ARDroneClient": "world", "MavlinkVehicle": "world",
         "RobotLink": "world", "H264StreamCamera": "world"}


def _defining(cls: str) -> str:
    for f in sorted(PKG.rglob("*.py")):
        if re.search(rf"^class {cls}\b", f.read_text(), re.M):
            return _module(f)
    raise AssertionError(f"no module defines {cls}")


@pytest.mark.parametrize("cls", sorted(ROLES))
def test_an_import_loads_no_simulator_and_the_lander_no_pyserial(cls):
    module = _defining(cls)
    code = f"import json, sys, {module}; print(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, cwd=PKG.parent)
    assert out.returncode == 0, out.stderr
    loaded = json.loads(out.stdout)
    leaks = [m for m in loaded if re.match(r"mpc_landing\.(sim|world)(\.|$)", m)
             or "emulat" in m]
    if ROLES[cls] == "serial":
        leaks += [m for m in loaded if m == "serial" or m.startswith(("mpc_landing.links",
                                                                     "mpc_landing.vehicle"))]
    assert not leaks, f"importing {module} loads {leaks}"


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
                                          ("navdata_history", 0.0),
                                          ("latency_search", (0.2, 0.1)),
                                          ("latency_search", (0.0, 0.0)),
                                          ("latency_search", (0.0, 2.5)),
                                          ("latency_search", (0.0, math.nan))])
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
