"""Kill the study runner with SIGKILL at 20 random moments of one study, resuming each time;
then compare its ledger with an uninterrupted run of the same trials.

    .venv/bin/python benchmarks/study_kill_resume.py [KILLS] [SEEDS]

Prints the kills that landed mid-run, the trials finished, duplicates, and the trials whose
summary differs from the uninterrupted run (all three must be: planned, 0, 0).
"""

import json
import os
import random
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mpc_landing.cli.common import Parser, count
from mpc_landing.study.config import load
from mpc_landing.study.ledger import Ledger
from mpc_landing.study.runner import run

SMOKE = Path(__file__).resolve().parents[1] / "experiments" / "studies" / "smoke.toml"


def main() -> None:
    ap = Parser(prog="study_kill_resume", description=__doc__.splitlines()[0])
    ap.add_argument("kills", type=count(1, 10**4), nargs="?", default=20)
    ap.add_argument("seeds", type=count(1, 10**6), nargs="?", default=150)
    args = ap.parse_args()
    kills, seeds = args.kills, args.seeds
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "kill.toml"
        cfg.write_text(SMOKE.read_text().replace("seeds = 3", f"seeds = {seeds}"))
        ref = Path(tmp) / "ref.sqlite"
        t0 = time.perf_counter()
        run(load(cfg), ref, workers=2, progress=False)
        t_full = time.perf_counter() - t0
        db = Path(tmp) / "k.sqlite"
        cmd = [sys.executable, "-m", "mpc_landing.cli", "study", "run", str(cfg), "--db",
               str(db), "--workers", "2", "--json"]
        rng = random.Random(1)
        landed = 0
        for _ in range(kills):
            p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                 start_new_session=True)
            time.sleep(rng.uniform(0.5, 2.5))  # (start-up is ~1.5 s: some kills land before any trial)
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                landed += 1
            p.wait(timeout=60)
            ledger = Ledger(db)  # (made empty if the kill came before the run made it)
            finished = len(ledger.outcomes())
            ledger.close()
            if finished == 4 * seeds:
                break
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, timeout=600)
        got = {r["id"]: r["summary"] for r in Ledger(db).rows()}
        want = {r["id"]: r["summary"] for r in Ledger(ref).rows()}
        rows, distinct = sqlite3.connect(db).execute(
            "SELECT COUNT(*), COUNT(DISTINCT id) FROM trials").fetchone()
        print(json.dumps({"planned": len(want), "kills_mid_run": landed, "finished": len(got),
                          "duplicates": rows - distinct,
                          "differ_from_uninterrupted": sum(got.get(k) != v
                                                           for k, v in want.items()),
                          "uninterrupted_s": round(t_full, 1)}))


if __name__ == "__main__":
    main()
