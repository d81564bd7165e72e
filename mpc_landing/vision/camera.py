"""The AR.Drone bottom camera: intrinsics, distortion, eq. (4) and exact ray casting.

Frames.  The camera sits at the body origin looking down.  Its optical frame (OpenCV: x right
in the image, y down in the image, z along the optical axis) in body (REP-103 FLU) axes:
x_opt = -y_body (image right is the drone's right), y_opt = -x_body (image down is backwards,
so the image top is the drone's front), z_opt = -z_body (down).

Intrinsics (``docs/ardrone.md``):

* AR.Drone 2, 640x360 (the published calibration): fx 700.49, fy 701.65, cx 319.51,
  cy 218.74, plumb-bob distortion [0.0182, 0.0520, 0.0065, 0.00018, 0];
* AR.Drone 1, 176x144: no calibration is published; we take the thesis's 64 deg field of view
  (Sect. 2) as the *diagonal* one, square pixels, centred principal point, no distortion.

Eq. (4) of the thesis (after Krajník et al. 2011) maps a pixel to the ground with a small-angle
attitude correction; :func:`eq4` implements it (signs in REP-103: pitch nose-down shifts the
image centre backwards, roll right-down shifts it left), :meth:`CameraModel.pixel_to_ground`
is the exact inverse of :meth:`CameraModel.ground_to_pixel`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np

_FEW = 8  # up to this many points, the per-point scalar paths are faster than numpy's
# Optical frame axes expressed in the body frame (columns): v_body = R_BC @ v_opt.
R_BC = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def rotation_world_body(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """REP-103 ZYX Euler angles -> rotation matrix (body to world)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return Rz @ Ry @ Rx


