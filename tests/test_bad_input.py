"""Bad input at the edge: every command option and every scenario key, checked before any
work starts.  Each case must end in exit code 2 and one line on stderr that names the option or
key, never a traceback and never a file written.  Plus a property test of the scenario loader:
any TOML it is given either loads or raises ScenarioError."""

import json
import math
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpc_landing.cli import main
from mpc_landing.world.scenario import _RANGES, Scenario, ScenarioError


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) \
            else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def _scenario_file(tmp: Path, text: str | bytes, name: str = "s.toml") -> str:
    p = tmp / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return str(p)


# --- command options: (argv, what the message must name) --------------------------------------
OPTIONS = [
    (["bench", "loop", "--seconds", v], "--seconds") for v in ("0", "-1", "nan", "inf", "x")
] + [
    (["bench", "vision", "--frames", v], "--frames") for v in ("0", "-3", "2.5", "x")
] + [
    (["bench", "estimator", "--steps", v], "--steps") for v in ("0", "-1", "x")
] + [
    (["bench", "mpc", "--steps", "1"], "--steps"), (["bench", "mpc", "--do-mpc-steps", "-3"],
                                                     "--do-mpc-steps"),
] + [
    (["vision", "calibrate", "--frames", v], "--frames") for v in ("0", "-4", "x")
] + [
    (["vision", "calibrate", "--seed", "-1"], "--seed"),
    (["vision", "calibrate", "--detector", "nope"], "--detector"),
] + [
    (["heliport", "sim", "--speed", v], "--speed") for v in ("0", "-2", "nan", "inf", "1e9")
] + [
    (["heliport", cmd, "--port", "/dev/null", "--timeout", v], "--timeout")
    for cmd in ("status", "positions", "open") for v in ("0", "nan", "inf", "-1")
] + [
    (["heliport", "status", "--port", "/nonexistent/tty"], "serial port"),
    (["heliport", "set", "--port", "/dev/null", "1", "2"], "four positions"),
    (["land", "--seed", "-1"], "--seed"), (["land", "--seed", "1.5"], "--seed"),
    (["land", "--seeds", "0"], "--seeds"), (["land", "--seeds", "-5"], "--seeds"),
    (["land", "--seeds", "2", "--workers", "0"], "--workers"),
    (["land", "--seeds", "2", "--heliport", "firmware"], "--seeds"),
    (["land", "--plot", "{tmp}/figure.txt"], "--plot"),
    (["land", "--plot", "{tmp}"], "--plot"),
    (["land", "--plot", "{tmp}/no/such/folder/f.png"], "--plot"),
    (["land", "--controller", "nope"], "--controller"),
    (["land", "--scenario", "no-such-scenario"], "not found"),
    (["vision", "render", "--pose", "1,2", "--out", "{tmp}/r.png"], "--pose"),
    (["vision", "render", "--pose", "0,0,-1,0", "--out", "{tmp}/r.png"], "--pose"),
    (["vision", "render", "--pose", "0,0,nan,0", "--out", "{tmp}/r.png"], "--pose"),
    (["vision", "render", "--pose", "0,0,1,0", "--out", "{tmp}/r.txt"], "--out"),
    (["vision", "render", "--pose", "0,0,1,0", "--out", "{tmp}"], "--out"),
    (["vision", "render", "--pose", "0,0,1,0", "--out", "{tmp}/r.png", "--noise", "-1"],
     "--noise"),
    (["vision", "render", "--pose", "0,0,1,0", "--out", "{tmp}/r.png", "--gain", "nan"],
     "--gain"),
    (["vision", "render", "--pose", "0,0,1,0", "--out", "{tmp}/r.png", "--camera", "x"],
     "--camera"),
    (["vision", "detect", "{tmp}/missing.png"], "image"),
    (["vision", "detect", "{tmp}"], "image"),
    (["vision", "detect", "{tmp}/binary.toml"], "IMAGE"),
    (["reproduce", "--tables", "{tmp}/binary.toml", "--out", "{tmp}/rep"], "--tables"),
    (["reproduce", "--tables", "{tmp}/missing.csv"], "--tables"),
    (["reproduce", "--out", "{tmp}/binary.toml"], "--out"),
    (["compare", "--seed", "-2"], "--seed"), (["compare", "--scenario", "nope"], "--scenario"),
    (["compare", "--plots", "{tmp}/binary.toml"], "--plots"),
    (["tune", "lqr", "--q", "1,2,nan"], "--q"), (["tune", "lqr", "--r", "inf"], "--r"),
    # 30cb691: these two slipped through (an LQ solve of over 25 s; a pose 1e300 m away)
    (["tune", "lqr", "--q", "1e308,1e308,1e308"], "--q"),
    (["tune", "lqr", "--q", "1e8,1e8,1e8", "--r", "1e-8"], "--q / --r"),
    (["vision", "render", "--pose", "1e300,0,1,0", "--out", "{tmp}/x.png"], "--pose"),
    (["vision", "render", "--pose", "0,0,1,1e300", "--out", "{tmp}/x.png"], "--pose"),
    # live trials: never a non-loopback emulator, every option checked before a socket opens
    (["drone", "emulate", "--address", "10.0.0.1"], "loopback"),
    (["drone", "emulate", "--address", "192.168.1.1"], "loopback"),
    (["drone", "emulate", "--address", "nope"], "IPv4"),
    (["drone", "emulate", "--scenario", "no-such-scenario"], "not found"),
    (["drone", "emulate", "--seed", "-1"], "--seed"),
    (["rehearse", "--address", "192.168.1.1"], "loopback"),
    (["rehearse", "--runs", "0"], "--runs"), (["rehearse", "--max-height", "0"], "--max-height"),
    (["rehearse", "--scenario", "no-such-scenario"], "not found"),
    (["rehearse", "--log", "{tmp}/binary.toml"], "--log"),
    (["fly", "--heliport", "/dev/null", "--prior", "1,2,3"], "--prior"),
    (["fly", "--heliport", "/dev/null", "--prior", "1,nan"], "--prior"),
    (["fly", "--heliport", "/dev/null", "--land-battery", "2"], "--land-battery"),
    (["fly", "--heliport", "/dev/null", "--duration", "inf"], "--duration"),
    (["fly", "--heliport", "/dev/null", "--max-distance", "-1"], "--max-distance"),
    (["fly", "--heliport", "/dev/null", "--video-latency", "nan"], "--video-latency"),
    (["fly", "--heliport", "/dev/null", "--latency-search", "2"], "--latency-search"),
    (["rehearse", "--latency-search", "-0.1"], "--latency-search"),
    (["fly", "--heliport", "/dev/null", "--log", "{tmp}/binary.toml"], "--log"),
    (["fly", "--heliport", "/nonexistent/tty"], "serial port"),
    (["fly"], "--heliport"),
    (["drone", "emulate", "--mavlink", "udp:10.0.0.1:14540"], "loopback"),
    (["drone", "emulate", "--mavlink", "tcp:127.0.0.1:5760"], "endpoint"),
    (["drone", "emulate", "--mavlink", "udp:127.0.0.1:14540", "--autopilot", "inav"],
     "--autopilot"),
    (["drone", "emulate", "--mavlink", "udp:127.0.0.1:14540", "--port", "0"], "--port"),
    (["fly", "--heliport", "/dev/null", "--mode", "target"], "--mavlink"),
    (["fly", "--heliport", "/dev/null", "--mavlink", "udp:nowhere:1"], "endpoint"),
    (["fly", "--heliport", "/dev/null", "--mavlink", "udpin:127.0.0.1:14999"], "--camera"),
    (["fly", "--heliport", "/dev/null", "--mavlink", "udpin:127.0.0.1:14999", "--camera",
      "tcp:nope"], "HOST:PORT"),
    (["fly", "--heliport", "/dev/null", "--mavlink", "udpin:127.0.0.1:14999", "--camera",
      "{tmp}/no-such-video.mp4"], "cannot open"),
    (["fly", "--heliport", "/dev/null", "--robot", "x"], "--robot"),
    (["rehearse", "--vehicle", "ardrone", "--mode", "target"], "--mode target"),
    (["rehearse", "--vehicle", "px4", "--port", "80"], "--port"),
    (["rehearse", "--vehicle", "bebop"], "--vehicle"),
    (["replay", "{tmp}/missing.sqlite"], "does not exist"),
    (["replay", "{tmp}/binary.toml"], "not a flight log"),
    (["replay", "{tmp}/binary.toml", "--plot", "{tmp}/x.txt"], "--plot"),
]

