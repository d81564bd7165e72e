"""The one registry of controllers, used by the landing loop, the thesis comparison and the CLI.

Each entry builds, for a tilt limit (rad) and a command delay (s), the controller in two
forms: ``axis`` (the x axis alone, ``step(t, [pitch, velocity, position], reference) ->
pitch``, SI: the thesis's single-axis comparison) and ``landing`` (a
:class:`~.base.LandingController` for the full landing).  The thesis's designs (navdata units)
are converted to SI here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..model import (AR_DRONE, THESIS_TS, VehicleModel, arx_polynomials, thesis_axis_model,
                     x_axis_model, y_axis_model)
from ..units import MDEG_PER_RAD, MM_PER_M
from .adaptive import AdaptivePID, AdaptivePIDSettings
from .axes import AxisMPC, AxisPair, AxisPairSettings, MirroredAxis
from .lqr import IntegralStateFeedback, si_controller, thesis_design
from .mpc import LandingMPC, MPCSettings
from .pid import PID, PIDSettings
from .stc import SelfTuningRegulator, STCSettings
from .tuning import critical_parameters, takahashi_gains


def _takahashi_si() -> PID:
    """Takahashi PID from the critical parameters of the full model (thesis Fig. 17), in SI."""
    m = thesis_axis_model()
    A, B = arx_polynomials(m)
    cp = critical_parameters(A, -B, m.Ts)
    g = takahashi_gains(cp.K_PK, cp.T_K, m.Ts)
    k_si = g.K_P * MM_PER_M / MDEG_PER_RAD  # mdeg/mm -> rad/m (sign absorbed by REP-103)
    return PID(PIDSettings(k_si, g.T_I, g.T_D, THESIS_TS, form="takahashi"))


def _stc_si() -> SelfTuningRegulator:
    """Self-tuning regulator on the SI x axis: ARX(3,3), robust critical parameters."""
    A, B = arx_polynomials(x_axis_model())
    theta0 = tuple(np.concatenate([A[1:], 1.3 * B[1:]]))  # prior with a 30 % gain error
    return SelfTuningRegulator(STCSettings(T0=THESIS_TS, theta0=theta0, lam=0.999, P0=1e-6))


def _adaptive() -> AdaptivePID:
    # Alg. 1 with constants found by a grid search on the nominal 1 m step (lowest IAE among
    # the stable settings with < 10 % overshoot), as the thesis tuned it for the plant (32)
    # by repeated simulation; gain in rad per m per algorithm period.
    return AdaptivePID(AdaptivePIDSettings(g0=0.002, h0=0.3, T0_steps=30.0, c=20.0,
                                           T0_max_steps=200))


@dataclass(frozen=True)
class ControllerSpec:
    name: str
    description: str
    axis: Callable[[float, float], object]  # (tilt_max rad, command_delay s) -> x-axis law
    # (tilt_max, command_delay, VehicleModel) -> LandingController
    landing: Callable[[float, float, VehicleModel], object]
    uses_wind: bool = False  # the landing form reads LandingState.wind (the lander estimates it)
    models: bool = False  # designed on any VehicleModel (else the AR.Drone's only)


def _state_feedback(name: str, description: str) -> ControllerSpec:
    return ControllerSpec(
        name, description, lambda tilt, delay: si_controller(thesis_design(name), "x"),
        lambda tilt, delay, model: AxisPair(si_controller(thesis_design(name, model.p,
                                                                        model.Ts), "x"),
                                            si_controller(thesis_design(name, model.p,
                                                                        model.Ts), "y"),
                                            AxisPairSettings(tilt_max=tilt)), models=True)


def _siso(name: str, description: str, make) -> ControllerSpec:
    return ControllerSpec(name, description, lambda tilt, delay: make(),
                          lambda tilt, delay, model: AxisPair(make(), MirroredAxis(make()),
                                                              AxisPairSettings(tilt_max=tilt)))


def _lqi(axis: str, tilt: float, model: VehicleModel = AR_DRONE) -> IntegralStateFeedback:
    # the MPC's x-axis weights (SI) and q_int = 1 /(m^2 s^2): in `compare`, 16 % overshoot
    # on the 1 m step (integral action without set-point weighting) and an IAE in the gusty
    # wind of 4.1 m s against 24 for lqr-k3
    m = (x_axis_model if axis == "x" else y_axis_model)(model.p, model.Ts)
    s = MPCSettings()
    return IntegralStateFeedback(m, (s.q_tilt, s.q_vel, s.q_pos), s.r_tilt, q_int=1.0,
                                 u_limit=tilt)


def _mpc_settings(tilt: float, delay: float, model: VehicleModel = AR_DRONE) -> MPCSettings:
    return MPCSettings(tilt_max=tilt, command_delay=delay, model_p=model.p,
                       vz_time_constant=model.vz_time_constant,
                       yaw_rate_time_constant=model.yaw_rate_time_constant)


CONTROLLERS: dict[str, ControllerSpec] = {s.name: s for s in (
    _state_feedback("pole", "the lab's pole-placement controller, K1 = 10 (Sect. 4.3)"),
    _state_feedback("lqr", "LQ, Q = 100 I, R = 1: K1 8.7, K2 22.1, K3 8 (Sect. 6.2)"),
    _state_feedback("lqr-k3", "the same LQ with K3 = 1, as flown in the thesis (Sect. 6.2)"),
    _siso("pid", "Takahashi PID from the full model's critical parameters (eq. 24-25, Fig. 17)",
          _takahashi_si),
    _siso("stc", "self-tuning regulator: RLS (Alg. 2) + critical parameters + Takahashi",
          _stc_si),
    _siso("adaptive", "heuristic adaptive PID (Alg. 1)", _adaptive),
    ControllerSpec("lqr-i", "LQ with integral action on the position error (not in the thesis: "
                   "the classical baseline for wind)",
                   lambda tilt, delay: _lqi("x", tilt),
                   lambda tilt, delay, model: AxisPair(_lqi("x", tilt, model),
                                                       _lqi("y", tilt, model),
                                                       AxisPairSettings(tilt_max=tilt)),
                   models=True),
    ControllerSpec("mpc", "CasADi receding-horizon controller with tilt constraints",
                   lambda tilt, delay: AxisMPC(MPCSettings(tilt_max=tilt, command_delay=delay)),
                   lambda tilt, delay, model: LandingMPC(_mpc_settings(tilt, delay, model)),
                   uses_wind=True, models=True),
)}


def spec(name: str) -> ControllerSpec:
    """The registered controller ``name``, or a ValueError listing the known ones."""
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"controller: unknown {name!r} ({', '.join(CONTROLLERS)})") from None


def landing_controller(name: str, tilt_max: float, command_delay: float,
                       model: VehicleModel = AR_DRONE):
    """The landing controller ``name`` for a tilt limit (rad), a command delay (s) and the
    vehicle's model (a ValueError for a controller designed on the AR.Drone's only)."""
    sp = spec(name)
    if model != AR_DRONE and not sp.models:
        raise ValueError(f"controller {name!r} is designed on the AR.Drone's model only; on "
                         f"{model.name!r} fly one of "
                         f"{', '.join(n for n, c in CONTROLLERS.items() if c.models)}")
    return sp.landing(tilt_max, command_delay, model)