def _optical_axes(roll: float, pitch: float, yaw: float):
    """The optical axes in the world (the columns of ``Pose.R_wc``) as three float triples:
    the scalar fast path of the single-point methods."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    # R_wb = Rz Ry Rx; R_wc = R_wb R_BC = [-b1, -b0, -b2] with b_i the body axes in the world
    b0 = (cy * cp, sy * cp, -sp)
    b1 = (cy * sp * sr - sy * cr, sy * sp * sr + cy * cr, cp * sr)
    b2 = (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)
    return ((-b1[0], -b1[1], -b1[2]), (-b0[0], -b0[1], -b0[2]), (-b2[0], -b2[1], -b2[2]))


class Pose(NamedTuple):
    """Camera (drone) pose in the world: position (m) and REP-103 attitude (rad)."""

    x: float = 0.0
    y: float = 0.0
    z: float = 1.0  # m, height of the camera
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z])

    @property
    def R_wc(self) -> np.ndarray:
        """Optical frame -> world."""
        return rotation_world_body(self.roll, self.pitch, self.yaw) @ R_BC


@dataclass(frozen=True)
class CameraModel:
    """Pinhole camera with OpenCV plumb-bob distortion ``(k1, k2, p1, p2, k3)``."""

    name: str
    width: int  # px
    height: int  # px
    fx: float  # px
    fy: float  # px
    cx: float  # px
    cy: float  # px
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def half_fov(self) -> tuple[float, float]:
        """Half field of view (rad), horizontal and vertical, of the undistorted model."""
        return (math.atan(max(self.cx, self.width - self.cx) / self.fx),
                math.atan(max(self.cy, self.height - self.cy) / self.fy))

    # --- normalised <-> pixel ----------------------------------------------------------
    def distort(self, xn: np.ndarray) -> np.ndarray:
        """Ideal normalised coordinates (N, 2) -> distorted normalised coordinates."""
        k1, k2, p1, p2, k3 = self.dist
        x, y = xn[:, 0], xn[:, 1]
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return np.column_stack([xd, yd])

    def undistort(self, xd: np.ndarray, iterations: int = 30, tol: float = 1e-12) -> np.ndarray:
        """Inverse of :meth:`distort` by fixed-point iteration (converges for these lenses)."""
        if not any(self.dist):
            return xd.copy()
        x = xd.copy()
        for _ in range(iterations):
            err = self.distort(x) - xd
            x = x - err
            if np.max(np.abs(err)) < tol:
                break
        return x

    def normalized_to_pixel(self, xn) -> np.ndarray:
        xn = np.atleast_2d(np.asarray(xn, dtype=float))
        if len(xn) <= _FEW:
            return np.array([self._n2p(x, y) for x, y in xn.tolist()]).reshape(-1, 2)
        xd = self.distort(xn)
        return np.column_stack([self.fx * xd[:, 0] + self.cx, self.fy * xd[:, 1] + self.cy])

    def _n2p(self, x: float, y: float) -> tuple[float, float]:
        xd, yd = self.distort_point(x, y)
        return self.fx * xd + self.cx, self.fy * yd + self.cy

    def _p2n(self, u: float, v: float) -> tuple[float, float]:
        return self.undistort_point((u - self.cx) / self.fx, (v - self.cy) / self.fy)

    def pixel_to_normalized(self, px) -> np.ndarray:
        """Pixels (N, 2) -> ideal normalised coordinates.  A few points: Newton's method on
        each; many inside the image: bilinear interpolation of a per-pixel table of the exact
        inverse (error < 1e-7, i.e. 1e-4 px: the distortion is smooth); else the fixed-point
        iteration."""
        px = np.atleast_2d(np.asarray(px, dtype=float))
        if len(px) <= _FEW:
            return np.array([self._p2n(u, v) for u, v in px.tolist()]).reshape(-1, 2)
        if any(self.dist):
            u, v = px[:, 0], px[:, 1]
            if (u.min() >= 0 and v.min() >= 0 and u.max() < self.width - 1
                    and v.max() < self.height - 1):
                table = _undistortion_table(self)
                iu, iv = u.astype(int), v.astype(int)
                fu, fv = (u - iu)[:, None], (v - iv)[:, None]
                return ((1 - fv) * ((1 - fu) * table[iv, iu] + fu * table[iv, iu + 1])
                        + fv * ((1 - fu) * table[iv + 1, iu] + fu * table[iv + 1, iu + 1]))
        xd = np.column_stack([(px[:, 0] - self.cx) / self.fx, (px[:, 1] - self.cy) / self.fy])
        return self.undistort(xd)

    def in_image(self, px, margin: float = 0.0) -> np.ndarray:
        px = np.atleast_2d(px)
        return ((px[:, 0] >= margin) & (px[:, 0] <= self.width - 1 - margin)
                & (px[:, 1] >= margin) & (px[:, 1] <= self.height - 1 - margin))

    # --- single points, scalar (the hot path of long simulations) -------------------
    def distort_point(self, x: float, y: float) -> tuple[float, float]:
        """:meth:`distort` of one point."""
        k1, k2, p1, p2, k3 = self.dist
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        return (x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
                y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y)

    def _distort_with_jacobian(self, x: float, y: float):
        """:meth:`distort_point` at (x, y) and its Jacobian d(distorted)/d(ideal):
        ``(xd, yd, a, b, d)`` with ``[[a, b], [b, d]]`` (symmetric)."""
        k1, k2, p1, p2, k3 = self.dist
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
        return (x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
                y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
                radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x,
                2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y,
                radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x)

    def undistort_point(self, xd: float, yd: float) -> tuple[float, float]:
        """:meth:`undistort` of one point, by Newton's method (quadratic convergence)."""
        x, y, *_ = self._undistort_with_jacobian(xd, yd)
        return x, y

    def _undistort_with_jacobian(self, xd: float, yd: float):
        """``(x, y, a, b, d)``: the undistorted point and the distortion Jacobian there (as
        :meth:`_distort_with_jacobian`).  Newton stops once a step is below 1e-6 (normalised
        units, ~1e-3 px): quadratic convergence leaves an error of ~k1 x step^2 < 1e-13 then
        (two evaluations for this camera), and the Jacobian is the last one evaluated (a
        relative error of ~1e-6 in the fix's covariance)."""
        if not any(self.dist):
            return xd, yd, 1.0, 0.0, 1.0
        x, y = xd, yd
        for _ in range(20):
            ex, ey, a, b, d = self._distort_with_jacobian(x, y)
            ex, ey = ex - xd, ey - yd
            det = a * d - b * b
            sx, sy = (d * ex - b * ey) / det, (a * ey - b * ex) / det
            x, y = x - sx, y - sy
            if abs(sx) < 1e-6 and abs(sy) < 1e-6:
                break
        return x, y, a, b, d

    def ground_point_to_pixel(self, gx: float, gy: float, pose: Pose, plane_z: float = 0.0):
        """:meth:`ground_to_pixel` of one point: ``(u, v)``, or None behind the camera."""
        c0, c1, c2 = _optical_axes(pose.roll, pose.pitch, pose.yaw)
        dx, dy, dz = gx - pose.x, gy - pose.y, plane_z - pose.z
        zc = c2[0] * dx + c2[1] * dy + c2[2] * dz
        if zc <= 1e-9:
            return None
        xd, yd = self.distort_point((c0[0] * dx + c0[1] * dy + c0[2] * dz) / zc,
                                    (c1[0] * dx + c1[1] * dy + c1[2] * dz) / zc)
        return self.fx * xd + self.cx, self.fy * yd + self.cy

    def pixel_to_ground_jacobian(self, u: float, v: float, pose: Pose, plane_z: float = 0.0):
        """:meth:`pixel_to_ground` of one pixel and its exact Jacobian d(x, y)/d(u, v):
        ``((x, y), ((dx/du, dx/dv), (dy/du, dy/dv)))``.  Raises ``ValueError`` like it."""
        xn, yn, a, b, d = self._undistort_with_jacobian((u - self.cx) / self.fx,
                                                        (v - self.cy) / self.fy)
        c0, c1, c2 = _optical_axes(pose.roll, pose.pitch, pose.yaw)
        r0 = c0[0] * xn + c1[0] * yn + c2[0]
        r1 = c0[1] * xn + c1[1] * yn + c2[1]
        r2 = c0[2] * xn + c1[2] * yn + c2[2]
        dz = plane_z - pose.z
        if dz == 0 or r2 * dz <= 1e-12 * abs(dz):
            raise ValueError("pixel ray does not reach the plane (camera below it or level)")
        t = dz / r2
        gx, gy = pose.x + t * r0, pose.y + t * r1
        # d g / d(xn, yn): t (c_xy - ray_xy c_z / ray_z), for c = c0, c1
        g_x = (t * (c0[0] - r0 * c0[2] / r2), t * (c1[0] - r0 * c1[2] / r2))
        g_y = (t * (c0[1] - r1 * c0[2] / r2), t * (c1[1] - r1 * c1[2] / r2))
        # d(xn, yn) / d(u, v) = D^-1 diag(1/fx, 1/fy), D the distortion Jacobian
        det = a * d - b * b
        iu = ((d / det) / self.fx, (-b / det) / self.fx)  # d(xn, yn)/du
        iv = ((-b / det) / self.fy, (a / det) / self.fy)  # d(xn, yn)/dv
        J = ((g_x[0] * iu[0] + g_x[1] * iu[1], g_x[0] * iv[0] + g_x[1] * iv[1]),
             (g_y[0] * iu[0] + g_y[1] * iu[1], g_y[0] * iv[0] + g_y[1] * iv[1]))
        return (gx, gy), J

    # --- world <-> pixel ---------------------------------------------------------------
    def world_to_pixel(self, points, pose: Pose):
        """World points (N, 3) -> pixels (N, 2) and a mask of the points in front."""
        P = np.atleast_2d(np.asarray(points, dtype=float))
        v = (P - pose.position) @ pose.R_wc  # optical coordinates, rows
        front = v[:, 2] > 1e-9
        xn = v[:, :2] / np.where(front, v[:, 2], np.nan)[:, None]
        return self.normalized_to_pixel(xn), front

    def ground_to_pixel(self, xy, pose: Pose, plane_z: float = 0.0):
        """Points (N, 2) on the plane ``z = plane_z`` -> pixels (N, 2), front mask."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        return self.world_to_pixel(np.column_stack([xy, np.full(len(xy), plane_z)]), pose)

    def pixel_to_ground(self, px, pose: Pose, plane_z: float = 0.0) -> np.ndarray:
        """Exact ray cast of pixels (N, 2) onto the plane ``z = plane_z`` -> (N, 2) world x, y.

        Raises ``ValueError`` when a ray does not reach the plane (pointing above it)."""
        xn = self.pixel_to_normalized(px)
        rays = np.column_stack([xn, np.ones(len(xn))]) @ pose.R_wc.T
        dz = plane_z - pose.z
        if np.any(rays[:, 2] * np.sign(dz) <= 1e-12) or dz == 0:
            raise ValueError("pixel ray does not reach the plane (camera below it or level)")
        t = dz / rays[:, 2]
        return pose.position[:2] + t[:, None] * rays[:, :2]


@lru_cache(maxsize=8)
def _undistortion_table(camera: CameraModel) -> np.ndarray:
    """(height, width, 2) ideal normalised coordinates of every integer pixel."""
    u, v = np.meshgrid(np.arange(camera.width, dtype=float), np.arange(camera.height,
                                                                         dtype=float))
    xd = np.column_stack([(u.ravel() - camera.cx) / camera.fx,
                          (v.ravel() - camera.cy) / camera.fy])
    return camera.undistort(xd).reshape(camera.height, camera.width, 2)


def eq4(u, v, pose: Pose, camera: CameraModel, plane_z: float = 0.0) -> np.ndarray:
    """Thesis eq. (4): pixel (u, v) -> ground (x0, y0), small-angle attitude correction.

    ``[x0, y0] = Rot(yaw) ([[0, k_u], [k_v, 0]] [c_u - u, c_v - v] + [-sin(pitch), sin(roll)])
    * z + [x, y]`` with ``k_u = 1/f_y``, ``k_v = 1/f_x`` (the matrix maps the image row offset
    to the forward axis and the column offset to the left axis) and ``z`` the camera height
    above the plane.  Signs of the attitude terms follow REP-103 (the thesis's own angle signs
    are not printed).  Ignores distortion; exact at zero attitude.
    """
    z = pose.z - plane_z
    k_u, k_v = 1.0 / camera.fy, 1.0 / camera.fx
    body = (np.array([[0.0, k_u], [k_v, 0.0]]) @ np.array([camera.cx - u, camera.cy - v])
            + np.array([-math.sin(pose.pitch), math.sin(pose.roll)]))
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    return np.array([[c, -s], [s, c]]) @ body * z + np.array([pose.x, pose.y])


AR_DRONE2_BOTTOM = CameraModel("ardrone2-bottom", 640, 360, 700.49, 701.65, 319.51, 218.74,
                               (0.0182, 0.0520, 0.0065, 0.00018, 0.0))
_F1 = math.hypot(88.0, 72.0) / math.tan(math.radians(32.0))  # 64 deg diagonal FOV
AR_DRONE1_BOTTOM = CameraModel("ardrone1-bottom", 176, 144, _F1, _F1, 88.0, 72.0)
CAMERAS = {c.name: c for c in (AR_DRONE2_BOTTOM, AR_DRONE1_BOTTOM)}
