"""The vertical speed of a command flown through an attitude target's thrust.

Two readings of the thrust field.  **Thrust** (PX4; ArduPilot with ``GUID_OPTIONS`` bit 3):
``T = T_hover (1 + a / g) / (cos(roll) cos(pitch))``, ``a = K_VZ (vz_cmd - vz) + integral``
(``K_VZ`` = 2 1/s, integral gain 1 1/s^2, |integral| <= 2 m/s^2), ``T`` within 0.05-0.95, the
tilt's cosine floored at 0.5; ``T_hover`` the autopilot's own hover thrust (PX4
``MPC_THR_HOVER``, ArduPilot ``MOT_THST_HOVER``).  **Climb rate** (ArduPilot 4.6's default,
its ``GCS_MAVLINK_Copter::handle_message_set_attitude_target``): 0.5 holds the height, 1 climbs
at ``WPNAV_SPEED_UP``, 0 sinks at ``WPNAV_SPEED_DN``, linearly between; the autopilot's own
altitude controller flies it (:class:`ClimbRateThrust`).
"""

from __future__ import annotations

from ...units import STANDARD_GRAVITY

K_VZ, K_I, I_MAX = 2.0, 1.0, 2.0  # 1/s, 1/s^2, m/s^2
THRUST_RANGE = (0.05, 0.95)
MAX_STEP = 0.2  # s: a longer gap between setpoints integrates as this


class VerticalSpeedThrust:
    """The thrust that flies a vertical speed, with integral action on its error."""

    def __init__(self, hover: float = 0.5):
        self.hover = hover  # the hover thrust, a fraction of full
        self._integral = 0.0  # m/s^2
        self._last: float | None = None  # s, the last setpoint's time

    def thrust(self, t: float, vz_cmd: float, vz: float, cos_tilt: float) -> float:
        """The thrust (fraction) at ``t`` (s) for ``vz_cmd`` (m/s) at ``vz`` (m/s), the body
        tilted to ``cos_tilt = cos(roll) cos(pitch)``."""
        dt = 0.0 if self._last is None else min(t - self._last, MAX_STEP)
        self._last = t
        err = vz_cmd - vz
        self._integral = max(-I_MAX, min(I_MAX, self._integral + K_I * err * dt))
        accel = K_VZ * err + self._integral
        thrust = self.hover * (1.0 + accel / STANDARD_GRAVITY) / max(cos_tilt, 0.5)
        return max(THRUST_RANGE[0], min(THRUST_RANGE[1], thrust))


class ClimbRateThrust:
    """ArduPilot's climb-rate reading of the thrust field: ``0.5 + vz / (2 v_up)`` climbing,
    ``0.5 + vz / (2 v_down)`` sinking (m/s), within 0-1."""

    hover = 0.5

    def __init__(self, up: float, down: float):
        if not (up > 0 and down > 0):
            raise ValueError(f"climb and sink speeds must be > 0 m/s, got {up!r}, {down!r}")
        self.up, self.down = up, down

    def thrust(self, t: float, vz_cmd: float, vz: float, cos_tilt: float) -> float:
        x = 0.5 + vz_cmd / (2.0 * (self.up if vz_cmd > 0 else self.down))
        return max(0.0, min(1.0, x))
