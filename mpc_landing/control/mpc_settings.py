"""The receding-horizon controller's settings (:class:`MPCSettings`), apart from the controller
(:mod:`.mpc`) and its QP (:mod:`.mpc_qp`), which both build on them."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..model import THESIS_P, THESIS_TS, VZ_TIME_CONSTANT, YAW_RATE_TIME_CONSTANT


def _check(cond, name, msg):
    if not cond:
        raise ValueError(f"{name}: {msg}")


def default_blocks(n_steps: int) -> tuple[int, ...]:
    """Move blocks covering ``n_steps``: 1, 1, 2, 4, 8, ... (the last block takes the rest)."""
    blocks, total, size = [], 0, 1
    while total < n_steps:
        b = min(size, n_steps - total)
        blocks.append(b)
        total += b
        size = size if len(blocks) < 2 else size * 2
    return tuple(blocks)


@dataclass(frozen=True)
class MPCSettings:
    """Settings of :class:`LandingMPC`; SI units, ranges validated on construction."""

    Ts: float = THESIS_TS  # s, controller and prediction step, > 0
    horizon: float = 4.0  # s, prediction horizon, >= Ts
    blocks: tuple[int, ...] | None = None  # move blocks (steps); None: default_blocks
    tilt_max: float = math.radians(12.0)  # rad, (0, 0.52]
    vz_max: float = 0.7  # m/s, > 0
    yaw_rate_max: float = math.radians(100.0)  # rad/s, > 0
    # horizontal weights: q_pos 16, r_tilt 10 chosen on S0-S2 (60 seeds each, issue 12; the
    # earlier 4 / 40 landed S1 17 %, S2 74 %; these 75 % and 90 %, S0 unchanged)
    q_pos: float = 16.0  # 1/m^2, relative horizontal position weight, >= 0
    q_vel: float = 0.5  # s^2/m^2, relative horizontal velocity weight, >= 0
    q_tilt: float = 1.0  # 1/rad^2, tilt weight, >= 0
    r_tilt: float = 10.0  # 1/rad^2, tilt command weight, > 0
    q_height: float = 4.0  # 1/m^2, height error weight, >= 0
    q_vz: float = 1.0  # s^2/m^2, vertical speed weight, >= 0
    r_vz: float = 2.0  # s^2/m^2, vertical speed command weight, > 0
    q_yaw: float = 4.0  # 1/rad^2, yaw offset weight, >= 0
    q_yaw_rate: float = 0.1  # s^2/rad^2, >= 0
    r_yaw_rate: float = 1.0  # s^2/rad^2, > 0
    # rad, the bottom camera's half field of view along body x and y (the image's vertical
    # and horizontal: AR.Drone 2 at 640 x 360, fx 700 px)
    fov_half_angles: tuple[float, float] = (math.radians(17.3), math.radians(24.6))
    fov_margin: float = 0.02  # m, keep the pad this far inside the image edge, >= 0
    cone_slope: float = 0.5  # m/m, descent cone: |e| <= cone_radius + slope h, > 0
    cone_radius: float = 0.1  # m, allowed |e| at touchdown unless the reference says, >= 0
    constraint_points: int = 8  # horizon points where the FOV and cone rows are imposed, >= 1
    slack_weight: float = 1e4  # quadratic slack weight, > 0
    slack_linear: float = 1e3  # linear slack weight (exact penalty), >= 0
    command_delay: float = 0.0  # s, known command delay to compensate, >= 0
    terminal: str = "dare"  # "dare" (Riccati terminal weight) or "stage"
    qp_solver: str = "daqp"  # CasADi conic plugin: "daqp", "qpoases", "osqp", ...
    model_p: tuple[float, float, float, float] = THESIS_P  # p0..p3 of the design model
    vz_time_constant: float = VZ_TIME_CONSTANT  # s, the design model's vertical speed, > 0
    yaw_rate_time_constant: float = YAW_RATE_TIME_CONSTANT  # s, its yaw rate, > 0

    def __post_init__(self):
        _check(self.Ts > 0, "Ts", f"must be > 0 s, got {self.Ts}")
        _check(self.horizon >= self.Ts, "horizon", f"must be >= Ts = {self.Ts} s, got "
               f"{self.horizon}")
        _check(0 < self.tilt_max <= 0.52, "tilt_max",
               f"must be in (0, 0.52] rad, got {self.tilt_max}")
        _check(self.vz_max > 0, "vz_max", f"must be > 0 m/s, got {self.vz_max}")
        _check(self.yaw_rate_max > 0, "yaw_rate_max", f"must be > 0 rad/s, got "
               f"{self.yaw_rate_max}")
        for name in ("q_pos", "q_vel", "q_tilt", "q_height", "q_vz", "q_yaw", "q_yaw_rate",
                     "fov_margin", "cone_radius", "slack_linear", "command_delay"):
            _check(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")
        for name in ("r_tilt", "r_vz", "r_yaw_rate", "slack_weight", "cone_slope",
                     "vz_time_constant", "yaw_rate_time_constant"):
            _check(getattr(self, name) > 0, name, f"must be > 0, got {getattr(self, name)}")
        _check(len(self.fov_half_angles) == 2 and all(0 < a < math.pi / 2
                                                      for a in self.fov_half_angles),
               "fov_half_angles", f"must be two angles in (0, pi/2) rad (body x, y), got "
               f"{self.fov_half_angles}")
        _check(self.constraint_points >= 1, "constraint_points", "must be >= 1")
        _check(self.terminal in ("dare", "stage"), "terminal", "must be 'dare' or 'stage'")
        if self.blocks is not None:
            _check(len(self.blocks) > 0 and all(int(b) == b and b >= 1 for b in self.blocks),
                   "blocks", "must be positive whole numbers of steps")
            _check(sum(self.blocks) == self.steps, "blocks",
                   f"must add up to the horizon, {self.steps} steps, got {sum(self.blocks)}")

    @property
    def steps(self) -> int:
        """Horizon in steps."""
        return int(round(self.horizon / self.Ts))

    @property
    def delay_steps(self) -> int:
        return int(round(self.command_delay / self.Ts))

    @property
    def move_blocks(self) -> tuple[int, ...]:
        return tuple(self.blocks) if self.blocks is not None else default_blocks(self.steps)
