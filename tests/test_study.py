"""Studies: config validation, a trial is `land`, resume after SIGKILL, refusals."""

import json
import os
import random
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mpc_landing.cli import main
from mpc_landing.study import runner
from mpc_landing.study.config import StudyError, load, parse
from mpc_landing.study.ledger import Ledger

SMOKE = Path(__file__).resolve().parents[1] / "experiments" / "studies" / "smoke.toml"


def _cfg(**over):
    d = {"study": {"name": "t", "seeds": 2, "controllers": ["lqr-k3"]},
         "base": {"scenario": "s0_calm", "duration": 30.0},
         "sweep": [{"key": "camera_latency", "values": [0.05, 0.1]}]}
    for k, v in over.items():
        sect, _, key = k.partition("__")
        if key:
            d[sect][key] = v
        else:
            d[sect] = v
    return d


@pytest.mark.parametrize("over, needle", [
    ({"study__seeds": 0}, "study.seeds"), ({"study__seeds": "many"}, "study.seeds"),
    ({"study__seed_start": -1}, "study.seed_start"),
    ({"study__controllers": ["nope"]}, "study.controllers"),
    ({"study__controllers": []}, "study.controllers"),
    ({"study__camera": "ir"}, "study.camera"), ({"study__name": ""}, "study.name"),
    ({"study__color": 1}, "unknown key"), ({"extra": {}}, "unknown section"),
    ({"base__scenario": "no-such"}, "not found"), ({"base__speed_of_light": 3}, "unknown"),
    ({"base__duration": -5}, "duration"),
    ({"sweep": [{"key": "warp", "values": [1]}]}, "sweep[0].key"),
    ({"sweep": [{"key": "gust_std", "values": []}]}, "sweep[0].values"),
    ({"sweep": [{"key": "gust_std", "values": [0.1, 0.1]}]}, "repeated"),
    ({"sweep": [{"key": "gust_std", "range": {"start": 0, "stop": 1}}]}, "range"),
    ({"sweep": [{"key": "gust_std", "values": [1], "range": {}}]}, "either"),
    ({"sweep": [{"key": "gust_tau", "values": [0.0, 1.0]}]}, "gust_tau"),
    ({"sweep": [{"key": "gust_std", "values": [0.1]}, {"key": "gust_std", "values": [1]}]},
     "swept twice"),
])
def test_bad_configs_name_the_key(over, needle):
    with pytest.raises(StudyError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        parse(_cfg(**over))


def test_cells_are_the_grid_times_the_controllers():
    st = parse(_cfg(study={"name": "g", "seeds": 3, "controllers": ["mpc", "lqr-k3"]},
                    sweep=[{"key": "gust_std", "range": {"start": 0.0, "stop": 1.0, "num": 3}},
                           {"key": "camera_latency", "values": [0.05, 0.1]}]))
    cells = st.cells()
    assert len(cells) == 2 * 3 * 2 and len(st.trials("v")) == 36
    assert {c.scenario.gust_std for c in cells} == {0.0, 0.5, 1.0}
    assert len({t.id for t in st.trials("v")}) == 36  # distinct trials, distinct ids
    assert {t.id for t in st.trials("v")}.isdisjoint({t.id for t in st.trials("w")})


def test_a_trial_is_exactly_land(tmp_path, capsys):
    st = load(SMOKE)
    trial = st.trials(runner.code_version())[4]  # a swept cell, seed 1
    _, outcome, summary, tb, _ = runner.run_trial(trial)
    assert tb is None
    scen = tmp_path / "cell.toml"
    vals = trial.scenario.values()
    scen.write_text("".join(f"{k} = {json.dumps(v)}\n" for k, v in vals.items()
                            if v is not None))
    code = main(["land", "--scenario", str(scen), "--seed", str(trial.seed), "--controller",
                 trial.controller, "--json"])
    land = json.loads(capsys.readouterr().out)
    assert code == (0 if summary["success"] else 1)
    assert land == summary


from mpc_landing.trials.simulated import run_landing as _REAL_RUN_LANDING  # noqa: E402


def _crash_on_seed_1(scenario, controller, seed, **kw):
    if seed == 1:
        raise ZeroDivisionError("a trial that crashes")
    return _REAL_RUN_LANDING(scenario, controller, seed, **kw)


@pytest.mark.pool
def test_resume_refusals_and_retry(tmp_path, monkeypatch):
    db = tmp_path / "l.sqlite"
    st = load(SMOKE)
    first = runner.run(st, db, workers=2, progress=False)
    assert first["ran"] == 12 and first["skipped"] == 0
    again = runner.run(st, db, workers=2, progress=False)
    assert again["ran"] == 0 and again["skipped"] == 12
    # another config of the same study: refused, saying what changed
    d = json.loads(json.dumps(st.source))
    d["study"]["seeds"] = 4
    with pytest.raises(StudyError, match=r"study.seeds: 3 -> 4"):
        runner.run(parse(d), db, progress=False)
    d["study"]["name"] = "other"
    with pytest.raises(StudyError, match="holds study 'smoke'"):
        runner.run(parse(d), db, progress=False)
    # a crashed trial is recorded with its traceback; --retry-failed reruns it
    import mpc_landing.trials.simulated as loop

    db2 = tmp_path / "c.sqlite"
    monkeypatch.setattr(loop, "run_landing", _crash_on_seed_1)  # (forked workers inherit it)
    out = runner.run(st, db2, workers=1, progress=False)
    assert out["crashed"] == 4
    rows = list(Ledger(db2).rows())
    assert sum(r["outcome"] == "crashed" for r in rows) == 4
    assert all("ZeroDivisionError" in r["traceback"] for r in rows if r["outcome"] == "crashed")
    monkeypatch.setattr(loop, "run_landing", _REAL_RUN_LANDING)
    assert runner.run(st, db2, workers=1, progress=False)["ran"] == 0
    out = runner.run(st, db2, workers=1, retry_failed=True, progress=False)
    assert out["ran"] == 4 and out["crashed"] == 0


@pytest.mark.study
@pytest.mark.pool
def test_sigkill_at_random_moments_then_resume_gives_the_uninterrupted_ledger(tmp_path):
    cfg = tmp_path / "k.toml"
    cfg.write_text(SMOKE.read_text().replace("seeds = 3", "seeds = 12"))
    ref = tmp_path / "ref.sqlite"
    runner.run(load(cfg), ref, workers=2, progress=False)
    db = tmp_path / "k.sqlite"
    cmd = [sys.executable, "-m", "mpc_landing.cli", "study", "run", str(cfg), "--db", str(db),
           "--workers", "2", "--json"]
    rng = random.Random(3)
    kills = 0
    for _ in range(6):
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)
        time.sleep(rng.uniform(0.5, 2.0))  # (start-up alone is ~1.5 s: the first kills land)
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            kills += 1
        p.wait(timeout=30)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, timeout=300)
    assert kills >= 2
    got = {r["id"]: r for r in Ledger(db).rows()}
    want = {r["id"]: r for r in Ledger(ref).rows()}
    assert len(got) == len(want) == 48  # exactly the planned trials, none twice
    assert {k: v["summary"] for k, v in got.items()} == {k: v["summary"]
                                                          for k, v in want.items()}
    n = sqlite3.connect(db).execute("SELECT COUNT(*), COUNT(DISTINCT id) FROM trials").fetchone()
    assert n == (48, 48)


