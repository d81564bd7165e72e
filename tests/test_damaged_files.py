"""Damaged and tampered files (issue 30): flight logs given to `replay`.  Each case is one
clear line and exit 2 (or, for a log that is whole but altered, exit 1 with the difference
named); never a traceback, and never a tampered log replayed as identical.  30cb691 ended 28
of the damaged logs in a traceback and replayed a truncated one as identical."""

import json
import shutil
import sqlite3

import numpy as np
import pytest

from mpc_landing.cli import main
from mpc_landing.heliport.link import ModelHeliport
from mpc_landing.heliport.workspace import PAD_HEIGHT
from mpc_landing.onboard.lander import Lander, LanderSettings
from mpc_landing.trials.flightlog import FlightLog, replay
from mpc_landing.trials.loop import fly
from mpc_landing.world.camera import SimCamera, scenario_fix_params
from mpc_landing.world.scenario import Scenario
from mpc_landing.world.world import SimWorld


@pytest.fixture(scope="module")
def good_log(tmp_path_factory):
    """A simulated landing (S0, LQ, 25 s) logged as a live trial logs it."""
    path = tmp_path_factory.mktemp("log") / "good.sqlite"
    sc = Scenario.load("s0_calm")
    link = ModelHeliport()
    world = SimWorld(sc, 3, link, "surrogate")
    cam = SimCamera(world, "model", scenario_fix_params(sc),
                    np.random.default_rng(world.camera_seed), sc.blackout, sc.lighting)
    settings = dict(controller="lqr-k3", pad_height=PAD_HEIGHT, tilt_max=world.config.tilt_max,
                    command_delay=sc.command_delay)
    lander = Lander(LanderSettings(**settings))
    p = world.prior
    lander.start(0.0, p.rel, p.velocity, p.std)
    log = FlightLog(path)
    log.put("lander", settings)
    log.put("start", {"t": 0.0, "prior_rel": list(p.rel), "prior_velocity": list(p.velocity),
                      "prior_std": p.std})
    fly(lander, world, cam, link, world.dt, int(25.0 / world.dt),
        lambda t, s, d: log.step(t, s, d))
    log.close()
    r = replay(path)
    assert r.steps > 300 and r.identical == r.steps and r.complete and not r.differences
    return path


def _sql(*statements):
    def damage(db):
        for st in statements:
            db.execute(st)
    return damage


def _meta(key, value):
    return _sql(f"UPDATE meta SET value = '{value}' WHERE key = '{key}'")


