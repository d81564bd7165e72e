"""Reading a TOML file with one clear error (the caller's exception class) for a file that
cannot be read, is not UTF-8 text, is not valid TOML, or nests deeper than :data:`MAX_DEPTH`."""

from __future__ import annotations

import tomllib
from pathlib import Path

MAX_DEPTH = 16  # tables and arrays within each other (a study or a scenario needs 4)


def depth(value, limit: int = MAX_DEPTH + 1) -> int:
    """How deep tables and arrays nest in ``value`` (a scalar: 0), counted up to ``limit``."""
    if limit <= 0 or not isinstance(value, (dict, list)):
        return 0
    items = value.values() if isinstance(value, dict) else value
    return 1 + max((depth(v, limit - 1) for v in items), default=0)


def read_toml(path: Path, error: type[Exception]) -> dict:
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: cannot read as UTF-8 text: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise error(f"{path}: nests tables or arrays deeper than {MAX_DEPTH}") from None
    if depth(data) > MAX_DEPTH:
        raise error(f"{path}: nests tables or arrays deeper than {MAX_DEPTH}")
    return data
