"""The study's ledger: one SQLite file (WAL, busy timeout), written by the parent only.

A row per *finished* trial -- its outcome (``landed``, ``failed``: a landing that did not
succeed, ``crashed``: an exception, with its traceback), the landing's summary as JSON -- and
the study's fingerprint.  Nothing is stored as running: a trial that is not recorded is not
done, so a kill leaves nothing stuck (notes/studies.md).
"""

from __future__ import annotations

import json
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
            raise StudyError(f"--db: {self.path} is not a study ledger ({exc})") from None

    def close(self) -> None:
        self.db.close()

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
            old = json.loads(m.get("config", "{}"))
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
            d["summary"] = None if d["summary"] is None else json.loads(d["summary"])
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
