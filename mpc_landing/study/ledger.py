"""The study's ledger: one SQLite file (WAL, busy timeout), written by the parent only.

A row per *finished* trial -- its outcome (``landed``, ``failed``: a landing that did not
succeed, ``crashed``: an exception, with its traceback), the landing's summary as JSON -- and
the study's fingerprint.  Nothing is stored as running: a trial that is not recorded is not
done, so a kill leaves nothing stuck (docs/architecture.md).  A damaged ledger (another schema,
bad JSON, a summary that is not a landing's) is one :class:`StudyError` naming what is wrong;
so is a ledger locked by another process, or a disk that is full.
"""

from __future__ import annotations

import fcntl
import json
import os
import sqlite3
import time
from pathlib import Path

from .config import Study, StudyError

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS trials (
    id TEXT PRIMARY KEY, cell INTEGER NOT NULL, controller TEXT NOT NULL,
    seed INTEGER NOT NULL, outcome TEXT NOT NULL, success INTEGER,
    summary TEXT, traceback TEXT, seconds REAL, finished REAL NOT NULL, code TEXT NOT NULL);
"""


COLUMNS = ("id", "cell", "controller", "seed", "outcome", "success", "summary", "traceback",
           "seconds", "finished")
OUTCOMES = ("landed", "failed", "crashed")


def database_error(path, exc: sqlite3.Error) -> StudyError:
    """One line for a SQLite error on the ledger at ``path``."""
    text = str(exc)
    if "locked" in text or "busy" in text:
        return StudyError(f"--db: {path} is locked by another process ({text}): the ledger "
                          f"holds every finished trial; run again when it is free")
    if "full" in text or "disk I/O" in text:
        return StudyError(f"--db: {path}: {text} (disk full?): the ledger holds every "
                          f"finished trial; free some space and run again to resume")
    return StudyError(f"--db: {path} is not a study ledger ({text})")


class Ledger:
    def __init__(self, path: str | Path):
        self.path = Path(path)
        if self.path.is_dir():
            raise StudyError(f"--db: {self.path} is a folder")
        if not self.path.parent.is_dir():
            raise StudyError(f"--db: folder {self.path.parent} does not exist")
        try:
            self.db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
            self.db.execute("PRAGMA busy_timeout = 30000")
            tables = {r[0] for r in self.db.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table'")}
            if tables and not {"meta", "trials"} <= tables:
                self.db.close()
                raise StudyError(f"--db: {self.path} is another program's database (tables "
                                 f"{', '.join(sorted(tables))}), not a study ledger")
            if tables:
                cols = {r[1] for r in self.db.execute("PRAGMA table_info(trials)")}
                missing = [c for c in COLUMNS if c not in cols]
                if missing:
                    self.db.close()
                    raise StudyError(f"--db: {self.path}: its trials table has no column "
                                     f"{', '.join(missing)} (another schema), not a study "
                                     f"ledger")
            self.db.execute("PRAGMA journal_mode = WAL")
            self.db.executescript(SCHEMA)
            cols = {r[1] for r in self.db.execute("PRAGMA table_info(trials)")}
            if "code" not in cols:  # a ledger from before the per-trial code version
                last = dict(self.db.execute("SELECT key, value FROM meta")).get(
                    "code_version", "")
                self.db.execute("ALTER TABLE trials ADD COLUMN code TEXT NOT NULL DEFAULT "
                                "''")
                self.db.execute("UPDATE trials SET code = ?", (last,))
        except sqlite3.DatabaseError as exc:
            raise database_error(self.path, exc) from None
        self._lock = None

    def lock(self) -> None:
        """Hold the ledger for one run: a second ``study run`` on it is refused (an advisory
        lock on ``DB.lock``, released when this process ends, killed or not)."""
        path = self.path.with_name(self.path.name + ".lock")
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.read(fd, 32).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise StudyError(f"--db: {self.path} is in use by another study run (pid "
                             f"{owner}); wait for it, or stop it first") from None
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self._lock = fd

    def close(self) -> None:
        self.db.close()
        if self._lock is not None:
            os.close(self._lock)  # (the lock goes with it)
            self._lock = None

    def meta(self) -> dict:
        return dict(self.db.execute("SELECT key, value FROM meta"))

    def claim(self, study: Study) -> None:
        """Bind the ledger to ``study``; a ledger of another study or of this study with
        another config is refused, saying what differs."""
        m = self.meta()
        config = json.dumps(study.source, sort_keys=True, default=str)
        if not m:
            with self.db:
                self.db.execute("BEGIN")
                self.db.executemany("INSERT INTO meta VALUES (?, ?)", [
                    ("name", study.name), ("fingerprint", study.fingerprint),
                    ("config", config), ("created", str(time.time()))])
            return
        if m.get("name") != study.name:
            raise StudyError(f"--db: {self.path} holds study {m.get('name')!r}, not "
                             f"{study.name!r}")
        if m.get("fingerprint") != study.fingerprint:
            old = config_of(self.path, m)
            raise StudyError(f"--db: {self.path} was run with another config of "
                             f"{study.name!r}: {_diff(old, study.source)}")

    def note(self, key: str, value: str) -> None:
        """Metadata of the latest run (not part of the fingerprint)."""
        with self.db:
            self.db.execute("BEGIN")
            self.db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))

    def outcomes(self) -> dict[str, str]:
        return dict(self.db.execute("SELECT id, outcome FROM trials"))

    def record(self, trial, outcome: str, summary: dict | None, tb: str | None,
               seconds: float, code: str) -> None:
        success = None if summary is None else int(bool(summary["success"]))
        with self.db:
            self.db.execute("BEGIN")
            self.db.execute("INSERT OR REPLACE INTO trials VALUES (?,?,?,?,?,?,?,?,?,?,?)", (
                trial.id, trial.cell, trial.controller, trial.seed, outcome, success,
                None if summary is None else json.dumps(summary), tb, seconds, time.time(),
                code))

    def codes(self) -> dict[str, int]:
        """Rows per code version (a trial's id includes it: another version's rows are other
        trials)."""
        return dict(self.db.execute("SELECT code, COUNT(*) FROM trials GROUP BY code"))

    def rows(self, code: str | None = None):
        """The finished trials, of code version ``code`` if given."""
        where = "" if code is None else " WHERE code = ?"
        cur = self.db.execute("SELECT id, cell, controller, seed, outcome, success, summary, "
                              f"traceback, seconds, code FROM trials{where} ORDER BY cell, seed",
                              () if code is None else (code,))
        names = [d[0] for d in cur.description]
        for r in cur:
            d = dict(zip(names, r))
            d["summary"] = _summary(self.path, d)
            yield d


def _diff(old: dict, new: dict, prefix: str = "") -> str:
    out = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k, "<absent>"), new.get(k, "<absent>")
        if isinstance(a, dict) and isinstance(b, dict):
            d = _diff(a, b, f"{prefix}{k}.")
            if d:
                out.append(d)
        elif a != b:
            out.append(f"{prefix}{k}: {a!r} -> {b!r}")
    return "; ".join(out)


def config_of(path, meta: dict) -> dict:
    """The study config a ledger's meta holds (a table); a StudyError naming the damage."""
    if "config" not in meta:
        raise StudyError(f"DB: {path} holds no study config (not run yet, or damaged)")
    try:
        config = json.loads(meta["config"])
    except (json.JSONDecodeError, TypeError):
        raise StudyError(f"DB: {path}: its study config is not JSON (damaged)") from None
    if not isinstance(config, dict):
        raise StudyError(f"DB: {path}: its study config is a {type(config).__name__}, not a "
                         f"table (damaged)")
    return config