# --- scenario keys: each scalar out of its range or of the wrong type, and the vectors -------
SCENARIOS = [
    (f"{key} = {bad}", key) for key, (_, lo, hi, _) in _RANGES.items()
    for bad in ('"abc"', "nan", "inf", repr(lo - 1.0), repr(hi * 10 + 1))
] + [
    ('start = "abc"', "start"), ("start = [1, 2]", "start"), ("start = [1, 2, 3, 4]", "start"),
    ("start = [0, 0, -1]", "start"), ('start = [0, "a", 1]', "start"),
    ("blackout = [1.0]", "blackout"), ("blackout = [0.2, 1.0]", "blackout"),
    ("wind_mean = [1]", "wind_mean"), ("wind_mean = [20, 0]", "wind_mean"),
    ('robot = "teleport"', "robot"), ('name = ""', "name"), ("name = 5", "name"),
    ("lighting = 3", "lighting"), ("lighting = {gain = 0}", "lighting.gain"),
    ("lighting = {colour = 1}", "lighting"),
    ('robot = "waypoints"\nrobot_speed = 1.0\nrobot_waypoints = [[0, 0]]', "robot_waypoints"),
    ('robot = "waypoints"\nrobot_speed = 1.0\nrobot_waypoints = [[0, 0], [0, 0]]',
     "robot_waypoints"),
    ('robot = "waypoints"\nrobot_waypoints = [[0, 0], [1, 0]]', "robot_speed"),
    ("robot_waypoints = [[0, 0], [1, 0]]", "robot_waypoints"),
    ("speed_of_light = 3", "unknown field"), ("duration = ", "not valid TOML"),
]


