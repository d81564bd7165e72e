"""The flight log: one SQLite file per trial, everything the lander saw and did, and replay.

Format (``docs/flightlog.md``; times in s of the trial clock, SI, REP-103):

* ``meta(key, value)``: JSON values -- ``format`` (:data:`FORMAT`), ``lander`` (the settings
  replay needs: controller, pad_height, tilt_max, command_delay), ``start`` (t, prior rel,
  velocity, std), ``trial`` (drone, heliport, code version, wall-clock start) and, at the end,
  ``outcome`` and ``end`` (the rows written to each table: a log without it, or with fewer
  rows, was cut short).
* ``steps``: one row per control step ``k`` -- the navdata the lander was given (with its
  arrival time ``nav_t``; its accelerometer ``ax``, ``ay``, NULL where the link has none), the
  heliport replies it was given, the lander's command, the command actually sent (the safety
  guard may replace it), the heliport request, the mode and the estimate ``rel`` (drone - pad,
  m).
* ``fixes``: the camera fixes handed to step ``k`` (pixel, covariance, yaw, markers), with the
  frame's arrival time.
* ``odometry``: the robot's odometry messages handed to step ``k``.
* ``events``: the sequencer's transitions; ``stops``: the safety stops (time, kind, detail);
  ``heliport``: the serial traffic (time, request, reply or error).

:func:`replay` builds a fresh lander from ``meta``, feeds it the recorded inputs step by step
and compares its commands with the recorded ones, bit for bit (a float64 round-trips SQLite's
REAL exactly), and the commands sent with the lander's (the guard passes them through or
stops): every step that differs is reported.  Columns are read by name; a damaged log
(SQLite's integrity check, a missing table or column, a value of the wrong type, a NULL or a
non-finite number where the lander needs one, steps out of order, bad JSON) is one
:class:`FlightLogError` naming what is wrong.
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path
from typing import NamedTuple

import numpy as np

FORMAT = 3  # 2 added the accelerometer (ax, ay), 3 the end marker; 1 and 2 are read too
FORMATS = (1, 2, 3)
_TABLES = ("meta", "steps", "fixes", "odometry", "events", "stops", "heliport")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS steps (
  k INTEGER PRIMARY KEY, t REAL NOT NULL,
  nav_t REAL, pitch REAL, roll REAL, yaw REAL, vbx REAL, vby REAL, vz REAL, altitude REAL,
  yaw_rate REAL, control_state INTEGER, battery REAL,
  hp_status TEXT, hp_positions TEXT, hp_error TEXT, hp_framed TEXT, hp_framed_unsupported INTEGER,
  cmd_pitch REAL, cmd_roll REAL, cmd_vz REAL, cmd_yaw_rate REAL,
  sent_pitch REAL, sent_roll REAL, sent_vz REAL, sent_yaw_rate REAL,
  request TEXT, mode TEXT, rel_x REAL, rel_y REAL, ax REAL, ay REAL);
CREATE TABLE IF NOT EXISTS fixes (
  k INTEGER NOT NULL, t REAL NOT NULL, u REAL, v REAL, yaw REAL, c00 REAL, c01 REAL, c10 REAL,
  c11 REAL, yaw_var REAL, markers TEXT, detector TEXT, arrival REAL);
CREATE TABLE IF NOT EXISTS odometry (k INTEGER NOT NULL, t REAL, vx REAL, vy REAL);
CREATE TABLE IF NOT EXISTS events (t REAL, state TEXT, reason TEXT);
CREATE TABLE IF NOT EXISTS stops (t REAL, kind TEXT, detail TEXT);
CREATE TABLE IF NOT EXISTS heliport (t REAL, request TEXT, reply TEXT);
"""


class FlightLogError(ValueError):
    pass


def _framed_json(f) -> str | None:
    if f is None:
        return None
    return json.dumps([f.status.value, list(f.positions), f.feedback, f.attached,
                       list(f.jammed)])


def _framed_from(text):
    from ..heliport.protocol import FramedStatus, Status

    if text is None:
        return None
    s, pos, feedback, attached, jammed = json.loads(text)
    return FramedStatus(Status(s), tuple(pos), bool(feedback), bool(attached), tuple(jammed))