@pytest.mark.parametrize("argv, needle", [
    (["study", "run", "/no/such.toml"], "no such file"),
    (["study", "run", str(SMOKE), "--workers", "0"], "--workers"),
    (["study", "run", str(SMOKE), "--db", "/no/such/folder/x.sqlite"], "--db"),
    (["study", "status", "/no/such.sqlite"], "does not exist"),
])
def test_study_cli_bad_input(capsys, argv, needle):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1


@pytest.mark.pool
def test_land_seeds_is_a_one_cell_study(capsys, tmp_path):
    """`land --seeds` through the study runner gives the statistics of the same landings
    flown one by one (numpy's percentiles, the Wilson interval's closed form)."""
    import numpy as np

    from mpc_landing.stats import wilson_interval
    from mpc_landing.world.scenario import Scenario

    code = main(["land", "--scenario", "s0_calm", "--controller", "lqr-k3", "--seeds", "4",
                 "--seed-start", "0", "--workers", "2", "--json", "--db",
                 str(tmp_path / "l.sqlite")])
    out = json.loads(capsys.readouterr().out)
    flown = [_REAL_RUN_LANDING(Scenario.load("s0_calm"), "lqr-k3", s) for s in range(4)]
    errs = [r.touchdown_error_m for r in flown if r.success]
    ok = sum(r.success for r in flown)
    ref = {"success": ok, "touchdown_error_median_m": float(np.percentile(errs, 50)),
           "touchdown_error_p95_m": float(np.percentile(errs, 95)),
           "touchdown_error_worst_m": max(errs),
           "time_to_land_median_s": float(np.median([r.duration_s for r in flown
                                                     if r.success]))}
    assert code == 0 and out["success"] == ok
    assert out["success_wilson95"] == pytest.approx(list(wilson_interval(ok, 4)), rel=1e-12)
    for k in ("touchdown_error_median_m", "touchdown_error_p95_m", "touchdown_error_worst_m",
              "time_to_land_median_s"):
        assert out[k] == pytest.approx(ref[k], rel=1e-12), k
    assert len(list(Ledger(tmp_path / "l.sqlite").rows())) == 4
    assert main(["study", "status", str(tmp_path / "l.sqlite"), "--json"]) == 0
    (cell,) = json.loads(capsys.readouterr().out)["cells"]
    assert cell["done"] == cell["planned"] == 4 and cell["success"] == ref["success"]


