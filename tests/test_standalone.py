"""The repository stands alone: no file of the package, the tests, the docs or the README
refers to a path outside it, and the package carries the thesis data it reads."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ["README.md", "Makefile", "pyproject.toml", ".ci/run"]
SCANNED_DIRS = ["mpc_landing", "tests", "docs", "firmware", "identification", "benchmarks",
                "experiments"]
SUFFIXES = {".py", ".md", ".toml", ".c", ".h", ".txt", ".cfg", ""}
# a relative path climbing out of its folder (dot-dot-slash, once or more)
RELATIVE = re.compile(r"(?:\.\./)+[\w.-]+")
# the folder beside the repository that earlier versions read (spelled apart: this file is
# scanned too)
SIBLING = re.compile(r"\b" + "sha" + r"red/(?:thesis|notes|DESIGN)")


def _files():
    for name in SCANNED:
        if (ROOT / name).is_file():
            yield ROOT / name
    for d in SCANNED_DIRS:
        for p in sorted((ROOT / d).rglob("*")):
            if p.is_file() and p.suffix in SUFFIXES and "__pycache__" not in p.parts:
                yield p


def _outside(path: Path, ref: str) -> bool:
    """``ref`` read relative to the file's folder or to the repository root leaves it."""
    for base in (path.parent, ROOT):
        target = (base / ref).resolve()
        if ROOT in target.parents or target == ROOT:
            return False
    return True


def test_no_reference_leaves_the_repository():
    bad = []
    for p in _files():
        try:
            text = p.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            where = f"{p.relative_to(ROOT)}:{n}"
            if SIBLING.search(line):
                bad.append(f"{where}: {line.strip()}")
            bad += [f"{where}: {m}" for m in RELATIVE.findall(line) if _outside(p, m)]
    assert not bad, "references outside the repository:\n" + "\n".join(bad)


def test_the_scan_catches_an_outside_reference(tmp_path):
    # the checker itself: a climbing path and the sibling folder are both caught
    f = ROOT / "tests" / "x.md"
    assert _outside(f, 2 * ("." + "./") + "elsewhere/file.csv")
    assert not _outside(f, "../docs/README.md")
    assert SIBLING.search("see " + "sha" + "red/notes/x.md")


def test_package_carries_the_thesis_tables():
    from mpc_landing import DATA
    from mpc_landing.heliport.study import read_tables_5_6
    from mpc_landing.thesis.reproduce import TABLES_5_6

    assert TABLES_5_6.parent == DATA and ROOT / "mpc_landing" in TABLES_5_6.parents
    tables = read_tables_5_6(TABLES_5_6)
    assert sorted(tables) == list(range(1, 33))  # the 32 placements of Tables 5-6


def test_pyproject_declares_the_data():
    import tomllib

    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "data/*.csv" in meta["tool"]["setuptools"]["package-data"]["mpc_landing"]


@pytest.mark.parametrize("body, message", [
    ("placement,when\n1,before\n", "needs the columns"),
    ("placement,when,foot1_x_mm,foot1_y_mm,foot2_x_mm,foot2_y_mm\nx,before,0,0,0,0\n",
     "line 2"),
    ("placement,when,foot1_x_mm,foot1_y_mm,foot2_x_mm,foot2_y_mm\n1,during,0,0,0,0\n",
     "before or after"),
    ("placement,when,foot1_x_mm,foot1_y_mm,foot2_x_mm,foot2_y_mm\n1,before,0,0,0,0\n",
     "one 'before' and one 'after'"),
    ("placement,when,foot1_x_mm,foot1_y_mm,foot2_x_mm,foot2_y_mm\n1,before,0,nan,0,0\n",
     "finite"),
])
def test_bad_tables_are_named(tmp_path, body, message):
    from mpc_landing.heliport.study import TablesError, read_tables_5_6

    f = tmp_path / "t.csv"
    f.write_text(body)
    with pytest.raises(TablesError, match=message):
        read_tables_5_6(f)


def test_default_outputs_are_git_ignored(tmp_path):
    """What the commands write by default (reproduce's report/, a study's ledger beside its
    config, out/ of the benchmarks, the README's landing.png, a trial's trials/) is ignored, so
    no default run dirties the tree or writes over a tracked file."""
    import shutil
    import subprocess

    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    paths = ["report/REPORT.md", "experiments/studies/thesis_controllers.sqlite",
             "experiments/studies/thesis_controllers.sqlite-wal",
             "experiments/studies/thesis_controllers.sqlite.lock", "experiments/x.sqlite",
             "out/edges/edges.png", "out/study/index.html", "landing.png", "trials/log.jsonl",
             "test-output/study_report.png"]
    p = subprocess.run(["git", "check-ignore", "--no-index", *paths], cwd=ROOT,
                       capture_output=True, text=True)
    assert sorted(p.stdout.split()) == sorted(paths)
    tracked = subprocess.run(["git", "ls-files", "-ci", "--exclude-standard"], cwd=ROOT,
                             capture_output=True, text=True).stdout.split()
    assert tracked == []  # (no tracked file matches an ignore rule)