@pytest.fixture
def tmp(tmp_path):
    (tmp_path / "binary.toml").write_bytes(bytes(range(256)) * 3)
    return tmp_path


def _run(capsys, argv) -> tuple[int, str]:
    code = main(argv)
    err = capsys.readouterr().err
    return code, err


def _check(code, err, needle, tmp: Path, before: set):
    assert code == 2, err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    assert needle in err, err
    assert {p for p in tmp.rglob("*")} == before  # nothing written


@pytest.mark.parametrize("argv, needle", OPTIONS, ids=[" ".join(a) for a, _ in OPTIONS])
def test_bad_option(capsys, tmp, argv, needle):
    before = set(tmp.rglob("*"))
    code, err = _run(capsys, [a.format(tmp=tmp) for a in argv])
    _check(code, err, needle, tmp, before)


@pytest.mark.parametrize("text, needle", SCENARIOS, ids=[t for t, _ in SCENARIOS])
def test_bad_scenario_key(capsys, tmp, text, needle):
    path = _scenario_file(tmp, text + "\n")
    before = set(tmp.rglob("*"))
    code, err = _run(capsys, ["land", "--scenario", path])
    _check(code, err, needle, tmp, before)


@pytest.mark.parametrize("content, needle", [
    (bytes(range(256)), "UTF-8"), ('name = "x"\n'.encode("utf-16"), "UTF-8"),
    (b"\x00\x01\x02", "not valid TOML"), (b"[[[", "not valid TOML")])
def test_unreadable_scenario_files(capsys, tmp, content, needle):
    path = _scenario_file(tmp, content)
    before = set(tmp.rglob("*"))
    code, err = _run(capsys, ["land", "--scenario", path])
    _check(code, err, needle, tmp, before)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads a file without permissions")
def test_scenario_without_read_permission(capsys, tmp):
    path = Path(_scenario_file(tmp, 'name = "x"\n'))
    path.chmod(0)
    code, err = _run(capsys, ["land", "--scenario", str(path)])
    assert code == 2 and "cannot read" in err


def test_there_are_at_least_a_hundred_cases():
    assert len(OPTIONS) + len(SCENARIOS) + 4 >= 100


_KEYS = [f for f in Scenario.__dataclass_fields__] + ["junk", "robot_go_speed"]
_leaf = st.one_of(st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True),
                  st.text(max_size=8), st.booleans())
_value = st.recursive(_leaf, lambda inner: st.one_of(
    st.lists(inner, max_size=4),
    st.dictionaries(st.sampled_from(["gain", "offset", "gamma", "x"]), inner, max_size=3)),
    max_leaves=8)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                    HealthCheck.function_scoped_fixture])
@given(st.dictionaries(st.sampled_from(_KEYS), _value, max_size=6))
def test_scenario_loader_loads_or_says_why(tmp_path, data):
    path = tmp_path / "fuzz.toml"
    path.write_text("".join(f"{k} = {_toml(v)}\n" for k, v in data.items()))
    try:
        Scenario.load(str(path))
    except ScenarioError as exc:
        assert str(exc)  # (a message; anything but a ScenarioError fails the test)


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=200))
def test_scenario_loader_on_arbitrary_bytes(tmp_path, blob):
    path = tmp_path / "fuzz.toml"
    path.write_bytes(blob)
    try:
        Scenario.load(str(path))
    except ScenarioError:
        pass