class FlightLog:
    """Writes one trial's log to ``path`` (a new file; an existing one is refused)."""

    COMMIT_EVERY = 30  # steps (~1 s): a crash loses at most that much

    def __init__(self, path):
        self.path = Path(path)
        if self.path.exists():
            raise FlightLogError(f"flight log {self.path} exists already (one file per trial)")
        try:
            self.db = sqlite3.connect(self.path, check_same_thread=False)
        except sqlite3.Error as exc:
            raise FlightLogError(f"cannot create the flight log {self.path}: {exc}") from None
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.executescript(_SCHEMA)
        self.put("format", FORMAT)
        self._k = 0
        self._rows = dict.fromkeys(("steps", "fixes", "odometry", "events"), 0)

    def put(self, key: str, value) -> None:
        self.db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, json.dumps(value)))
        self.db.commit()

    def step(self, t: float, sensors, decision, sent=None, arrivals=()) -> None:
        """Record step ``t``: what the lander was given and what it decided (``sent``: the
        command that went out, if not the lander's; ``arrivals``: the fixes' frame arrival
        times)."""
        k = self._k
        self._k += 1
        n, h, c = sensors.navdata, sensors.heliport, decision.command
        s = c if sent is None else sent
        self.db.execute(
            "INSERT INTO steps VALUES (" + ",".join("?" * 32) + ")",
            (k, t, n.t, n.pitch, n.roll, n.yaw, n.velocity_body[0], n.velocity_body[1], n.vz,
             n.altitude, n.yaw_rate, int(n.control_state), n.battery, h.status,
             None if h.positions is None else json.dumps(list(h.positions)), h.error,
             _framed_json(h.framed), int(h.framed_unsupported), *c, *s, decision.heliport,
             decision.mode, *decision.rel, *(n.accel_body or (None, None))))
        self._rows["steps"] += 1
        self._rows["fixes"] += len(sensors.fixes)
        self._rows["odometry"] += len(sensors.robot_odometry)
        self._rows["events"] += len(decision.events)
        arrivals = list(arrivals) + [None] * (len(sensors.fixes) - len(arrivals))
        for f, arrival in zip(sensors.fixes, arrivals):
            cov = np.asarray(f.cov_px, dtype=float)
            self.db.execute("INSERT INTO fixes VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)", (
                k, f.t, float(f.center_px[0]), float(f.center_px[1]), f.yaw,
                float(cov[0, 0]), float(cov[0, 1]), float(cov[1, 0]), float(cov[1, 1]),
                f.yaw_var, json.dumps(list(f.markers)), f.detector,
                arrival))
        for o in sensors.robot_odometry:
            self.db.execute("INSERT INTO odometry VALUES (?,?,?,?)", (k, o.t, *o.velocity))
        for e in decision.events:
            self.db.execute("INSERT INTO events VALUES (?,?,?)", (e.t, e.state.value, e.reason))
        if self._k % self.COMMIT_EVERY == 0:
            self.db.commit()

    def stop(self, t: float, kind: str, detail: str = "") -> None:
        self.db.execute("INSERT INTO stops VALUES (?,?,?)", (t, kind, detail))
        self.db.commit()

    def heliport(self, t: float, request: str, reply: str) -> None:
        self.db.execute("INSERT INTO heliport VALUES (?,?,?)", (t, request, reply))

    def close(self) -> None:
        try:
            self.put("end", self._rows)  # (the end marker: what a complete log holds)
            self.db.commit()
            self.db.execute("PRAGMA journal_mode=DELETE")  # (back to one file)
            self.db.close()
        except sqlite3.Error:
            pass


