"""The study report: its summary's verdicts against scipy's tests, per-comparison pairs, the
incomplete-study warning, self-contained HTML, and a headless browser's view of it."""

import re
import shutil
import sqlite3
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.stats import binomtest

from mpc_landing.study import runner
from mpc_landing.study.config import load
from mpc_landing.study.report import mcnemar_exact, summarise, summary_lines, write

SMOKE = Path(__file__).resolve().parents[1] / "experiments" / "studies" / "smoke.toml"
OUTPUT = Path(__file__).resolve().parents[1] / "test-output"  # (git-ignored)


def _frame(rows):
    return pd.DataFrame([{"cell": cell, "controller": c, "seed": s, "scenario": sc,
                          "success": ok, "touchdown_error_m": e,
                          "failure": None if ok else why}
                         for cell, c, s, sc, ok, e, why in rows])


def test_the_summary_names_the_best_and_what_cannot_be_told_from_it():
    """Three controllers on 30 paired seeds in two scenarios, built so that each verdict is
    known: in 'calm' b lands 9 mm farther than a on every seed (the bootstrap interval
    excludes 0), c 2 mm closer or farther by turns (its median 0.1 mm above a's); in 'wind' only a lands 30/30, b 10/30."""
    rng = np.random.default_rng(5)
    rows = []
    for s in range(30):
        e = 0.010
        rows += [(0, "a", s, "calm", True, e, None), (1, "b", s, "calm", True, e + 0.009, None),
                 (2, "c", s, "calm", True, e + (0.0021 if s % 2 else -0.0019), None),
                 (3, "a", s, "wind", True, 0.05, None),
                 (4, "b", s, "wind", s < 10, 0.06, "timeout in acquire after 30 s"),
                 (5, "c", s, "wind", s < 27, 0.05 + rng.normal(0, 0.002),
                  "target lost; 3 retries used")]
    summ = summarise(_frame(rows), ["scenario"], np.random.default_rng(0))
    calm, wind = summ
    assert calm["comparison"] == "calm" and wind["comparison"] == "wind"
    assert calm["best"]["controller"] == "a" and wind["best"]["controller"] == "a"
    verdict = {(s["comparison"], o["controller"]): o["verdict"] for s in summ
               for o in s["others"]}
    assert verdict == {("calm", "b"): "lands farther", ("calm", "c"): "not distinguishable",
                       ("wind", "b"): "lands less often",
                       ("wind", "c"): "not distinguishable"}  # (3 discordant: p = 0.25)
    wb = next(o for o in wind["others"] if o["controller"] == "b")
    assert wb["pair"]["mcnemar_p"] == pytest.approx(binomtest(0, 20, 0.5).pvalue, rel=1e-12)
    wc = next(o for o in wind["others"] if o["controller"] == "c")
    assert wc["pair"]["mcnemar_p"] == pytest.approx(binomtest(0, 3, 0.5).pvalue, rel=1e-12)
    cb = next(o for o in calm["others"] if o["controller"] == "b")
    assert cb["pair"]["error_median_diff_m"] == pytest.approx(-0.009, abs=1e-12)
    assert len(calm["pairs"]) == 3 and all(p["pairs"] == 30 for p in calm["pairs"])
    text = "\n".join(t for _, t in summary_lines(summ))
    assert "calm: best a, 30/30" in text and "b +9.0 mm" in text
    assert "b 10/30" in text and "20 × \u201ctimeout in acquire after 30 s\u201d" in text


def test_mcnemar_matches_scipy():
    for b, c in ((0, 0), (3, 0), (7, 2), (10, 11)):
        ref = 1.0 if b + c == 0 else binomtest(b, b + c, 0.5).pvalue
        assert mcnemar_exact(b, c) == pytest.approx(ref, rel=1e-12)


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.pool
def test_the_report_of_a_half_finished_study_warns_and_reads_in_a_browser(tmp_path):
    db = tmp_path / "r.sqlite"
    runner.run(load(SMOKE), db, workers=2, progress=False)
    con = sqlite3.connect(db)  # (as if the run had been stopped after 9 of its 12 trials)
    con.execute("DELETE FROM trials WHERE rowid IN (SELECT rowid FROM trials LIMIT 3)")
    con.commit()
    con.close()
    rep = tmp_path / "rep"
    out = write(db, rep)
    for name in ("index.html", "report.md", "trials.parquet", "touchdown_points.png",
                 "touchdown_error.png", "success_by_camera_latency.png"):
        assert (rep / name).stat().st_size > 500, name
    assert out["warning"].startswith("Incomplete: 9 of 12 planned trials")
    assert not out["meta"]["complete"]
    assert len(pd.read_parquet(rep / "trials.parquet")) == 9
    assert [s["comparison"] for s in out["summary"]] == ["camera_latency = 0.05",
                                                         "camera_latency = 0.2"]
    assert all(p["pairs"] <= 3 for p in out["pairs"])  # (per latency, not pooled)
    page = (rep / "index.html").read_text()
    md = (rep / "report.md").read_text()
    for text in (page, md):
        assert "Incomplete: 9 of 12" in text and "Summary" in text
        assert "negative means A lands closer" in text
        assert "{'" not in text and '{"seconds"' not in text  # (no raw dict)
    # self-contained: every source and link is inline data or an anchor
    refs = re.findall(r"""(?:src|href)\s*=\s*["']([^"']*)""", page)
    assert refs and all(r.startswith(("data:", "#")) for r in refs), refs
    assert page.count("<ul") == page.count("</ul>") and page.count("<li") == \
        page.count("</li>")
    chromium = _chromium()
    if chromium is None:
        pytest.skip("no chromium (make test installs Debian's chromium)")
    OUTPUT.mkdir(exist_ok=True)
    shot = OUTPUT / "study_report.png"
    shot.unlink(missing_ok=True)
    subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                    "--no-first-run", "--disable-background-networking",
                    "--disable-component-update", "--disable-sync", "--hide-scrollbars",
                    f"--user-data-dir={tmp_path / 'chromium'}", "--window-size=1280,2400",
                    f"--screenshot={shot}", (rep / "index.html").as_uri()],
                   check=True, capture_output=True, timeout=60)
    import matplotlib.image

    img = matplotlib.image.imread(shot)[..., :3]
    assert img.shape[:2] == (2400, 1280)
    ink = (img.mean(axis=2) < 0.5).mean()  # text, tables and figures drawn, not a blank page
    colour = (np.ptp(img, axis=2) > 0.3).mean()  # the figures' colours (the images loaded)
    assert ink > 0.01 and colour > 0.002, (ink, colour)
