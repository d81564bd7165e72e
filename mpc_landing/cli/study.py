"""Experiment studies: run (resumable) and status."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

from .common import UsageError, _emit, count, folder_out


def _load(args):
    from ..study.config import StudyError, load

    try:
        study = load(args.config)
    except StudyError as exc:
        raise UsageError(str(exc)) from None
    db = Path(args.db) if args.db else Path(args.config).with_suffix(".sqlite")
    return study, db


def cmd_study_run(args) -> int:
    from ..study.config import StudyError
    from ..study.runner import run

    study, db = _load(args)
    try:
        out = run(study, db, workers=args.workers, retry_failed=args.retry_failed,
                  progress=not args.json, dask=args.dask)
    except StudyError as exc:
        raise UsageError(str(exc)) from None
    except KeyboardInterrupt:  # (the second Ctrl-C: the trials in flight abandoned)
        print(f"stopped: the trials in flight were abandoned; the ledger {db} holds every "
              f"finished trial; run again to resume", file=sys.stderr)
        return 130
    out["db"] = str(db)
    if out["interrupted"]:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # (a late second Ctrl-C: nothing to stop)
        out["stopped"] = (f"stopped: {out['ran']} trials recorded this run, the ones in flight "
                          f"included; {out['not_started']} not started; the ledger {db} holds "
                          f"every finished trial; run again to resume")
        _emit(out, args.json, [out["stopped"]])
        return 130
    _emit(out, args.json, [f"{study.name}: {out['planned']} trials planned, {out['skipped']} "
                           f"already done, {out['ran']} run ({out['crashed']} crashed) in "
                           f"{out['seconds']:.1f} s; ledger {db}"])
    return 0


def cmd_study_status(args) -> int:
    from ..study.config import StudyError, parse
    from ..study.ledger import Ledger, config_of
    from ..study.runner import code_version, status

    db = Path(args.db)
    if not db.is_file():
        raise UsageError(f"DB: {db} does not exist (run the study first)")
    try:  # the ledger holds its study's config
        led = Ledger(db)
        meta = led.meta()
        led.close()
        study = parse(config_of(db, meta), str(db))
        rows, codes = status(study, db)
    except StudyError as exc:
        raise UsageError(str(exc)) from None
    lines = [f"{study.name}: cell  controller  values  done/planned  success (Wilson 95 %)"]
    for r in rows:
        w = r["success_wilson95"]
        rate = "-" if w is None else (f"{r['success']}/{r['of']} "
                                      f"({100 * w[0]:.1f}-{100 * w[1]:.1f} %)")
        vals = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                         for k, v in r["values"].items()) or "-"
        lines.append(f"  {r['cell']:3d}  {r['controller']:<10} {vals:<24} "
                     f"{r['done']}/{r['planned']}  {rate}"
                     + (f"  {r['crashed']} crashed" if r["crashed"] else ""))
    other = sum(n for c, n in codes.items() if c != code_version())
    if other:
        lines.append(f"  (and {other} trials of other code versions: this code's trials are "
                     f"new ones; `study run` runs them, `study report` shows the last run's)")
    _emit({"study": study.name, "cells": rows, "rows_by_code_version": codes}, args.json,
          lines)
    return 0


def cmd_study_report(args) -> int:
    from ..study.report import write

    db = Path(args.db)
    if not db.is_file():
        raise UsageError(f"DB: {db} does not exist")
    try:
        out = write(db, args.out)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    _emit({"out": out["out"], "pairs": out["pairs"]}, args.json,
          [f"report: {out['out']}/index.html, report.md, trials.parquet "
           f"({out['meta']['trials']} trials, {len(out['cells'])} cells)"])
    return 0


def add_parsers(sub) -> None:
    st = sub.add_parser("study", help="experiment studies: seeded trials, resumable ledger")
    ssub = st.add_subparsers(dest="what", required=True)
    r = ssub.add_parser("run", help="run (or resume) a study config")
    r.add_argument("config", help="the study's TOML")
    r.add_argument("--workers", type=count(1, 256), default=None,
                   help="processes (default: all cores)")
    r.add_argument("--db", help="the ledger (default: CONFIG with .sqlite)")
    r.add_argument("--retry-failed", action="store_true", help="rerun crashed trials")
    r.add_argument("--dask", help="run on Dask: 'local' (a LocalCluster of --workers) or a "
                   "scheduler address (tcp://host:port).  Trust: the results a cluster returns "
                   "are unpickled here, so a cluster you do not control can run code in this "
                   "process; use only your own")
    r.add_argument("--json", action="store_true")
    r.set_defaults(func=cmd_study_run)
    s = ssub.add_parser("status", help="progress and success per cell of a ledger")
    s.add_argument("db", help="the study's ledger (.sqlite)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_study_status)
    rp = ssub.add_parser("report", help="the offline HTML/Markdown report of a ledger")
    rp.add_argument("db", help="the study's ledger (.sqlite)")
    rp.add_argument("--out", type=folder_out, required=True, help="folder for the report")
    rp.add_argument("--json", action="store_true")
    rp.set_defaults(func=cmd_study_report)