def open_log(path) -> sqlite3.Connection:
    """A flight log to read (rows by column name); a clear error for a missing, foreign or
    damaged file."""
    p = Path(path)
    if not p.is_file():
        raise FlightLogError(f"flight log {p}: no such file")
    try:
        db = sqlite3.connect(f"file:{p}?mode=ro", uri=True)
        db.row_factory = sqlite3.Row
        check = db.execute("PRAGMA quick_check").fetchone()[0]
        if check != "ok":
            db.close()
            raise FlightLogError(f"flight log {p} is damaged (SQLite: {check})")
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if "meta" not in tables:
            db.close()
            raise FlightLogError(f"{p} is not a flight log (no meta table)")
        fmt = db.execute("SELECT value FROM meta WHERE key='format'").fetchone()
    except sqlite3.DatabaseError as exc:
        raise FlightLogError(f"{p} is not a flight log ({exc})") from None
    try:
        version = json.loads(fmt[0]) if fmt is not None else None
    except (json.JSONDecodeError, TypeError):
        version = None
    if version not in FORMATS:
        db.close()
        raise FlightLogError(f"{p} is not a flight log of format {', '.join(map(str, FORMATS))}")
    missing = [t for t in _TABLES if t not in tables]
    if missing:
        db.close()
        raise FlightLogError(f"flight log {p} has no {', '.join(missing)} table")
    return db


def meta(db) -> dict:
    out = {}
    for key, value in db.execute("SELECT key, value FROM meta"):
        try:
            out[key] = json.loads(value)
        except (json.JSONDecodeError, TypeError):
            raise FlightLogError(f"flight log: meta {key!r} is not JSON") from None
    return out


class ReplayResult(NamedTuple):
    steps: int
    identical: int  # steps whose command, request and mode equal the recorded ones exactly
    first_difference: str | None  # the first step that differs, described
    max_abs_difference: float  # the largest |command component difference|
    events_identical: bool
    differences: tuple[str, ...] = ()  # every step that differs (the lander's or the sent)
    complete: bool = True  # the log has its end marker and every row it counts
    incomplete: str | None = None  # why not


def _columns(db, table: str, need) -> None:
    have = {r[1] for r in db.execute(f"PRAGMA table_info({table})")}
    missing = [c for c in need if c not in have]
    if missing:
        raise FlightLogError(f"flight log: table {table} has no column "
                             f"{', '.join(missing)} (another schema)")


_STEP_NUMBERS = ("t", "nav_t", "pitch", "roll", "yaw", "vbx", "vby", "vz", "altitude",
                 "yaw_rate", "battery", "cmd_pitch", "cmd_roll", "cmd_vz", "cmd_yaw_rate",
                 "sent_pitch", "sent_roll", "sent_vz", "sent_yaw_rate")
_FIX_NUMBERS = ("t", "u", "v", "c00", "c01", "c10", "c11")


def _number(row, name: str, where: str, optional: bool = False):
    v = row[name]
    if v is None and optional:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise FlightLogError(f"flight log: {where}: {name} is {v!r}, not a finite number")
    return float(v)


def _json(text, where: str, name: str):
    if text is None:
        return None
    try:
        return json.loads(text)
    except (json.JSONDecodeError, TypeError):
        raise FlightLogError(f"flight log: {where}: {name} is not JSON ({text!r:.40})") from None


