"""Run a study's trials on a process pool, the parent writing each result to the ledger.

A trial is exactly ``mpc-landing land --scenario FILE --seed N --json`` with the cell's values
(the same function, the same numbers).  Re-running resumes: finished trials are skipped
(crashed ones rerun only with ``retry_failed``).  The first Ctrl-C starts no new trial and
records the ones in flight (one line says so); a second abandons those.  The ledger holds
exactly the finished trials either way.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import itertools
import json
import os
import signal
import sqlite3
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

from ..stats import wilson_interval
from .config import Study
from .ledger import Ledger, database_error

PACKAGE = Path(__file__).resolve().parents[1]


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """A hash of the package's source (read once per process): a trial's result depends
    on it."""
    h = hashlib.sha256()
    for p in sorted(PACKAGE.rglob("*.py")):
        h.update(str(p.relative_to(PACKAGE)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def run_trial(trial) -> tuple:
    """``(id, outcome, summary, traceback, seconds)``; never raises."""
    from ..trials.simulated import run_landing

    t0 = time.perf_counter()
    try:
        r = run_landing(trial.scenario, trial.controller, trial.seed, camera=trial.camera)
        summary = r.summary()
        return (trial.id, "landed" if r.success else "failed", summary, None,
                time.perf_counter() - t0)
    except Exception:  # noqa: BLE001 - a crashed trial is recorded with its traceback
        return trial.id, "crashed", None, traceback.format_exc(), time.perf_counter() - t0


def plan(study: Study, ledger: Ledger, version: str, retry_failed: bool = False):
    """The study's trials (of code ``version``) and those still to run."""
    trials = study.trials(version)
    done = ledger.outcomes()
    todo = [t for t in trials if t.id not in done or (retry_failed and done[t.id] == "crashed")]
    return trials, todo


def _end_with_parent() -> None:
    """A pool worker's start: the kernel sends it SIGTERM when its parent dies (Linux
    ``PR_SET_PDEATHSIG``), so a killed ``study run`` leaves no worker behind; Ctrl-C (SIGINT to
    the terminal's process group) is the parent's to handle, so the worker ignores it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # (not Linux: the pool's own shutdown only)
        pass


class Stop:
    """Ctrl-C during a run: the first sets ``requested`` (no new trial starts; the ones in
    flight finish and are recorded), the second raises KeyboardInterrupt (they are abandoned).
    Installed only in the main thread; elsewhere Ctrl-C keeps Python's default."""

    def __init__(self, announce=None):
        self.requested = False
        self.in_flight = 0
        self._announce = announce
        self._old = None

    def __enter__(self):
        import threading

        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        if self._announce is not None:
            self._announce(self.in_flight)

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False


def _pool_results(todo, workers: int, stop: Stop):
    """Trial results as they finish, on a process pool (at most 2 x workers in flight; none
    started once ``stop`` is requested)."""
    pool = ProcessPoolExecutor(workers, initializer=_end_with_parent)
    queue = iter(todo)
    pending = {pool.submit(run_trial, t) for t in itertools.islice(queue, 2 * workers)}
    abandon = True
    try:
        while pending:
            stop.in_flight = len(pending)
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            if not stop.requested:
                pending |= {pool.submit(run_trial, t)
                            for t in itertools.islice(queue, len(finished))}
            for f in finished:
                yield f.result()
        abandon = False
    finally:
        if abandon:  # (a second Ctrl-C, or the caller stopped reading: end the workers now)
            for proc in list((pool._processes or {}).values()):
                proc.terminate()
        pool.shutdown(wait=True, cancel_futures=True)


def connect_dask(address: str, workers: int):
    """A Dask client: ``local`` starts a LocalCluster of ``workers`` processes, anything
    else is a scheduler's address.  A StudyError if Dask is missing or unreachable."""
    from .config import StudyError

    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise StudyError("--dask: Dask is not installed (pip install 'mpc_landing[dask]')") \
            from None
    if address == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, host="127.0.0.1")
        return Client(cluster), cluster
    try:
        return Client(address, timeout="5s"), None
    except (OSError, TimeoutError, ValueError) as exc:
        raise StudyError(f"--dask: cannot reach a scheduler at {address!r}: {exc}") from None


def run_trials(trials) -> list[tuple]:
    """Several trials in one task (a Dask task costs milliseconds of scheduling)."""
    return [run_trial(t) for t in trials]