@pytest.mark.pool
def test_dask_local_cluster_gives_the_pool_s_ledger(tmp_path):
    st = load(SMOKE)
    runner.run(st, tmp_path / "pool.sqlite", workers=2, progress=False)
    out = runner.run(st, tmp_path / "dask.sqlite", workers=2, progress=False, dask="local")
    assert out["ran"] == 12
    pool = {r["id"]: r["summary"] for r in Ledger(tmp_path / "pool.sqlite").rows()}
    dask = {r["id"]: r["summary"] for r in Ledger(tmp_path / "dask.sqlite").rows()}
    assert pool.keys() == dask.keys()
    # Dask's workers run their numerical libraries single-threaded (its nanny sets
    # OMP_NUM_THREADS=1 and the like), the pool's as the parent: the sums may round apart in
    # the last digits.  The outcomes and events are the same; the numbers agree to 1e-9.
    for k in pool:
        a, b = pool[k], dask[k]
        assert a["success"] == b["success"] and a["events"] == b["events"]
        for f in ("touchdown_error_m", "touchdown_speed_m_s", "touchdown_sink_m_s"):
            assert a[f] == pytest.approx(b[f], rel=1e-9, abs=1e-12), f


@pytest.mark.pool
def test_an_unreachable_dask_scheduler_leaves_no_ledger(capsys, tmp_path):
    db = tmp_path / "x.sqlite"
    code = main(["study", "run", str(SMOKE), "--db", str(db), "--dask", "tcp://127.0.0.9:9"])
    err = capsys.readouterr().err
    assert code == 2 and "cannot reach a scheduler" in err and len(err.strip().splitlines()) == 1
    assert not db.exists()


def test_a_bad_study_file_is_one_line(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(SMOKE.read_text().replace('key = "camera_latency"', 'key = "warp_factor"'))
    code = main(["study", "run", str(bad), "--db", str(tmp_path / "b.sqlite")])
    err = capsys.readouterr().err
    assert code == 2 and "sweep[0].key" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "b.sqlite").exists()


def test_random_sample_mode():
    d = _cfg(study={"name": "r", "seeds": 2, "controllers": ["lqr-k3", "mpc"],
                    "mode": "random", "samples": 5, "sample_seed": 7},
             sweep=[{"key": "gust_std", "range": {"start": 0.0, "stop": 1.0, "num": 2}},
                    {"key": "scenario", "values": ["s0_calm", "static"]}])
    st = parse(d)
    cells = st.cells()
    assert len(cells) == 2 * 5 and len(st.trials("v")) == 20
    g = [c.scenario.gust_std for c in cells[:5]]
    assert all(0.0 <= x <= 1.0 for x in g) and len(set(g)) == 5
    assert [c.scenario.gust_std for c in parse(d).cells()] == [c.scenario.gust_std
                                                                 for c in cells]  # seeded
    assert {c.scenario.name for c in cells} <= {"s0_calm", "static"}
    with pytest.raises(StudyError, match="study.samples"):
        parse(_cfg(study={"name": "r", "seeds": 1, "controllers": ["mpc"], "mode": "random"}))
    with pytest.raises(StudyError, match="only with mode"):
        parse(_cfg(study={"name": "r", "seeds": 1, "controllers": ["mpc"], "samples": 3}))