def recorded_inputs(db):
    """Per step: (k, t, Sensors, recorded command, sent command, request, mode)."""
    from ..heliport.protocol import ProtocolError
    from ..messages import (Command, ControlState, HeliportReplies, Navdata, PadFix,
                            RobotOdometry, Sensors)

    _columns(db, "steps", ("k", *_STEP_NUMBERS, "control_state", "hp_status", "hp_positions",
                           "hp_error", "hp_framed", "hp_framed_unsupported", "request", "mode"))
    _columns(db, "fixes", ("k", *_FIX_NUMBERS, "yaw", "yaw_var", "markers", "detector"))
    _columns(db, "odometry", ("k", "t", "vx", "vy"))
    accel = "ax" in {r[1] for r in db.execute("PRAGMA table_info(steps)")}
    fixes: dict[int, list] = {}
    for r in db.execute("SELECT * FROM fixes ORDER BY rowid"):
        where = f"fix of step {r['k']!r}"
        t, u, v, c00, c01, c10, c11 = (_number(r, n, where) for n in _FIX_NUMBERS)
        markers = _json(r["markers"], where, "markers")
        if not isinstance(markers, list) or not isinstance(r["detector"], str):
            raise FlightLogError(f"flight log: {where}: markers or detector of another type")
        fixes.setdefault(r["k"], []).append(PadFix(
            t, np.array([u, v]), _number(r, "yaw", where, True),
            np.array([[c00, c01], [c10, c11]]), _number(r, "yaw_var", where, True),
            tuple(markers), r["detector"]))
    odo: dict[int, list] = {}
    for r in db.execute("SELECT * FROM odometry ORDER BY rowid"):
        where = f"odometry of step {r['k']!r}"
        odo.setdefault(r["k"], []).append(RobotOdometry(
            _number(r, "t", where), (_number(r, "vx", where), _number(r, "vy", where))))
    out, prev_t = [], -np.inf
    for i, r in enumerate(db.execute("SELECT * FROM steps ORDER BY rowid")):
        where = f"step {i}"
        if r["k"] != i:
            raise FlightLogError(f"flight log: {where} is numbered {r['k']!r} (steps out of "
                                 f"order or missing)")
        n = {name: _number(r, name, where) for name in _STEP_NUMBERS}
        if n["t"] < prev_t:
            raise FlightLogError(f"flight log: {where}: time {n['t']} before the step before")
        prev_t = n["t"]
        try:
            state = ControlState(r["control_state"])
        except ValueError:
            raise FlightLogError(f"flight log: {where}: control state "
                                 f"{r['control_state']!r} is not one") from None
        acc = None
        if accel and r["ax"] is not None:
            acc = (_number(r, "ax", where), _number(r, "ay", where))
        nav = Navdata(n["nav_t"], n["pitch"], n["roll"], n["yaw"], (n["vbx"], n["vby"]),
                      n["vz"], n["altitude"], n["yaw_rate"], state, n["battery"], acc)
        positions = _json(r["hp_positions"], where, "hp_positions")
        try:
            framed = _framed_from(r["hp_framed"])
        except (json.JSONDecodeError, TypeError, ValueError, ProtocolError):
            raise FlightLogError(f"flight log: {where}: hp_framed is not a framed status") \
                from None
        rep = HeliportReplies(r["hp_status"], None if positions is None else tuple(positions),
                              r["hp_error"], framed, bool(r["hp_framed_unsupported"]))
        sensors = Sensors(n["t"], nav, tuple(fixes.get(i, ())), tuple(odo.get(i, ())), rep)
        out.append((i, n["t"], sensors,
                    Command(n["cmd_pitch"], n["cmd_roll"], n["cmd_vz"], n["cmd_yaw_rate"]),
                    Command(n["sent_pitch"], n["sent_roll"], n["sent_vz"], n["sent_yaw_rate"]),
                    r["request"], r["mode"]))
    stray = (set(fixes) | set(odo)) - set(range(len(out)))
    if stray:
        raise FlightLogError(f"flight log: fixes or odometry of step {min(stray)}, which the "
                             f"steps do not hold")
    return out


def lander_from(m: dict):
    from ..onboard.lander import Lander, LanderSettings
    from ..onboard.wind import WindSettings

    ls = m.get("lander")
    start = m.get("start")
    if ls is None or start is None:
        raise FlightLogError("the flight log has no lander settings or start (a trial that "
                             "never started)")
    try:
        lander = Lander(LanderSettings(controller=ls["controller"], pad_height=ls["pad_height"],
                                       tilt_max=ls["tilt_max"],
                                       command_delay=ls["command_delay"],
                                       wind=WindSettings(gust_std=float(
                                           ls.get("wind_gust_std", WindSettings().gust_std))),
                                       # (a log from before the search: none)
                                       latency_search=tuple(float(c) for c in
                                                            ls.get("latency_search", ()))))
        prior = start.get("prior_rel")
        lander.start(float(start["t"]), None if prior is None else tuple(prior),
                     tuple(start.get("prior_velocity", (0.0, 0.0))),
                     start.get("prior_std", 0.3))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise FlightLogError(f"flight log: the lander settings or start are damaged "
                             f"({type(exc).__name__}: {exc})") from None
    return lander


def _completeness(db, m: dict) -> str | None:
    """Why the log is not complete (no end marker, fewer rows than it counts), or None."""
    end = m.get("end")
    if m.get("format", 1) < 3:
        return None  # (older logs have no end marker: nothing to hold them to)
    if not isinstance(end, dict):
        return "no end marker: the log was not closed (the trial was cut short, or the file)"
    for table in ("steps", "fixes", "odometry", "events"):
        n = db.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0]
        if n != end.get(table):
            return f"{table}: {n} rows, the end marker counts {end.get(table)!r}"
    return None


