"""What every command shares: the one-line usage error, number parsing, output."""

from __future__ import annotations

import argparse
import json
import sys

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


def _emit(obj: dict, as_json: bool, lines: list[str]) -> None:
    if as_json:
        print(json.dumps(obj))
    else:
        print("\n".join(lines))


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message."""

    def error(self, message):
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)