# (name, damage on an open sqlite3 connection or None, how the file is then cut, the message)
DAMAGED = [
    ("nan stored as null", _sql("UPDATE steps SET pitch = NULL WHERE k = 40"), None, "pitch"),
    ("null navdata time", _sql("UPDATE steps SET nav_t = NULL WHERE k = 3"), None, "step 3"),
    ("text in a number column", _sql("UPDATE steps SET vz = 'fast' WHERE k = 7"), None, "vz"),
    ("blob in a number column", _sql("UPDATE steps SET altitude = x'00ff' WHERE k = 9"), None,
     "altitude"),
    ("inf input", _sql("UPDATE steps SET altitude = 9e999 WHERE k = 60"), None, "altitude"),
    ("-inf input", _sql("UPDATE steps SET vbx = -9e999 WHERE k = 61"), None, "vbx"),
    ("unknown control state", _sql("UPDATE steps SET control_state = 42 WHERE k = 5"), None,
     "control state"),
    ("text control state", _sql("UPDATE steps SET control_state = 'up' WHERE k = 5"), None,
     "control state"),
    ("bad json in hp_positions", _sql("UPDATE steps SET hp_positions = '[1, 2' WHERE k = 2"),
     None, "hp_positions"),
    ("bad framed status", _sql("UPDATE steps SET hp_framed = '[\"Q\", [1], 1, 1, []]' "
                               "WHERE k = 2"), None, "hp_framed"),
    ("framed status not json", _sql("UPDATE steps SET hp_framed = '{' WHERE k = 2"), None,
     "hp_framed"),
    ("bad json in meta", _meta("lander", "{controller"), None, "meta 'lander'"),
    ("lander settings missing", _sql("DELETE FROM meta WHERE key = 'lander'"), None,
     "lander settings"),
    ("start missing", _sql("DELETE FROM meta WHERE key = 'start'"), None, "start"),
    ("unknown controller", _meta("lander", json.dumps({"controller": "warp", "pad_height": 0.35,
                                                       "tilt_max": 0.2, "command_delay": 0.1})),
     None, "damaged"),
    ("lander settings out of range", _meta("lander", json.dumps(
        {"controller": "mpc", "pad_height": -3, "tilt_max": 0.2, "command_delay": 0.1})), None,
     "damaged"),
    ("lander settings a list", _meta("lander", "[1, 2]"), None, "damaged"),
    ("start time text", _meta("start", json.dumps({"t": "noon"})), None, "damaged"),
    ("format missing", _sql("DELETE FROM meta WHERE key = 'format'"), None, "not a flight log"),
    ("format unknown", _meta("format", "99"), None, "not a flight log"),
    ("format not json", _meta("format", "x"), None, "not a flight log"),
    ("steps table dropped", _sql("DROP TABLE steps"), None, "steps table"),
    ("fixes table dropped", _sql("DROP TABLE fixes"), None, "fixes table"),
    ("meta table dropped", _sql("DROP TABLE meta"), None, "no meta table"),
    ("a column dropped", _sql("ALTER TABLE steps DROP COLUMN yaw_rate"), None, "yaw_rate"),
    ("a fix column dropped", _sql("ALTER TABLE fixes DROP COLUMN c11"), None, "c11"),
    ("steps reordered", _sql("UPDATE steps SET k = k + 100000 WHERE k = 30"), None,
     "out of order"),
    ("a step deleted", _sql("DELETE FROM steps WHERE k = 30"), None, "out of order"),
    ("time runs back", _sql("UPDATE steps SET t = -5 WHERE k = 80"), None, "before"),
    ("a fix of no step", _sql("UPDATE fixes SET k = 999999 WHERE rowid = 1"), None, "999999"),
    ("a fix value null", _sql("UPDATE fixes SET u = NULL WHERE rowid = 2"), None, "u is"),
    ("fix markers not json", _sql("UPDATE fixes SET markers = '[' WHERE rowid = 2"), None,
     "markers"),
    ("fix markers not a list", _sql("UPDATE fixes SET markers = '5' WHERE rowid = 2"), None,
     "markers"),
    ("odometry value text", _sql("UPDATE steps SET battery = 'full' WHERE k = 1"), None,
     "battery"),
    ("end marker not json", _meta("end", "{"), None, "meta 'end'"),
    ("truncated mid-page", None, 0.6, None),
    ("truncated to the header", None, 100, None),
    ("truncated to nothing", None, 0, None),
    ("a page overwritten", None, "garble", None),
    ("not sqlite at all", None, "text", "not a flight log"),
]
TAMPERED = [  # whole files, altered: replayed, never "identical"
    ("a sent command changed", _sql("UPDATE steps SET sent_roll = sent_roll + 0.01 "
                                    "WHERE k = 120"), "sent"),
    ("a recorded command changed", _sql("UPDATE steps SET cmd_vz = cmd_vz + 1e-9 "
                                        "WHERE k = 150"), "recorded"),
    ("many sent commands changed", _sql("UPDATE steps SET sent_pitch = 0 WHERE k % 50 = 7"),
     "sent"),
    ("a request changed", _sql("UPDATE steps SET request = 'open' WHERE k = 200"), "recorded"),
    ("a mode changed", _sql("UPDATE steps SET mode = 'land' WHERE k = 210"), "recorded"),
    ("an input changed", _sql("UPDATE steps SET altitude = altitude + 0.3 WHERE k > 150 "
                              "AND k < 160"), "recorded"),
    # cut short but readable: what is there replays, and the log says it is incomplete
    ("end marker removed", _sql("DELETE FROM meta WHERE key = 'end'"), "no end marker"),
    ("rows deleted at the end", _sql("DELETE FROM steps WHERE k > (SELECT MAX(k) - 20 FROM "
                                     "steps)"), "end marker counts"),
    ("fixes deleted", _sql("DELETE FROM fixes WHERE rowid % 7 = 0"), "fixes:"),
]


