"""Statistics of seeded studies."""

from __future__ import annotations

import math
import re
from collections import Counter

Z95 = 1.959963984540054  # two-sided 95 % normal quantile


def wilson_interval(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a success rate (95 % by default); (0, 1) for no trials."""
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must be in [0, trials], got {successes} of {trials}")
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    d = 1.0 + z * z / trials
    c = (p + z * z / (2 * trials)) / d
    h = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / d
    return max(0.0, c - h), min(1.0, c + h)


_MEASURED = re.compile(r"-?\d+\.\d+")  # a measured value in a failure reason (0.31 m, 1.2 m/s)


def failure_kind(reason: str) -> str:
    """A failure reason with its measured values (decimals) masked, so that reasons of one
    kind count together ("struck the pad's side 0.31 m below its top" and "... 0.12 m ..."
    alike); whole numbers (retries, timeouts, flap numbers) stay."""
    return _MEASURED.sub("…", reason)


def count_failures(reasons) -> dict[str, int]:
    """Failure reasons (None or "" skipped) counted by :func:`failure_kind`, commonest first."""
    return dict(Counter(failure_kind(r) for r in reasons if r).most_common())
