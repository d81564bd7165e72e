"""What every command shares: the one-line usage error, number parsing, output."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np


class UsageError(Exception):
    """A problem with the user's input: reported in one line, exit code 2."""


def _floats(text: str, name: str, count: int | None = None) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"{name}: expected comma-separated numbers, got {text!r}") from None
    if count is not None and len(values) != count:
        raise UsageError(f"{name}: expected {count} comma-separated numbers, got "
                         f"{len(values)} ({text!r})")
    if not all(np.isfinite(values)):
        raise UsageError(f"{name}: values must be finite, got {text!r}")
    return values


# --- option types: checked while parsing, before any work (argparse names the option) -------

def count(minimum: int = 1, maximum: int = 10**7):
    """An integer option in ``[minimum, maximum]``."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not minimum <= v <= maximum:
            raise argparse.ArgumentTypeError(f"must be {minimum} .. {maximum}, got {v}")
        return v
    return parse


seed = count(0, 2**63 - 1)


def number(low: float, high: float, unit: str = "", low_open: bool = True):
    """A finite float option in ``(low, high]`` (``[low, high]`` with ``low_open=False``)."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        ok = math.isfinite(v) and (v > low if low_open else v >= low) and v <= high
        if not ok:
            bracket = "(" if low_open else "["
            raise argparse.ArgumentTypeError(
                f"must be finite and in {bracket}{low:g}, {high:g}]{' ' + unit if unit else ''}"
                f", got {text}")
        return v
    return parse


def scenario(text: str):
    """A scenario option: ``experiments/NAME.toml`` or a TOML file, loaded and validated."""
    from ..world.scenario import Scenario, ScenarioError

    try:
        return Scenario.load(text)
    except ScenarioError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def controller(text: str) -> str:
    """A registered landing controller's name."""
    from ..control.registry import CONTROLLERS

    if text not in CONTROLLERS:
        raise argparse.ArgumentTypeError(f"unknown controller {text!r} (one of "
                                         f"{', '.join(CONTROLLERS)})")
    return text


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def image_out(text: str) -> Path:
    """An image file to write: a known extension, not a folder, in a folder that exists."""
    p = Path(text)
    if p.suffix.lower() not in IMAGE_SUFFIXES:
        raise argparse.ArgumentTypeError(f"{text!r} needs an image extension "
                                         f"({', '.join(IMAGE_SUFFIXES)})")
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, not a file")
    if not p.parent.is_dir():
        raise argparse.ArgumentTypeError(f"folder {str(p.parent)!r} does not exist")
    return p


def folder_out(text: str) -> Path:
    """A folder to write into: it exists as a folder or can be made (not a file)."""
    p = Path(text)
    if p.exists() and not p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a file, not a folder")
    return p


def readable_file(text: str) -> Path:
    p = Path(text)
    if not p.is_file():
        raise argparse.ArgumentTypeError(f"{text!r} is not a file" if p.exists() else
                                         f"{text!r} does not exist")
    try:
        with p.open("rb") as f:
            f.read(1)
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"cannot read {text!r}: {exc.strerror}") from None
    return p


class Stages:
    """A long command's progress: one line per stage on stderr, numbered and timed, only on a
    terminal and not in ``--json`` mode (a pipe or a log gets the result alone)."""

    def __init__(self, enabled: bool = True, total: int | None = None, stream=None):
        self._out = stream or sys.stderr
        self.on = enabled and self._out.isatty()
        self.total = total
        self._i = 0
        self._t0 = time.monotonic()

    def __call__(self, text: str) -> None:
        if not self.on:
            return
        self._i += 1
        n = f"[{self._i}/{self.total}] " if self.total else ""
        print(f"{n}{text} ({time.monotonic() - self._t0:.0f} s)", file=self._out, flush=True)

    def bar(self, iterable, total: int, desc: str):
        """``iterable`` with a tqdm bar (ETA) when on."""
        if not self.on:
            return iterable
        from tqdm import tqdm

        return tqdm(iterable, total=total, desc=desc, file=self._out, dynamic_ncols=True)


def _emit(obj: dict, as_json: bool, lines: list[str]) -> None:
    if as_json:
        print(json.dumps(obj))
    else:
        print("\n".join(lines))


class DefaultsFormatter(argparse.HelpFormatter):
    """Help with each option's default appended (unless it says its own, or has none)."""

    def _get_help_string(self, action):
        text = action.help or ""
        d = action.default
        if ("default" in text or d is None or d is argparse.SUPPRESS or isinstance(d, bool)
                or not action.option_strings):
            return text
        return f"{text} (default: {d})"


JSON_HELP = "print one JSON object instead of text (and no progress bar)"


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error message, defaults shown in the help, and ``--json``
    explained once."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", DefaultsFormatter)
        super().__init__(*args, **kwargs)

    def add_argument(self, *args, **kwargs):
        if args == ("--json",) and "help" not in kwargs:
            kwargs["help"] = JSON_HELP
        return super().add_argument(*args, **kwargs)

    def error(self, message):
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)

