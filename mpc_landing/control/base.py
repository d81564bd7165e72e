"""The controller protocols (``docs/conventions.md``).

:class:`LandingController` is what the lander flies: ``reset``, ``step(t, state, reference) ->
Command`` and ``diagnostics``; every registered controller (:mod:`.registry`) follows it.
:class:`Controller` is the single-axis protocol of the thesis's controllers:

``measurement`` is a 1-D array whose *last* element is the controlled output (for the drone
axes the state ``[tilt, velocity, position]``; for a SISO test plant just ``[y]``).
``reference`` is the set-point of that output; ``step`` returns the command (a float).
Diagnostics of the last step are available beside the command as ``controller.diagnostics``
(a frozen dataclass, controller specific).
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from ..messages import Command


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


class LandingState(NamedTuple):
    """What the controller knows (estimated), world frame REP-103, SI."""

    tilt: tuple[float, float] = (0.0, 0.0)  # rad, (pitch, roll)
    velocity_body: tuple[float, float] = (0.0, 0.0)  # m/s, body x, y
    rel_position: tuple[float, float] = (0.0, 0.0)  # m, drone - pad, world x, y
    yaw: float = 0.0  # rad, drone yaw (world)
    vz: float = 0.0  # m/s
    height: float = 1.0  # m, above the pad
    yaw_rate: float = 0.0  # rad/s
    pad_velocity: tuple[float, float] = (0.0, 0.0)  # m/s, world
    pad_yaw_rate: float = 0.0  # rad/s
    yaw_offset: float = 0.0  # rad, drone yaw - pad yaw (modulo the hull's 90 deg symmetry)
    wind: tuple[float, float] = (0.0, 0.0)  # m/s, world: the air velocity the drag pulls the
    # drone towards (estimated)
    gain: float = 1.0  # the tilt -> velocity coupling against the design model's (estimated)


class LandingReference(NamedTuple):
    """What the sequencer asks for."""

    height: float = 1.0  # m, above the pad
    yaw_offset: float = 0.0  # rad, target drone yaw - pad yaw
    fov: bool = True  # impose the field-of-view rows
    cone: bool = True  # impose the descent-cone rows
    cone_radius: float | None = None  # m, the cone's radius at the pad (None: the controller's)


@runtime_checkable
class LandingController(Protocol):
    def reset(self, t: float, state: LandingState, command: Command = Command()) -> None:
        """Take over at ``t`` (s) in ``state`` with ``command`` applied, without a jump."""

    def step(self, t: float, state: LandingState, reference: LandingReference) -> Command:
        """One control period: the command for the next."""

    @property
    def diagnostics(self) -> Any:
        """Diagnostics of the last :meth:`step`."""


def clip(u: float, u_min: float, u_max: float) -> float:
    """Saturate ``u`` to ``[u_min, u_max]``."""
    return float(u_max if u > u_max else u_min if u < u_min else u)  # (builtin min/max: 8x slower)


def clip_abs(u: float, lim: float) -> float:
    """Saturate ``u`` to ``[-lim, lim]``."""
    return lim if u > lim else -lim if u < -lim else u


def check_limits(u_min: float, u_max: float):
    if not u_min < u_max:
        raise ValueError(f"u_min must be < u_max, got u_min={u_min}, u_max={u_max}")