def _rows(db) -> int:
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1)
        try:
            return con.execute("SELECT COUNT(*) FROM trials").fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def _start_then_ctrl_c(cmd, db, presses=1):
    """Start ``cmd`` in its own process group, wait (bounded) until its ledger holds a trial,
    then send SIGINT to the group as a terminal's Ctrl-C does, ``presses`` times."""
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    deadline = time.monotonic() + 60
    while _rows(db) < 1 and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    for _ in range(presses):
        os.killpg(p.pid, signal.SIGINT)
        time.sleep(0.3)
    out, err = p.communicate(timeout=120)
    return p.returncode, out, err


@pytest.mark.study
@pytest.mark.pool
def test_ctrl_c_finishes_the_trials_in_flight_says_so_and_the_rest_resumes(tmp_path):
    cfg = tmp_path / "i.toml"
    cfg.write_text(SMOKE.read_text().replace("seeds = 3", "seeds = 60"))
    db = tmp_path / "i.sqlite"
    cmd = [sys.executable, "-m", "mpc_landing.cli", "study", "run", str(cfg), "--db", str(db),
           "--workers", "2", "--json"]
    code, out, err = _start_then_ctrl_c(cmd, db)
    assert "Traceback" not in err and code == 130, err
    assert [ln for ln in err.splitlines() if ln.strip()] == \
        [ln for ln in err.splitlines() if ln.startswith("stopping: finishing the ")]
    assert len(err.strip().splitlines()) == 1
    got = json.loads(out)
    assert got["interrupted"] and got["stopped"].endswith("run again to resume")
    n = _rows(db)
    assert n == got["ran"] and got["not_started"] == 240 - n > 0  # (in flight: recorded)
    assert n == len({r["id"] for r in Ledger(db).rows()})
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, timeout=300)
    assert len(list(Ledger(db).rows())) == 240


@pytest.mark.study
@pytest.mark.pool
def test_a_second_ctrl_c_abandons_the_trials_in_flight_in_one_line(tmp_path):
    cfg = tmp_path / "i.toml"  # (rendered frames: trials of seconds, the second press in flight)
    cfg.write_text(SMOKE.read_text().replace("seeds = 3", "seeds = 60\ncamera = \"render\""))
    db = tmp_path / "i.sqlite"
    cmd = [sys.executable, "-m", "mpc_landing.cli", "study", "run", str(cfg), "--db", str(db),
           "--workers", "2"]
    code, out, err = _start_then_ctrl_c(cmd, db, presses=2)
    assert "Traceback" not in err and code == 130, err
    said = [ln.strip() for ln in err.replace("\r", "\n").splitlines()]
    said = [ln for ln in said if ln and "%|" not in ln]  # (not the bar's own lines)
    assert len(said) == 2, err
    assert said[0].startswith("stopping: finishing the ")
    assert said[1].startswith("stopped: the trials in flight were abandoned")
    n = _rows(db)
    assert 0 < n < 240 and n == len({r["id"] for r in Ledger(db).rows()})


@pytest.mark.study
@pytest.mark.pool
def test_ctrl_c_in_land_seeds_prints_the_statistics_so_far(tmp_path):
    db = tmp_path / "land.sqlite"
    cmd = [sys.executable, "-m", "mpc_landing.cli", "land", "--scenario", "s0_calm", "--seeds",
           "400", "--workers", "2", "--db", str(db)]
    code, out, err = _start_then_ctrl_c(cmd, db)
    assert "Traceback" not in err and code == 130, err
    lines = out.strip().splitlines()
    flown = _rows(db)
    assert lines[0].startswith(f"stopped: {flown} of 400 landings flown") and 0 < flown < 400
    assert f"landed and verified" in lines[1] and f"/{flown} landed" in lines[1]


