"""The vertical speed of a command flown through an attitude target's thrust.

``T = T_hover (1 + a / g) / (cos(roll) cos(pitch))``, ``a = K_VZ (vz_cmd - vz) + integral``
(``K_VZ`` = 2 1/s, integral gain 1 1/s^2, |integral| <= 2 m/s^2), ``T`` within 0.05-0.95, the
tilt's cosine floored at 0.5; ``T_hover`` the autopilot's own hover thrust (PX4
``MPC_THR_HOVER``, ArduPilot ``MOT_THST_HOVER``).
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
