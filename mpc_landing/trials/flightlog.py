"""The flight log: one SQLite file per trial, everything the lander saw and did, and replay.

Format (``docs/flightlog.md``; times in s of the trial clock, SI, REP-103):

* ``meta(key, value)``: JSON values -- ``format`` (1), ``lander`` (the settings replay needs:
  controller, pad_height, tilt_max, command_delay), ``start`` (t, prior rel, velocity, std),
  ``trial`` (drone, heliport, code version, wall-clock start) and, at the end, ``outcome``.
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
REAL exactly).
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path
from typing import NamedTuple

import numpy as np

FORMAT = 2  # 2 added the accelerometer (ax, ay); format 1 logs are read too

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
        self._events = 0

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
            self.db.commit()
            self.db.execute("PRAGMA journal_mode=DELETE")  # (back to one file)
            self.db.close()
        except sqlite3.Error:
            pass


def open_log(path) -> sqlite3.Connection:
    """A flight log to read; a clear error for a missing or foreign file."""
    p = Path(path)
    if not p.is_file():
        raise FlightLogError(f"flight log {p}: no such file")
    try:
        db = sqlite3.connect(f"file:{p}?mode=ro", uri=True)
        fmt = db.execute("SELECT value FROM meta WHERE key='format'").fetchone()
    except sqlite3.DatabaseError as exc:
        raise FlightLogError(f"{p} is not a flight log ({exc})") from None
    if fmt is None or json.loads(fmt[0]) not in (1, FORMAT):
        raise FlightLogError(f"{p} is not a flight log of format 1 or {FORMAT}")
    return db


def meta(db) -> dict:
    return {k: json.loads(v) for k, v in db.execute("SELECT key, value FROM meta")}


class ReplayResult(NamedTuple):
    steps: int
    identical: int  # steps whose command, request and mode equal the recorded ones exactly
    first_difference: str | None  # the first step that differs, described
    max_abs_difference: float  # the largest |command component difference|
    events_identical: bool


def recorded_inputs(db):
    """Per step: (t, Sensors, recorded command, request, mode)."""
    from ..messages import (Command, ControlState, HeliportReplies, Navdata, PadFix,
                            RobotOdometry, Sensors)

    fixes: dict[int, list] = {}
    for k, t, u, v, yaw, c00, c01, c10, c11, yv, markers, det, _ in db.execute(
            "SELECT * FROM fixes ORDER BY rowid"):
        fixes.setdefault(k, []).append(PadFix(t, np.array([u, v]), yaw,
                                              np.array([[c00, c01], [c10, c11]]), yv,
                                              tuple(json.loads(markers)), det))
    odo: dict[int, list] = {}
    for k, t, vx, vy in db.execute("SELECT * FROM odometry ORDER BY rowid"):
        odo.setdefault(k, []).append(RobotOdometry(t, (vx, vy)))
    out = []
    for row in db.execute("SELECT * FROM steps ORDER BY k"):
        (k, t, nt, p, r, y, vbx, vby, vz, alt, yr, cs, bat, hs, hpos, herr, hfr, hun,
         cp, cr, cvz, cyr, *_sent, req, mode, _rx, _ry), accel = row[:30], row[30:]
        accel = tuple(accel) if accel and accel[0] is not None else None  # (format 1: none)
        nav = Navdata(nt, p, r, y, (vbx, vby), vz, alt, yr, ControlState(cs), bat, accel)
        rep = HeliportReplies(hs, None if hpos is None else tuple(json.loads(hpos)), herr,
                              _framed_from(hfr), bool(hun))
        out.append((t, Sensors(t, nav, tuple(fixes.get(k, ())), tuple(odo.get(k, ())), rep),
                    Command(cp, cr, cvz, cyr), req, mode))
    return out


def lander_from(m: dict):
    from ..onboard.lander import Lander, LanderSettings

    ls = m.get("lander")
    start = m.get("start")
    if ls is None or start is None:
        raise FlightLogError("the flight log has no lander settings or start (a trial that "
                             "never started)")
    lander = Lander(LanderSettings(controller=ls["controller"], pad_height=ls["pad_height"],
                                   tilt_max=ls["tilt_max"], command_delay=ls["command_delay"]))
    prior = start.get("prior_rel")
    lander.start(start["t"], None if prior is None else tuple(prior),
                 tuple(start.get("prior_velocity", (0.0, 0.0))), start.get("prior_std", 0.3))
    return lander


def replay(path) -> ReplayResult:
    """Re-run the lander on the log's recorded inputs; compare its commands bit for bit."""
    db = open_log(path)
    try:
        m = meta(db)
        lander = lander_from(m)
        rows = recorded_inputs(db)
        recorded_events = [(t, s, r) for t, s, r in db.execute("SELECT * FROM events")]
    finally:
        db.close()
    same, first, worst = 0, None, 0.0
    events = []
    for k, (t, sensors, cmd, req, mode) in enumerate(rows):
        d = lander.step(t, sensors)
        events += [(e.t, e.state.value, e.reason) for e in d.events]
        diff = max(abs(a - b) for a, b in zip(d.command, cmd))
        worst = max(worst, diff)
        if tuple(d.command) == tuple(cmd) and d.heliport == req and d.mode == mode:
            same += 1
        elif first is None:
            first = (f"step {k} (t = {t:.3f} s): replayed {tuple(d.command)}, {d.heliport}, "
                     f"{d.mode}; recorded {tuple(cmd)}, {req}, {mode}")
    return ReplayResult(len(rows), same, first, worst, events == recorded_events)


def trial_result(path):
    """The trial as a :class:`~mpc_landing.trials.result.LandingResult` for its plot: the drone's
    track dead-reckoned from navdata (body velocity turned by the yaw), the pad where the
    estimate put it (there is no truth in a live trial)."""
    from .result import LandingResult

    db = open_log(path)
    try:
        m = meta(db)
        rows = db.execute("SELECT t, yaw, vbx, vby, altitude, cmd_pitch, cmd_roll, rel_x, "
                          "rel_y FROM steps ORDER BY k").fetchall()
        events = db.execute("SELECT * FROM events").fetchall()
    finally:
        db.close()
    if not rows:
        raise FlightLogError(f"flight log {path} has no steps")
    a = np.array(rows, dtype=float)
    t = a[:, 0]
    dt = np.diff(t, prepend=t[0])
    c, s = np.cos(a[:, 1]), np.sin(a[:, 1])
    vx, vy = c * a[:, 2] - s * a[:, 3], s * a[:, 2] + c * a[:, 3]
    drone = np.column_stack([np.cumsum(vx * dt), np.cumsum(vy * dt), a[:, 4]])
    rel = a[:, 7:9]
    pad = drone[:, :2] - rel
    ls, out = m["lander"], m.get("outcome", {})
    return LandingResult(
        scenario=Path(path).stem, scenario_values={}, controller=ls["controller"], seed=0,
        t=t, drone=drone, pad=pad, rel_est=rel, tilt=a[:, 5:7], height=a[:, 4] - ls["pad_height"],
        states=[(e[0], e[1], e[2]) for e in events], success=bool(out.get("success")),
        centered=bool(out.get("success")), touchdown_error_m=None, yaw_offset_deg=None,
        duration_s=float(t[-1]), failure=out.get("failure"), tilt_max=ls["tilt_max"],
        centering=out.get("centering"))
