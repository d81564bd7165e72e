"""Camera model, rendering, pad detection and the calibrated fix model.

A camera, for the landing loop, is anything with ``fixes(t) -> tuple[PadFix, ...]``: the pad
fixes whose frames arrived by ``t`` (each stamped with the time its frame was taken).
"""

from __future__ import annotations

from typing import Protocol


class Camera(Protocol):
    def fixes(self, t: float) -> tuple:
        """The :class:`~mpc_landing.vision.detect.PadFix` es that arrived by ``t`` (s)."""