def replay(path) -> ReplayResult:
    """Re-run the lander on the log's recorded inputs; compare its commands bit for bit, and
    the commands sent with them."""
    db = open_log(path)
    try:
        m = meta(db)
        lander = lander_from(m)
        rows = recorded_inputs(db)
        recorded_events = [(r["t"], r["state"], r["reason"])
                           for r in db.execute("SELECT * FROM events ORDER BY rowid")]
        incomplete = _completeness(db, m)
    except sqlite3.DatabaseError as exc:
        raise FlightLogError(f"flight log {path} is damaged ({exc})") from None
    finally:
        db.close()
    same, worst, diffs = 0, 0.0, []
    events = []
    for k, t, sensors, cmd, sent, req, mode in rows:
        try:
            d = lander.step(t, sensors)
        except Exception as exc:  # noqa: BLE001 - a recorded input the lander cannot take
            raise FlightLogError(f"flight log: step {k} (t = {t:.3f} s): the lander fails on "
                                 f"the recorded inputs ({type(exc).__name__}: {exc})") from None
        events += [(e.t, e.state.value, e.reason) for e in d.events]
        diff = max(abs(a - b) for a, b in zip(d.command, cmd))
        worst = max(worst, diff)
        if tuple(d.command) == tuple(cmd) and d.heliport == req and d.mode == mode:
            same += 1
        else:
            diffs.append(f"step {k} (t = {t:.3f} s): replayed {tuple(d.command)}, {d.heliport},"
                         f" {d.mode}; recorded {tuple(cmd)}, {req}, {mode}")
        if tuple(sent) != tuple(cmd):  # (the guard sends the lander's command or none)
            diffs.append(f"step {k} (t = {t:.3f} s): sent {tuple(sent)}, the lander's command "
                         f"{tuple(cmd)}")
    return ReplayResult(len(rows), same, diffs[0] if diffs else None, worst,
                        events == recorded_events, tuple(diffs), incomplete is None, incomplete)


def trial_result(path):
    """The trial as a :class:`~mpc_landing.trials.result.LandingResult` for its plot: the drone's
    track dead-reckoned from navdata (body velocity turned by the yaw), the pad where the
    estimate put it (there is no truth in a live trial)."""
    from .result import LandingResult, dead_reckoned

    db = open_log(path)
    try:
        m = meta(db)
        rows = [tuple(r) for r in db.execute(
            "SELECT t, yaw, vbx, vby, altitude, cmd_pitch, cmd_roll, rel_x, rel_y FROM steps "
            "ORDER BY k")]
        events = [tuple(r) for r in db.execute("SELECT t, state, reason FROM events")]
    finally:
        db.close()
    if not rows:
        raise FlightLogError(f"flight log {path} has no steps")
    a = np.array(rows, dtype=float)
    t = a[:, 0]
    drone = dead_reckoned(t, a[:, 1], a[:, 2], a[:, 3], a[:, 4])
    rel = a[:, 7:9]
    pad = drone[:, :2] - rel
    ls, out = m["lander"], m.get("outcome", {})
    states = [(e[0], e[1], e[2]) for e in events]
    start = m.get("start", {}).get("t")  # (Lander.start's TAKEOFF precedes the first step's
    if start is not None and (not states or states[0][1] != "takeoff"):  # events: not logged)
        states.insert(0, (float(start), "takeoff", "start"))
    return LandingResult(
        scenario=Path(path).stem, scenario_values={}, controller=ls["controller"], seed=0,
        t=t, drone=drone, pad=pad, rel_est=rel, tilt=a[:, 5:7], height=a[:, 4] - ls["pad_height"],
        states=states, success=bool(out.get("success")),
        centered=bool(out.get("success")), touchdown_error_m=None, yaw_offset_deg=None,
        duration_s=float(t[-1]), failure=out.get("failure"), tilt_max=ls["tilt_max"],
        centering=out.get("centering"),
        tracks=("pad (the lander's estimate)", "drone (dead-reckoned from navdata)"))
