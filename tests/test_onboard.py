"""The truth firewall: the part that flies (onboard/, control/) imports nothing of the
simulated world, and the lander flies from plain sensor data alone."""

import ast
import math
from pathlib import Path

import pytest

from mpc_landing.heliport.link import HeliportReplies
from mpc_landing.onboard.lander import Decision, Lander, LanderSettings, Sensors
from mpc_landing.vehicle.base import Command, ControlState, Navdata

PKG = Path(__file__).resolve().parents[1] / "mpc_landing"
FORBIDDEN = ("mpc_landing.sim", "mpc_landing.thesis", "mpc_landing.loop")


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
    assert any(m.startswith("mpc_landing.sim") for m in _closure(PKG / "loop.py"))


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