def _dask_results(todo, client, workers: int, stop: Stop):
    from distributed import as_completed

    size = max(1, min(8, len(todo) // (4 * workers)))  # >= 4 tasks per worker, <= 8 trials
    chunks = [todo[i:i + size] for i in range(0, len(todo), size)]
    futures = [client.submit(run_trials, c, pure=False) for c in chunks]
    try:
        done = set()
        for f in as_completed(futures):
            done.add(f.key)
            yield from f.result()
            if stop.requested:  # (queued tasks cancelled; those running finish)
                client.cancel([g for g in futures if g.key not in done and
                               g.status == "pending"])
    finally:
        client.cancel(futures)


def run(study: Study, db: str | Path, workers: int | None = None, retry_failed: bool = False,
        progress: bool = True, dask: str | None = None) -> dict:
    """Run what is not done, on a process pool or (``dask``: "local" or an address) a Dask
    cluster; only this process writes the ledger.  Returns counts (planned, skipped, ran,
    crashed, seconds, ledger_seconds: the time spent writing the ledger, interrupted: a
    Ctrl-C stopped it, not_started: the trials it left).  A second Ctrl-C raises
    KeyboardInterrupt, the finished trials recorded."""
    workers = workers or os.cpu_count() or 1
    # (the cluster first: an unreachable one leaves the ledger untouched)
    client, cluster = connect_dask(dask, workers) if dask is not None else (None, None)
    ledger = None
    try:
        ledger = Ledger(db)
        ledger.lock()  # (a second run on this ledger is refused)
        ledger.claim(study)
        version = code_version()
        trials, todo = plan(study, ledger, version, retry_failed)
        ledger.note("code_version", version)
        by_id = {t.id: t for t in todo}
        bar = _bar(len(trials), len(trials) - len(todo), progress)
        t0, ran, crashed, landed, t_ledger = time.perf_counter(), 0, 0, 0, 0.0
        stop = Stop(lambda n: bar.say(f"stopping: finishing the {n} trials in flight "
                                      f"(Ctrl-C again abandons them)"))
        results = _dask_results(todo, client, workers, stop) if client is not None else \
            _pool_results(todo, workers, stop)
        try:
            with stop:
                for tid, outcome, summary, tb, sec in results:
                    t1 = time.perf_counter()
                    ledger.record(by_id[tid], outcome, summary, tb, sec, version)
                    t_ledger += time.perf_counter() - t1
                    ran += 1
                    crashed += outcome == "crashed"
                    landed += outcome == "landed"
                    bar.update(1, landed, ran)
        finally:
            results.close()
            bar.close()
        wall = time.perf_counter() - t0
        ledger.note("last_run", json.dumps({"seconds": wall, "ran": ran, "workers": workers,
                                            "backend": "dask " + dask if dask else "pool"}))
        return {"planned": len(trials), "skipped": len(trials) - len(todo), "ran": ran,
                "crashed": crashed, "seconds": wall, "ledger_seconds": t_ledger,
                "interrupted": stop.requested, "not_started": len(todo) - ran}
    except sqlite3.Error as exc:  # (a lock held too long, a full disk: the ledger is intact)
        raise database_error(db, exc) from None
    finally:
        if ledger is not None:
            ledger.close()
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def status(study: Study, db: str | Path) -> list[dict]:
    """Per cell: trials done of planned, successes with the Wilson interval, crashes."""
    ledger = Ledger(db)
    try:
        ledger.claim(study)
        outcomes = ledger.outcomes()
        for row in ledger.rows():  # (a damaged row: one clear line, here too)
            pass
        by_cell: dict[int, list] = {}
        for t in study.trials(code_version()):
            by_cell.setdefault(t.cell, []).append(t)
        rows = []
        for cell in study.cells():
            mine = by_cell.get(cell.index, [])
            got = [outcomes[t.id] for t in mine if t.id in outcomes]
            ok = got.count("landed")
            n = len(got) - got.count("crashed")
            rows.append({"cell": cell.index, "controller": cell.controller,
                         "values": dict(cell.values), "done": len(got), "planned": len(mine),
                         "success": ok, "of": n,
                         "success_wilson95": list(wilson_interval(ok, n)) if n else None,
                         "crashed": got.count("crashed")})
        return rows, ledger.codes()
    finally:
        ledger.close()


class _bar:
    """tqdm's bar with the running success rate on a terminal, or nothing."""

    def __init__(self, total: int, done: int, show: bool):
        import sys

        self._t = None
        if show and sys.stderr.isatty():  # (piped or logged: the result alone)
            from tqdm import tqdm

            self._t = tqdm(total=total, initial=done, unit="trial", dynamic_ncols=True)

    def update(self, n: int, landed: int, ran: int) -> None:
        if self._t is not None:
            self._t.update(n)
            self._t.set_postfix_str(f"success {100 * landed / max(ran, 1):.1f} % this run")

    def say(self, text: str) -> None:
        """A line on stderr, above the bar (shown with or without one)."""
        import sys

        if self._t is not None:
            self._t.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._t is not None:
            self._t.close()
