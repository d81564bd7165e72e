"""Run a study's trials on a process pool, the parent writing each result to the ledger.

A trial is exactly ``mpc-landing land --scenario FILE --seed N --json`` with the cell's values
(the same function, the same numbers).  Re-running resumes: finished trials are skipped
(crashed ones rerun only with ``retry_failed``); Ctrl-C stops after the trials in flight are
abandoned, the ledger holding exactly the finished ones.
"""

from __future__ import annotations

import hashlib
import os
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

from ..stats import wilson_interval
from .config import Study
from .ledger import Ledger

PACKAGE = Path(__file__).resolve().parents[1]


def code_version() -> str:
    """A hash of the package's source: a trial's result depends on it."""
    h = hashlib.sha256()
    for p in sorted(PACKAGE.rglob("*.py")):
        h.update(str(p.relative_to(PACKAGE)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def run_trial(trial) -> tuple:
    """``(id, outcome, summary, traceback, seconds)``; never raises."""
    from ..loop import run_landing

    t0 = time.perf_counter()
    try:
        r = run_landing(trial.scenario, trial.controller, trial.seed, camera=trial.camera)
        summary = r.summary()
        return (trial.id, "landed" if r.success else "failed", summary, None,
                time.perf_counter() - t0)
    except Exception:  # noqa: BLE001 - a crashed trial is recorded with its traceback
        return trial.id, "crashed", None, traceback.format_exc(), time.perf_counter() - t0


def plan(study: Study, ledger: Ledger, retry_failed: bool = False):
    """The study's trials and those still to run."""
    trials = study.trials(code_version())
    done = ledger.outcomes()
    todo = [t for t in trials if t.id not in done or (retry_failed and done[t.id] == "crashed")]
    return trials, todo


def run(study: Study, db: str | Path, workers: int | None = None, retry_failed: bool = False,
        progress: bool = True) -> dict:
    """Run what is not done; returns counts (planned, skipped, ran, crashed, seconds)."""
    ledger = Ledger(db)
    try:
        ledger.claim(study)
        ledger.note("code_version", code_version())
        trials, todo = plan(study, ledger, retry_failed)
        by_id = {t.id: t for t in todo}
        workers = workers or os.cpu_count() or 1
        bar = _bar(len(trials), len(trials) - len(todo), progress)
        t0, ran, crashed, landed = time.perf_counter(), 0, 0, 0
        pending: set = set()
        queue = list(todo)
        pool = ProcessPoolExecutor(workers)
        try:
            while queue or pending:
                while queue and len(pending) < 2 * workers:
                    pending.add(pool.submit(run_trial, queue.pop(0)))
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in finished:
                    tid, outcome, summary, tb, sec = f.result()
                    ledger.record(by_id[tid], outcome, summary, tb, sec)
                    ran += 1
                    crashed += outcome == "crashed"
                    landed += outcome == "landed"
                    bar.update(1, landed, ran)
        except KeyboardInterrupt:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
            bar.close()
        return {"planned": len(trials), "skipped": len(trials) - len(todo), "ran": ran,
                "crashed": crashed, "seconds": time.perf_counter() - t0}
    finally:
        ledger.close()


def status(study: Study, db: str | Path) -> list[dict]:
    """Per cell: trials done of planned, successes with the Wilson interval, crashes."""
    ledger = Ledger(db)
    try:
        ledger.claim(study)
        planned = study.trials(code_version())
        outcomes = ledger.outcomes()
        rows = []
        for cell in study.cells():
            mine = [t for t in planned if t.cell == cell.index]
            got = [outcomes[t.id] for t in mine if t.id in outcomes]
            ok = got.count("landed")
            n = len(got) - got.count("crashed")
            rows.append({"cell": cell.index, "controller": cell.controller,
                         "values": dict(cell.values), "done": len(got), "planned": len(mine),
                         "success": ok, "of": n,
                         "success_wilson95": list(wilson_interval(ok, n)) if n else None,
                         "crashed": got.count("crashed")})
        return rows
    finally:
        ledger.close()


class _bar:
    """tqdm's bar with the running success rate, or nothing."""

    def __init__(self, total: int, done: int, show: bool):
        self._t = None
        if show:
            from tqdm import tqdm

            self._t = tqdm(total=total, initial=done, unit="trial", dynamic_ncols=True)

    def update(self, n: int, landed: int, ran: int) -> None:
        if self._t is not None:
            self._t.update(n)
            self._t.set_postfix_str(f"success {100 * landed / max(ran, 1):.1f} % this run")

    def close(self) -> None:
        if self._t is not None:
            self._t.close()
