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
STANDARD_GRAVITY: float = 9.80665  # m/s^2
MS2_PER_MG: float = STANDARD_GRAVITY / 1000.0  # m/s^2 per milli-g (accelerometers)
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


def accel_from_navdata(ax_mg: float, ay_mg: float) -> tuple[float, float]:
    """Navdata horizontal accelerometer (phys_accs, mg; x fwd, y right) -> REP-103 body
    (m/s^2; x fwd, y left)."""
    return ax_mg * MS2_PER_MG, -ay_mg * MS2_PER_MG


def accel_to_navdata(ax: float, ay: float) -> tuple[float, float]:
    """Inverse of :func:`accel_from_navdata`."""
    return ax / MS2_PER_MG, -ay / MS2_PER_MG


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


# --- MAVLink frames (NED world, FRD body) <-> REP-103 (ENU world, FLU body) -----------------
# world: (north, east, down) = (y, x, -z); body: (forward, right, down) = (x, -y, -z).
# Angles: roll is the same; pitch_FRD = -pitch_FLU (nose up > 0 there); yaw_NED (clockwise
# from north) = pi/2 - yaw_ENU (counter-clockwise from east).

def enu_to_ned(x, y, z):
    """An ENU vector (m or m/s) in NED; its own inverse."""
    return y, x, -z


ned_to_enu = enu_to_ned


def flu_to_frd(x, y, z):
    """A body FLU vector in FRD; its own inverse."""
    return x, -y, -z


frd_to_flu = flu_to_frd


def yaw_enu_to_ned(yaw: float) -> float:
    return float(wrap_angle(_QUARTER - yaw))


yaw_ned_to_enu = yaw_enu_to_ned  # (its own inverse: pi/2 - (pi/2 - a) = a)


def euler_flu_to_frd(roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """REP-103 (roll, pitch nose down > 0, yaw ENU) -> MAVLink (roll, pitch nose up > 0,
    yaw NED), the body's attitude in the world frame; its own inverse."""
    return roll, -pitch, yaw_enu_to_ned(yaw)


euler_frd_to_flu = euler_flu_to_frd


def frd_to_ned(v, roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """A body-FRD vector in NED for the attitude (roll, pitch, yaw) (MAVLink's 3-2-1 Euler
    angles): ``Rz(yaw) Ry(pitch) Rx(roll) v``."""
    x, y, z = v
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    y, z = cr * y - sr * z, sr * y + cr * z  # Rx
    x, z = cp * x + sp * z, -sp * x + cp * z  # Ry
    return cy * x - sy * y, sy * x + cy * y, z  # Rz


def ned_to_frd(v, roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """Inverse of :func:`frd_to_ned`: ``Rx(-roll) Ry(-pitch) Rz(-yaw) v``."""
    x, y, z = v
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    x, y = cy * x + sy * y, -sy * x + cy * y
    x, z = cp * x - sp * z, sp * x + cp * z
    return x, cr * y + sr * z, -sr * y + cr * z


def quaternion_from_euler_frd(roll: float, pitch: float, yaw: float) -> tuple:
    """MAVLink's attitude quaternion (w, x, y, z) of FRD in NED from its 3-2-1 Euler angles
    (the ``SET_ATTITUDE_TARGET`` / ``ATTITUDE_QUATERNION`` convention)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def euler_frd_from_quaternion(q) -> tuple[float, float, float]:
    """Inverse of :func:`quaternion_from_euler_frd` (roll, pitch, yaw, rad)."""
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw
