"""Single-axis controllers in the landing loop, and the MPC on a single axis.

:class:`AxisPair` flies a thesis controller on x (pitch) and on y (roll) in the drone's
yaw-aligned frame, with P loops on height and yaw: a :class:`~.base.LandingController`.  Each
axis sees the error state ``[tilt, velocity, position]`` relative to the pad: the position
relative to the pad and the velocity relative to the pad's estimated velocity (the thesis's
camera gives relative positions; without the relative velocity a state feedback lags a pad at
0.5 m/s by ~1.7 m, out of the camera's view).

REP-103 signs: positive pitch accelerates towards +x, positive roll towards -y.  The thesis's
single-axis laws are written for the x axis; :class:`MirroredAxis` flies one on y by negating
the velocity, the position and the reference (not the tilt, not the command).

:class:`AxisMPC` is :class:`~.mpc.LandingMPC` on the x axis only: the MPC in the thesis's
single-axis comparison (:mod:`mpc_landing.thesis.compare`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..units import wrap_angle, world_to_body
from ..messages import Command
from .base import Controller, LandingReference, LandingState, clip_abs
from .mpc import LandingMPC, MPCSettings


@dataclass(frozen=True)
class AxisPairSettings:
    """Limits and the gains of the height and yaw loops."""

    tilt_max: float = math.radians(12.0)  # rad, |pitch|, |roll| command limit, (0, 0.52]
    height_gain: float = 1.2  # 1/s, vertical speed per m of height error, > 0
    vz_max: float = 0.7  # m/s, |vertical speed| command limit, > 0
    yaw_gain: float = 2.0  # 1/s, yaw rate per rad of yaw error, > 0
    yaw_rate_max: float = 1.7  # rad/s, |yaw rate| command limit, > 0

    def __post_init__(self):
        if not 0 < self.tilt_max <= 0.52:
            raise ValueError(f"tilt_max must be in (0, 0.52] rad, got {self.tilt_max}")
        for name, unit in (("height_gain", "1/s"), ("vz_max", "m/s"), ("yaw_gain", "1/s"),
                           ("yaw_rate_max", "rad/s")):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{name} must be > 0 {unit} and finite, got {v}")


class MirroredAxis:
    """An x-axis law flown on the y axis: ``u = f([tilt, -v, -p], -r)``."""

    def __init__(self, inner: Controller):
        self.inner = inner

    @staticmethod
    def _mirror(m):
        return (m[0], -m[1], -m[2])

    def reset(self, t, measurement, command: float = 0.0):
        self.inner.reset(t, self._mirror(measurement), command)

    def step(self, t, measurement, reference):
        return self.inner.step(t, self._mirror(measurement), -reference)

    @property
    def diagnostics(self):
        return self.inner.diagnostics


class AxisPair:
    """Two single-axis controllers (x: pitch, y: roll) and P loops on height and yaw."""

    def __init__(self, x: Controller, y: Controller,
                 settings: AxisPairSettings = AxisPairSettings()):
        self.cx, self.cy, self.settings = x, y, settings
        self.reset(0.0, LandingState())

    def reset(self, t: float, state: LandingState, command: Command = Command()) -> None:
        ex, ey = self._errors(state)
        self.cx.reset(t, ex, command.pitch)
        self.cy.reset(t, ey, command.roll)

    @property
    def diagnostics(self):
        return (self.cx.diagnostics, self.cy.diagnostics)

    @staticmethod
    def _errors(st: LandingState):
        """The x and y error states in the yaw-aligned frame."""
        ex, ey = world_to_body(st.yaw, *st.rel_position)
        vpx, vpy = world_to_body(st.yaw, *st.pad_velocity)
        return ((st.tilt[0], st.velocity_body[0] - vpx, ex),
                (st.tilt[1], st.velocity_body[1] - vpy, ey))

    def step(self, t: float, st: LandingState, ref: LandingReference) -> Command:
        s = self.settings
        ex, ey = self._errors(st)
        pitch = clip_abs(self.cx.step(t, ex, 0.0), s.tilt_max)
        roll = clip_abs(self.cy.step(t, ey, 0.0), s.tilt_max)
        vz = clip_abs(s.height_gain * (ref.height - st.height), s.vz_max)
        r = clip_abs(s.yaw_gain * wrap_angle(ref.yaw_offset - st.yaw_offset), s.yaw_rate_max)
        return Command(pitch, roll, vz, r)


class AxisMPC:
    """:class:`LandingMPC` flying the x axis only, holding its height and yaw.

    It sees what the other controllers see -- the drone's state and the reference -- and
    estimates the reference's velocity itself (first-order filtered differences; a jump faster
    than ``v_gate`` (m/s) is a set-point step, not motion, and is not differentiated).
    """

    HOVER_HEIGHT = 1.5  # m, the height it holds

    def __init__(self, settings: MPCSettings, v_gate: float = 3.0, tau: float = 0.3):
        self.mpc = LandingMPC(settings)
        self.v_gate, self.alpha = v_gate, math.exp(-settings.Ts / tau)
        self.reset(0.0, (0.0, 0.0, 0.0))

    def reset(self, t, measurement, command: float = 0.0):
        self.mpc.reset(t, LandingState(height=self.HOVER_HEIGHT), Command(pitch=command))
        self.r_prev, self.v_ref = None, 0.0

    @property
    def diagnostics(self):
        return self.mpc.diagnostics

    def step(self, t, measurement, reference):
        Ts = self.mpc.settings.Ts
        if self.r_prev is not None:
            rate = (reference - self.r_prev) / Ts
            if abs(rate) <= self.v_gate:
                self.v_ref = self.alpha * self.v_ref + (1 - self.alpha) * rate
        self.r_prev = reference
        pitch, vel, pos = (float(v) for v in measurement)
        h = self.HOVER_HEIGHT
        state = LandingState(tilt=(pitch, 0.0), velocity_body=(vel, 0.0),
                             rel_position=(pos - reference, 0.0), height=h,
                             pad_velocity=(self.v_ref, 0.0))
        cmd = self.mpc.step(t, state, LandingReference(height=h, fov=False, cone=False))
        return cmd.pitch
