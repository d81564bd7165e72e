"""Units and frames: the one place where AR.Drone conventions meet REP-103.

Inside the package every quantity is SI (m, m/s, rad, rad/s, s) in ROS REP-103 frames:

* world: x east, y north, z up;
* body: x forward, y left, z up;
* roll, pitch, yaw right-handed about body x, y, z.  So positive pitch is *nose down*
  (accelerates forward), positive roll is *right side down* (accelerates to the right,
  i.e. towards -y), positive yaw is counter-clockwise seen from above.

The AR.Drone reports and accepts (``docs/ardrone.md``):

* navdata attitude theta (pitch), phi (roll), psi (yaw) in millidegrees, in the drone's
  aeronautical body frame (x forward, y right, z down): theta > 0 nose up, phi > 0 right side
  down, psi > 0 clockwise seen from above;
* navdata velocities vx (forward), vy (right), vz (down) in mm/s and altitude in mm (up);
* PCMD fractions in [-1, 1] of the configured maxima: pitch < 0 nose down (forward),
  roll < 0 left, gaz > 0 up, yaw > 0 clockwise.

Hence: pitch_rep = -theta, roll_rep = +phi, yaw_rep = -psi, vx_rep = vx, vy_rep = -vy,
vz_rep = -vz.  The thesis model (Sect. 4.3) is written in navdata units; :mod:`mpc_landing.model`
converts it with the scale factors defined here.
"""

from __future__ import annotations

import math

import numpy as np

MDEG_PER_RAD: float = 180_000.0 / math.pi  # millidegrees per radian
MM_PER_M: float = 1000.0  # millimetres per metre
_TWO_PI = 2.0 * math.pi


def wrap_angle(angle):
    """Wrap an angle (rad: a float, or a numpy array elementwise) to [-pi, pi)."""
    return (angle + math.pi) % _TWO_PI - math.pi


# --- navdata (drone -> host) -------------------------------------------------------------

def pitch_from_navdata(theta_mdeg):
    """Navdata theta (millideg, nose up > 0) -> REP-103 pitch (rad, nose down > 0)."""
    return -np.asarray(theta_mdeg, dtype=float) / MDEG_PER_RAD


def pitch_to_navdata(pitch_rad):
    """REP-103 pitch (rad) -> navdata theta (millideg)."""
    return -np.asarray(pitch_rad, dtype=float) * MDEG_PER_RAD


def roll_from_navdata(phi_mdeg):
    """Navdata phi (millideg, right side down > 0) -> REP-103 roll (rad, same sign)."""
    return np.asarray(phi_mdeg, dtype=float) / MDEG_PER_RAD


def roll_to_navdata(roll_rad):
    """REP-103 roll (rad) -> navdata phi (millideg)."""
    return np.asarray(roll_rad, dtype=float) * MDEG_PER_RAD


def yaw_from_navdata(psi_mdeg):
    """Navdata psi (millideg, clockwise > 0) -> REP-103 yaw (rad, counter-clockwise > 0)."""
    return wrap_angle(-np.asarray(psi_mdeg, dtype=float) / MDEG_PER_RAD)


def yaw_to_navdata(yaw_rad):
    """REP-103 yaw (rad) -> navdata psi (millideg)."""
    return -wrap_angle(np.asarray(yaw_rad, dtype=float)) * MDEG_PER_RAD


def velocity_from_navdata(vx_mm_s, vy_mm_s, vz_mm_s):
    """Navdata body velocity (mm/s; x fwd, y right, z down) -> REP-103 body (m/s; FLU)."""
    return np.array([vx_mm_s, -vy_mm_s, -vz_mm_s], dtype=float) / MM_PER_M


def velocity_to_navdata(v_body):
    """REP-103 body velocity (m/s, shape (3,)) -> navdata (vx, vy, vz) in mm/s."""
    vx, vy, vz = np.asarray(v_body, dtype=float) * MM_PER_M
    return np.array([vx, -vy, -vz])


def altitude_from_navdata(altitude_mm):
    """Navdata altitude (mm, up) -> height (m, up)."""
    return np.asarray(altitude_mm, dtype=float) / MM_PER_M


# --- PCMD (host -> drone) ----------------------------------------------------------------

def command_to_pcmd(pitch, roll, vz, yaw_rate, *, tilt_max, vz_max, yaw_rate_max):
    """REP-103 command (rad, rad, m/s, rad/s) -> PCMD fractions (roll, pitch, gaz, yaw).

    The maxima are the drone's configured ``euler_angle_max`` (rad), ``control_vz_max`` (m/s)
    and ``control_yaw`` (rad/s).  Fractions are clipped to [-1, 1].
    """
    frac = np.array([roll / tilt_max, -pitch / tilt_max, vz / vz_max, -yaw_rate / yaw_rate_max])
    return np.clip(frac, -1.0, 1.0)


def command_from_pcmd(roll_frac, pitch_frac, gaz_frac, yaw_frac, *, tilt_max, vz_max,
                      yaw_rate_max):
    """PCMD fractions -> REP-103 command ``(pitch, roll, vz, yaw_rate)`` in SI."""
    return np.array([-pitch_frac * tilt_max, roll_frac * tilt_max, gaz_frac * vz_max,
                     -yaw_frac * yaw_rate_max])


# --- rotations and the hull's symmetry ------------------------------------------------------

def world_to_body(yaw: float, x: float, y: float) -> tuple[float, float]:
    """A world-frame horizontal vector in the frame rotated by ``yaw`` (rad): body (FLU)
    axes for the drone's yaw, the pad's axes for the pad's."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * x + s * y, -s * x + c * y


def body_to_world(yaw: float, x: float, y: float) -> tuple[float, float]:
    """Inverse of :func:`world_to_body`."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * x - s * y, s * x + c * y


_QUARTER = math.pi / 2


def fold_quarter(angle: float) -> float:
    """A yaw offset (rad) folded by the square hull's 90 deg symmetry to [-pi/4, pi/4)."""
    return (angle + _QUARTER / 2) % _QUARTER - _QUARTER / 2