def _copy(src, dst, damage, cut):
    shutil.copy(src, dst)
    if damage is not None:
        db = sqlite3.connect(dst)
        damage(db)
        db.commit()
        db.close()
    size = dst.stat().st_size
    if cut == "garble":
        data = bytearray(dst.read_bytes())
        data[4096:8192] = bytes(range(256)) * 16
        dst.write_bytes(bytes(data))
    elif cut == "text":
        dst.write_text("hello, I am not a flight log\n")
    elif isinstance(cut, float):
        dst.write_bytes(dst.read_bytes()[:int(size * cut) + 123])
    elif isinstance(cut, int):
        dst.write_bytes(dst.read_bytes()[:cut])


@pytest.mark.parametrize("name, damage, cut, needle", DAMAGED, ids=[c[0] for c in DAMAGED])
def test_a_damaged_log_is_one_clear_line_and_exit_2(good_log, tmp_path, capsys, name, damage,
                                                    cut, needle):
    path = tmp_path / "damaged.sqlite"
    _copy(good_log, path, damage, cut)
    code = main(["replay", str(path), "--json"])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    assert code == 2, (name, out, err)
    assert len(err.strip().splitlines()) == 1, err
    if needle is not None:
        assert needle in err, err


def test_an_added_column_is_read_by_name(good_log, tmp_path):
    # 30cb691: rows were read by position: an added column crashed replay
    path = tmp_path / "wider.sqlite"
    _copy(good_log, path, _sql("ALTER TABLE steps ADD COLUMN note TEXT",
                               "ALTER TABLE fixes ADD COLUMN note TEXT"), None)
    r = replay(path)
    assert r.identical == r.steps > 300 and r.complete and not r.differences


def test_a_scenario_nested_600_deep_is_one_line(tmp_path, capsys):
    # 30cb691: a RecursionError traceback in land --scenario (and study run)
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * 600 + "]" * 600 + "\n")
    assert main(["land", "--scenario", str(path)]) == 2
    err = capsys.readouterr().err
    assert "deeper than 16" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("name, damage, needle", TAMPERED, ids=[c[0] for c in TAMPERED])
