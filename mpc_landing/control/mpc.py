"""Receding-horizon landing controller: a condensed QP over the four AR.Drone axes (CasADi).

Prediction model (plant step ``Ts``, horizon ``N = horizon / Ts`` steps), in the level frame
aligned with the drone's current yaw (re-linearised at every call):

* x and y: the identified tilt -> velocity models (:mod:`mpc_landing.model`), state
  ``[tilt, v, e]`` with ``e`` the drone's position relative to the pad,
  ``e(k+1) = e(k) + Ts (v(k) - v_pad(k))``;
* vertical: ``[vz, h]``, first-order vertical speed, ``h`` the height above the pad;
* yaw: ``[r, psi]``, first-order yaw rate, ``psi`` the yaw offset drone - pad,
  ``psi(k+1) = psi(k) + Ts (r(k) - r_pad)``.

The pad moves at constant speed along a constant turn (``v_pad`` rotates at ``r_pad``); a
standing or straight-driving pad is the special case.  A known command delay of ``d`` steps is
compensated by predicting the state over the commands already sent.

Cost: ``sum_k (x_k - x_ref,k)' Q (x_k - x_ref,k) + u_k' R u_k`` with the terminal weight
from the discrete Riccati equation (so that with no constraint active and no move blocking the
first move *is* the LQ gain's), where the velocity reference is the pad's velocity.  Inputs are
move-blocked (first block one step, growing after), which leaves a few decision variables per
axis and a constant Hessian and constraint matrix: only the gradient and the bounds depend on
the parameters, and the whole problem -- parameters to first move -- is one CasADi
``Function`` around a ``conic`` solver (daqp by default, given the QP in its least-distance
form, :mod:`.mpc_qp`), called through ``Function.buffer``.

Constraints:

* commanded tilt, vertical speed and yaw rate within their limits (bounds on the blocks; the
  tilt's in the model's tilt, ``k tilt_max`` for a plant of known gain ``k``).  The
  predicted tilt and vertical speed then stay within the limits too: each follows its command
  through a unit-gain first-order lag, ``x(k+1) = a x(k) + (1 - a) u(k)``, a convex
  combination, so ``|u| <= L`` and ``|x(0)| <= L`` give ``|x(k)| <= L`` for all k;
* field of view: ``|e_x|, |e_y| <= tan(fov/2) h - margin`` (the pad stays in the bottom camera's
  image) and the descent cone ``|e_x|, |e_y| <= r0 + slope h`` (the drone comes down only as
  fast as the horizontal error shrinks; ``r0`` the reference's, else the settings'), at a few
  points of the horizon, each family softened by one slack variable (an L-infinity exact
  penalty) so that the QP is always feasible.

If the solver fails, the command comes from the LQ gains of the same weights (saturated), and
the diagnostics say so.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..model import THESIS_P, THESIS_TS
from ..messages import Command
from ..units import world_to_body, wrap_angle
from .base import LandingReference, LandingState, clip_abs
from .mpc_qp import NU, NX, _problem, steady_tilt_per_speed
from .mpc_settings import MPCSettings, default_blocks

@dataclass(frozen=True)
class MPCDiagnostics:
    ok: bool  # the QP solution passed the checks
    fallback: bool  # the command came from the LQ fallback
    solve_time: float  # s, wall time of the QP call
    slack_fov: float  # m, violation of the field-of-view rows
    slack_cone: float  # m, violation of the cone rows
    u_blocks: np.ndarray = field(repr=False)  # (n_blocks, 4) planned moves


class LandingMPC:
    """The landing MPC behind the controller protocol: ``step(t, state, reference)``."""

    def __init__(self, settings: MPCSettings = MPCSettings()):
        self.settings = s = settings
        p = _problem(s)
        self.F, self.G, self.E, self.K_lq = p.F, p.G, p.E, p.K_lq
        self.n_blocks, self.function = p.n_blocks, p.function
        self._pts, self._m, self._n, self._A, self._S = p._pts, p._m, p._n, p._A, p._S
        n, d = p._n, s.delay_steps
        self._buf, self._trigger = self.function.buffer()
        self._in = [np.zeros(NX), np.zeros(max(d, 1) * NU), np.zeros(2), np.zeros(1),
                    np.zeros(1), np.zeros(1), np.zeros(2), np.zeros(2), np.zeros(1),
                    np.ones(1), np.zeros(n)]
        self._out = [np.zeros(n), np.zeros(2), np.zeros(NX)]
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._out):
            self._buf.set_res(i, memoryview(a))
        self._lim = (s.tilt_max, s.tilt_max, s.vz_max, s.yaw_rate_max)
        self.reset(0.0, LandingState())

    def steady_tilt_per_speed(self) -> tuple[float, float]:
        """Tilt (rad) per m/s of steady body speed on the x and y axes of the design model."""
        return steady_tilt_per_speed(self.F, self.G)

    # ----------------------------------------------------------------------------------
    def reset(self, t: float, state: LandingState, command: Command = Command()) -> None:
        """Forget the plan; the commands in flight are taken to equal ``command``."""
        if self.settings.delay_steps:
            c = np.array(command, dtype=float)
            c[:2] *= state.gain  # (in the model's tilt)
            self._in[1][:] = np.tile(c, self.settings.delay_steps)
        self._in[10][:] = 0.0
        self._last = (True, 0.0, np.zeros(self._n))  # ok, solve time, solution (or fallback)

    @property
    def pending(self) -> np.ndarray:
        """The commands sent but not yet applied, ``(delay_steps, 4)``, oldest first."""
        return self._in[1][:self.settings.delay_steps * NU].reshape(-1, NU).copy()

    @property
    def diagnostics(self) -> MPCDiagnostics:
        ok, dt, z = self._last
        return MPCDiagnostics(ok, not ok, dt, float(z[-2]), float(z[-1]),
                              z[:self.n_blocks * NU].reshape(self.n_blocks, NU).copy())

    def frame_state(self, state: LandingState) -> np.ndarray:
        """The stacked state in the yaw-aligned level frame."""
        x = np.empty(NX)
        self._frame_state_into(x, state)
        return x

    @staticmethod
    def _frame_state_into(x: np.ndarray, state: LandingState) -> None:
        ex, ey = world_to_body(state.yaw, *state.rel_position)
        k = state.gain  # (the model's tilt is the airframe's scaled by its gain: exact)
        x[0], x[1], x[2] = k * state.tilt[0], state.velocity_body[0], ex
        x[3], x[4], x[5] = k * state.tilt[1], state.velocity_body[1], ey
        x[6], x[7], x[8], x[9] = (state.vz, state.height, state.yaw_rate,
                                  wrap_angle(float(state.yaw_offset)))

    def step(self, t: float, state: LandingState, reference: LandingReference) -> Command:
        s = self.settings
        inp = self._in
        x0 = inp[0]
        self._frame_state_into(x0, state)
        yaw = state.yaw
        vpx, vpy = world_to_body(yaw, *state.pad_velocity)
        inp[2][0], inp[2][1] = vpx, vpy
        inp[3][0] = state.pad_yaw_rate
        inp[4][0] = reference.height
        # yaw offset target, unwrapped next to the current offset
        psi = float(x0[9])
        inp[5][0] = psi + wrap_angle(reference.yaw_offset - psi)
        inp[6][0], inp[6][1] = float(reference.fov), float(reference.cone)
        inp[8][0] = s.cone_radius if reference.cone_radius is None else reference.cone_radius
        dwx, dwy = world_to_body(yaw, *state.wind)
        inp[7][0], inp[7][1] = dwx, dwy
        inp[9][0] = k = state.gain
        t0 = time.perf_counter()
        self._trigger()
        dt = time.perf_counter() - t0
        z = self._out[0]
        viol, total = self._out[1]
        tl, _, zl, rl = self._lim
        if math.isfinite(total) and viol <= 1e-5:
            u0, u1, u2, u3 = z[:NU].tolist()
            u = (clip_abs(u0 / k, tl), clip_abs(u1 / k, tl), clip_abs(u2, zl), clip_abs(u3, rl))
            inp[10][:] = z  # warm start for solvers that take one
            self._last = (True, dt, inp[10])  # the solution, kept until the next step
        else:
            kx, ky = self.steady_tilt_per_speed()
            x_ref = np.array([kx * (vpx - dwx), vpx, 0, ky * (vpy - dwy), vpy, 0, 0,
                              reference.height, state.pad_yaw_rate, inp[5][0]])
            u_ref = np.array([kx * (vpx - dwx), ky * (vpy - dwy), 0.0, state.pad_yaw_rate])
            u = u_ref - self.K_lq @ (self._out[2] - x_ref)
            u[:2] /= k
            u = tuple(clip_abs(float(v), m) for v, m in zip(u, self._lim))
            self._last = (False, dt, np.concatenate([np.tile(u, self.n_blocks),
                                                      [math.nan, math.nan]]))
        if s.delay_steps:  # the commands in flight, oldest first (numpy copies the overlap)
            pend = inp[1]
            pend[:-NU] = pend[NU:]
            pend[-NU:] = u
            pend[-NU] *= k  # (in the model's tilt)
            pend[1 - NU] *= k
        return Command(pitch=u[0], roll=u[1], vz=u[2], yaw_rate=u[3])