# what a trial's summary must hold for the report and the status (name -> types)
_SUMMARY = {"success": (bool,), "centered": (bool,),
            "touchdown_error_m": (int, float, type(None)),
            "duration_s": (int, float), "failure": (str, type(None))}


def _summary(path, row: dict):
    """A ledger row's summary, checked; a StudyError naming the trial for a damaged one."""
    where = f"DB: {path}: trial {row['id']!r}"
    if row["outcome"] not in OUTCOMES:
        raise StudyError(f"{where}: outcome {row['outcome']!r} is not one of "
                         f"{', '.join(OUTCOMES)} (damaged)")
    if row["summary"] is None:
        if row["outcome"] != "crashed":
            raise StudyError(f"{where}: {row['outcome']} with no summary (damaged)")
        return None
    try:
        s = json.loads(row["summary"])
    except (json.JSONDecodeError, TypeError):
        raise StudyError(f"{where}: its summary is not JSON (damaged)") from None
    if not isinstance(s, dict):
        raise StudyError(f"{where}: its summary is not a table (damaged)")
    for key, types in _SUMMARY.items():
        if not isinstance(s.get(key), types) or (isinstance(s.get(key), bool)
                                                 and bool not in types):
            raise StudyError(f"{where}: summary {key} is {s.get(key)!r} (damaged)")
    return s