def test_a_tampered_log_is_never_identical(good_log, tmp_path, capsys, name, damage, needle):
    path = tmp_path / "tampered.sqlite"
    _copy(good_log, path, damage, None)
    code = main(["replay", str(path), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 1 and (out["differences"] or not out["complete"]), out
    assert any(needle in d for d in out["differences"] + [out["incomplete"] or ""]), out


# --- ledgers given to run, status and report; study files given to run --------------------

TINY = """[study]
name = "tiny"
seeds = 2
controllers = ["lqr-k3"]
[base]
scenario = "s0_calm"
duration = 30.0
"""


@pytest.fixture(scope="module")
def good_ledger(tmp_path_factory):
    d = tmp_path_factory.mktemp("ledger")
    (d / "tiny.toml").write_text(TINY)
    assert main(["study", "run", str(d / "tiny.toml"), "--db", str(d / "good.sqlite"),
                 "--workers", "1", "--json"]) == 0
    return d


_SUMMARY_WRONG = json.dumps({"success": "yes", "centered": 1, "duration_s": "long"})
LEDGERS = [
    ("meta without config", _sql("DELETE FROM meta WHERE key = 'config'")),
    ("bad json in config", _sql("UPDATE meta SET value = '{study' WHERE key = 'config'")),
    ("config as a list", _sql("UPDATE meta SET value = '[1, 2]' WHERE key = 'config'")),
    ("config as a number", _sql("UPDATE meta SET value = '7' WHERE key = 'config'")),
    ("config sweep damaged", _sql("UPDATE meta SET value = '{\"study\": {}, \"sweep\": 5}' "
                                  "WHERE key = 'config'")),
    ("summary of the wrong types", _sql(f"UPDATE trials SET summary = '{_SUMMARY_WRONG}'")),
    ("summary not json", _sql("UPDATE trials SET summary = '{' WHERE rowid = 1")),
    ("summary a list", _sql("UPDATE trials SET summary = '[]' WHERE rowid = 1")),
    ("landed without a summary", _sql("UPDATE trials SET summary = NULL WHERE rowid = 1")),
    ("unknown outcome", _sql("UPDATE trials SET outcome = 'teleported' WHERE rowid = 1")),
    ("crashed with an empty traceback",
     _sql("UPDATE trials SET outcome = 'crashed', summary = NULL, traceback = '' "
          "WHERE rowid = 1")),
    ("trials of another schema", _sql("DROP TABLE trials",
                                      "CREATE TABLE trials (id TEXT, colour TEXT)")),
    ("meta table dropped", _sql("DROP TABLE meta")),
    ("another study's name", _sql("UPDATE meta SET value = 'other' WHERE key = 'name'")),
    ("another fingerprint", _sql("UPDATE meta SET value = 'x' WHERE key = 'fingerprint'")),
    ("last run not json", _sql("UPDATE meta SET value = '{' WHERE key = 'last_run'")),
    ("a text file", "text"),
    ("a page overwritten", "garble"),
]


def _ledger_copy(d, tmp_path, damage):
    path = tmp_path / "damaged.sqlite"
    if damage == "text":
        path.write_text("not a ledger\n")
    elif damage == "garble":
        shutil.copy(d / "good.sqlite", path)
        data = bytearray(path.read_bytes())
        data[0:4096] = bytes(range(256)) * 16
        path.write_bytes(bytes(data))
    else:
        _copy(d / "good.sqlite", path, damage, None)
    return path


def _one_line_or_ok(code, out, err):
    assert "Traceback" not in out + err
    assert code in (0, 1, 2), code
    if code == 2:
        assert len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("name, damage", LEDGERS, ids=[c[0] for c in LEDGERS])
def test_a_damaged_ledger_is_one_clear_line_for_run_status_and_report(good_ledger, tmp_path,
                                                                        capsys, name, damage):
    path = _ledger_copy(good_ledger, tmp_path, damage)
    for argv in (["study", "run", str(good_ledger / "tiny.toml"), "--db", str(path),
                  "--workers", "1", "--json"],
                 ["study", "status", str(path), "--json"],
                 ["study", "report", str(path), "--out", str(tmp_path / "rep"), "--json"]):
        code = main(argv)
        out, err = capsys.readouterr()
        _one_line_or_ok(code, out, err)


STUDIES = [
    ("nested 600 deep", "[study]\nname = 'x'\nseeds = 1\ncontrollers = ['mpc']\n"
     "[base]\nx = " + "[" * 600 + "]" * 600 + "\n", "deeper than 16"),
    ("nested 20 deep", "[study]\nname = 'x'\nseeds = 1\ncontrollers = ['mpc']\n"
     "[base]\nx = " + "[" * 20 + "]" * 20 + "\n", "deeper than 16"),
    ("base = 5", "base = 5\n[study]\nname = 'x'\nseeds = 1\ncontrollers = ['mpc']\n",
     "[base]"),
    ("[[base]]", "[[base]]\nx = 1\n[study]\nname = 'x'\nseeds = 1\ncontrollers = ['mpc']\n",
     "[base]"),
    ("10^10 trials", "[study]\nname = 'x'\nseeds = 1000000\ncontrollers = ['mpc', 'lqr']\n"
     "[[sweep]]\nkey = 'gust_std'\nrange = { start = 0.0, stop = 1.0, num = 10000 }\n",
     "at most 1000000"),
    ("ansi escapes in the name", "[study]\nname = \"\\u001b[31mred\\u001b[0m\"\nseeds = 1\n"
     "controllers = ['mpc']\n", "control characters"),
    ("a newline in the name", "[study]\nname = \"a\\nb\"\nseeds = 1\ncontrollers = ['mpc']\n",
     "control characters"),
    ("no study table", "[base]\nscenario = 's0_calm'\n", "[study]"),
    ("seeds zero", "[study]\nname = 'x'\nseeds = 0\ncontrollers = ['mpc']\n", "seeds"),
    ("seeds text", "[study]\nname = 'x'\nseeds = 'ten'\ncontrollers = ['mpc']\n", "seeds"),
    ("no controllers", "[study]\nname = 'x'\nseeds = 1\ncontrollers = []\n", "controllers"),
    ("an unknown controller", "[study]\nname = 'x'\nseeds = 1\ncontrollers = ['warp']\n",
     "warp"),
    ("an unknown sweep key", "[study]\nname = 'x'\nseeds = 1\ncontrollers = ['mpc']\n"
     "[[sweep]]\nkey = 'colour'\nvalues = [1.0]\n", "sweep[0].key"),
    ("sweep values nan", "[study]\nname = 'x'\nseeds = 1\ncontrollers = ['mpc']\n"
     "[[sweep]]\nkey = 'gust_std'\nvalues = [nan]\n", "finite"),
    ("a scenario key out of range", "[study]\nname = 'x'\nseeds = 1\ncontrollers = ['mpc']\n"
     "[base]\ngust_std = -4.0\n", "gust_std"),
    ("not toml", "[study\nname = \n", "not valid TOML"),
    ("binary", b"\xff\xfe\x00garbage", "UTF-8"),
]


@pytest.mark.parametrize("name, text, needle", STUDIES, ids=[c[0] for c in STUDIES])
def test_a_damaged_study_file_is_one_clear_line(tmp_path, capsys, name, text, needle):
    path = tmp_path / "study.toml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    code = main(["study", "run", str(path), "--db", str(tmp_path / "x.sqlite"), "--json"])
    out, err = capsys.readouterr()
    assert code == 2 and "Traceback" not in out + err, (out, err)
    assert len(err.strip().splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "x.sqlite").exists()  # (refused before any work)


def test_at_least_sixty_damaged_files():
    assert len(DAMAGED) + len(TAMPERED) + len(LEDGERS) + len(STUDIES) >= 60


# --- names made into files, reports and terminal lines ---------------------------------------

def test_a_file_name_from_a_scenario_name_stays_in_its_folder(tmp_path):
    # 30cb691: name = "x" / up / up / up / "ESCAPED" wrote two levels above --log
    from mpc_landing.trials.rehearsal import file_name

    up = ".."
    for name in ("/".join(["x", up, up, up, "ESCAPED"]), "/".join([up, up, "etc", "passwd"]),
                 up, "/abs", "a\\b", "\x1b[31m", "ok-name_1.2"):
        f = file_name(f"rehearsal-px4-{name}-seed0", ".sqlite")
        assert "/" not in f and "\\" not in f and not f.startswith(".")
        assert (tmp_path / f).resolve().parent == tmp_path.resolve()
        assert f.isprintable() and f.endswith(".sqlite")


def test_the_report_escapes_what_it_embeds(good_ledger, tmp_path, capsys):
    # 30cb691: report.md embedded names raw: <script>, and a | or a newline broke its tables
    from mpc_landing.study.report import md_text

    assert md_text("<script>alert(1)</script>") == "&lt;script&gt;alert(1)&lt;/script&gt;"
    assert md_text("a|b\nc") == "a\\|b c"
    d = tmp_path / "s"
    d.mkdir()
    (d / "evil.toml").write_text(TINY.replace('name = "tiny"', 'name = "a|b <script>x"'))
    assert main(["study", "run", str(d / "evil.toml"), "--workers", "1", "--json"]) == 0
    assert main(["study", "report", str(d / "evil.sqlite"), "--out", str(d / "rep")]) == 0
    md = (d / "rep" / "report.md").read_text().split("```json")[0]  # (a code block: literal)
    page = (d / "rep" / "index.html").read_text()
    assert "<script>" not in md and "<script>" not in page
    assert "# Study a\\|b &lt;script&gt;x" in md
    capsys.readouterr()
