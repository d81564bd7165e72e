import json

import pytest

from mpc_landing.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_tune_lqr_json(capsys):
    code, out, _ = run(capsys, "tune", "lqr", "--q", "100,100,100", "--r", "1", "--json")
    assert code == 0
    d = json.loads(out)
    assert (round(d["K1"], 1), round(d["K2"], 1), round(d["K3"])) == (8.7, 22.1, 8)
    assert len(d["poles"]) == 3


@pytest.mark.parametrize("model, expect", [("drone", (2.31, 6.08, 1.529)),
                                           ("drone-2nd", (256.2, 0.5, 0.1336))])
def test_tune_takahashi_json(capsys, model, expect):
    code, out, _ = run(capsys, "tune", "takahashi", "--model", model, "--json")
    assert code == 0
    d = json.loads(out)
    for key, val in zip(("K_P", "T_I", "T_D"), expect):
        assert d[key] == pytest.approx(val, rel=2e-3)
    assert {"K_PK", "T_K"} <= d.keys()


@pytest.mark.parametrize("argv, needle", [
    (("tune", "lqr", "--q", "1,2"), "--q: expected 3"),
    (("tune", "lqr", "--r", "-1"), "--r: must be in"),
    (("tune", "lqr", "--q", "a,b,c"), "--q: expected comma-separated numbers"),
    (("tune", "takahashi", "--model", "nope"), "invalid choice"),
    (("reproduce", "--out", "/proc/forbidden/x"), "--out: cannot write"),
    (("rehearse", "--camera", "render"), "--camera: only with --vehicle ardupilot-sitl"),
    (("rehearse", "--vehicle", "ardupilot-sitl", "--sitl", "/bin/true", "--camera",
      "render"), "at most 2"),
    (("rehearse", "--vehicle", "px4-sitl", "--sitl", "/bin/true", "--scenario",
      "sitl_deck"), "a moving pad needs ardupilot-sitl"),
])
def test_bad_input_one_line_exit_2(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert needle in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


@pytest.mark.study
def test_reproduce_writes_report(capsys, tmp_path):
    code, out, _ = run(capsys, "reproduce", "--out", str(tmp_path), "--json")
    assert code == 0
    summary = json.loads(out)
    entries = json.loads((tmp_path / "reproduction.json").read_text())
    assert {"name", "thesis", "ours", "unit", "match", "note"} <= entries[0].keys()
    report = (tmp_path / "REPORT.md").read_text()
    assert "| quantity | thesis | ours |" in report
    assert (tmp_path / "fig18_19_lq.png").stat().st_size > 10_000
    # The only printed number we do not match is Table 3's foot-1 x mean (a lost sign).
    assert summary["differ"] == ["Table 3 foot 1 x mean"]


def test_vision_render_and_detect(capsys, tmp_path):
    img = tmp_path / "img.png"
    code, out, _ = run(capsys, "vision", "render", "--pose", "0.1,0,1.5,0.3", "--out", str(img),
                       "--json")
    assert code == 0
    centre = json.loads(out)["center_px"]
    code, out, _ = run(capsys, "vision", "detect", str(img), "--json")
    d = json.loads(out)
    assert code == 0 and d["found"]
    assert abs(d["center_px"][0] - centre[0]) < 2 and abs(d["center_px"][1] - centre[1]) < 2
    assert d["yaw_rad"] == pytest.approx(-0.3, abs=0.02)
    assert {"markers"} <= d.keys()


@pytest.mark.parametrize("argv, needle", [
    (("vision", "detect", "/nonexistent.png"), "does not exist"),
    (("vision", "render", "--pose", "0,0,0,0", "--out", "/tmp/x.png"), "outside the camera"),
    (("vision", "render", "--pose", "0,0,1", "--out", "/tmp/x.png"), "expected 4"),
])
def test_vision_bad_input(capsys, argv, needle):
    code, _, err = run(capsys, *argv)
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1


def test_vision_detect_rejects_text_and_wrong_size(capsys, tmp_path):
    import cv2
    import numpy as np

    txt = tmp_path / "a.png"
    txt.write_text("not an image")
    code, _, err = run(capsys, "vision", "detect", str(txt))
    assert code == 2 and "not a readable image" in err
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((10, 10, 3), np.uint8))
    code, _, err = run(capsys, "vision", "detect", str(small))
    assert code == 2 and "does not match" in err


def test_version_is_the_installed_distributions(capsys):
    """--version prints the version the package was installed as (pyproject.toml), not a
    second copy of it."""
    from importlib.metadata import version

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"mpc-landing {version('mpc_landing')}"


def test_every_option_has_help_and_its_default_is_shown():
    import argparse

    from mpc_landing.cli import build_parser

    missing, shown = [], 0
    def walk(p, path):
        nonlocal shown
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for name, sp in a.choices.items():
                    walk(sp, path + [name])
            elif not isinstance(a, (argparse._HelpAction, argparse._VersionAction)):
                if not a.help:
                    missing.append(f"{' '.join(path)} {a.option_strings or a.dest}")
        text = p.format_help()
        shown += text.count("(default: ")
    parser = build_parser()
    walk(parser, ["mpc-landing"])
    assert missing == []
    assert shown > 40
    top = parser.format_help()
    assert "Land a small quadcopter" in top and "start here:" in top
    assert "argument parsing only" not in top  # (the module's developer note)