def test_another_program_s_database_is_refused_untouched(tmp_path):
    other = tmp_path / "app.sqlite"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE users (name TEXT)")
    con.commit()
    con.close()
    before = other.read_bytes()
    with pytest.raises(StudyError, match="another program's database"):
        runner.run(load(SMOKE), other, progress=False)
    assert other.read_bytes() == before


def test_the_example_studies_parse():
    for p in sorted(SMOKE.parent.glob("*.toml")):
        assert load(p).trials("v"), p


@pytest.mark.pool
def test_a_new_code_version_runs_new_trials_and_the_report_shows_the_last(tmp_path,
                                                                            monkeypatch):
    from mpc_landing.study.report import trials_frame

    db = tmp_path / "v.sqlite"
    st = load(SMOKE)
    monkeypatch.setattr(runner, "code_version", lambda: "old")
    runner.run(st, db, workers=2, progress=False)
    monkeypatch.setattr(runner, "code_version", lambda: "new")
    assert runner.run(st, db, workers=2, progress=False)["ran"] == 12  # other trials
    assert Ledger(db).codes() == {"old": 12, "new": 12}
    df, meta, _, _ = trials_frame(db)
    assert len(df) == 12 and meta["code_version"] == "new"


def test_a_ledger_from_before_the_code_column_is_migrated(tmp_path):
    db = tmp_path / "old.sqlite"
    con = sqlite3.connect(db)
    con.executescript("""
        CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
        CREATE TABLE trials (id TEXT PRIMARY KEY, cell INTEGER NOT NULL, controller TEXT
            NOT NULL, seed INTEGER NOT NULL, outcome TEXT NOT NULL, success INTEGER,
            summary TEXT, traceback TEXT, seconds REAL, finished REAL NOT NULL);
        INSERT INTO meta VALUES ('code_version', 'abc');
        INSERT INTO trials VALUES ('t1', 0, 'mpc', 0, 'landed', 1, '{}', NULL, 1.0, 0.0);""")
    con.commit()
    con.close()
    assert Ledger(db).codes() == {"abc": 1}


# --- one run per ledger, and no worker outlives its run (issue 30) -------------------------

def test_a_second_run_on_a_ledger_in_use_is_refused(tmp_path, capsys):
    # 30cb691: two `study run` processes on one ledger computed every trial twice
    db = tmp_path / "smoke.sqlite"
    holder = Ledger(db)
    holder.lock()  # (what a running `study run` holds)
    try:
        code = main(["study", "run", str(SMOKE), "--db", str(db), "--json"])
        err = capsys.readouterr().err
        assert code == 2 and "in use by another study run" in err and str(os.getpid()) in err
        assert len(err.strip().splitlines()) == 1
    finally:
        holder.close()
    assert Ledger(db).outcomes() == {}  # (nothing ran)


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.pool
def test_the_workers_end_with_their_parent(tmp_path):
    # 30cb691: a kill of the parent alone left the pool workers running
    import signal
    import subprocess
    import sys

    p = subprocess.Popen([sys.executable, "-m", "mpc_landing.cli", "study", "run", str(SMOKE),
                          "--db", str(tmp_path / "s.sqlite"), "--workers", "2", "--json"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 30.0
        workers: list[int] = []
        while time.monotonic() < deadline and len(workers) < 2:
            workers = [c for c in _children(p.pid) if _alive(c)]
            time.sleep(0.1)
        assert len(workers) >= 2, "the pool did not start"
        p.send_signal(signal.SIGKILL)
        p.wait(5)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.1)
        assert not any(_alive(w) for w in workers)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(5)


def test_a_locked_or_full_ledger_is_one_line_saying_it_resumes():
    import sqlite3

    from mpc_landing.study.ledger import database_error

    for text, needle in (("database is locked", "locked by another process"),
                         ("database or disk is full", "disk full")):
        msg = str(database_error("l.sqlite", sqlite3.OperationalError(text)))
        assert needle in msg and "run again" in msg and "\n" not in msg
