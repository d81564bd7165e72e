"""The one small protocol every single-axis controller follows (DESIGN.md).

``measurement`` is a 1-D array whose *last* element is the controlled output (for the drone
axes the state ``[tilt, velocity, position]``; for a SISO test plant just ``[y]``).
``reference`` is the set-point of that output; ``step`` returns the command (a float).
Diagnostics of the last step are available beside the command as ``controller.diagnostics``
(a frozen dataclass, controller specific).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Controller(Protocol):
    def reset(self, t: float, measurement: np.ndarray, command: float = 0.0) -> None:
        """Take over at time ``t`` (s) with the plant at ``measurement`` and the last command
        ``command`` applied, so that the next command continues without a jump."""

    def step(self, t: float, measurement: np.ndarray, reference: float) -> float:
        """One sample: the command for the next sample period."""

    @property
    def diagnostics(self) -> Any:
        """Diagnostics of the last :meth:`step`."""


def clip(u: float, u_min: float, u_max: float) -> float:
    """Saturate ``u`` to ``[u_min, u_max]``."""
    return float(u_max if u > u_max else u_min if u < u_min else u)  # (builtin min/max: 8x slower)


def check_limits(u_min: float, u_max: float):
    if not u_min < u_max:
        raise ValueError(f"u_min must be < u_max, got u_min={u_min}, u_max={u_max}")
