"""The nested ArUco fiducial detector (OpenCV): corners refined, the pad's pose fitted by a
homography in undistorted normalised coordinates."""

from __future__ import annotations

import math

import cv2
import numpy as np

from .camera import AR_DRONE2_BOTTOM, CameraModel
from .fitting import apply_homography, homography, plane_yaw
from .padfix import PadFix, Undistorter, _check_image
from .render import PadLayout


# Prior of the fiducial corners' noise (px, per axis) and its weight in pseudo-dof; floors
# of the fix's errors that do not average out over corners (the yaw is measured in the image,
# which the attitude tilts).  Measured on rendered frames; the reported covariance is checked
# against the errors by tests/test_vision.py::test_fiducial_covariance_matches_its_errors.
CORNER_STD_PX = 0.5
CORNER_PRIOR_DOF = 8
CENTRE_FLOOR_PX = 0.15
YAW_FLOOR = math.radians(0.5)
# While tracking, markers seen larger than this (px) are sought at half resolution first
HALF_ABOVE_PX = 40.0


_SUBPIX = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.01)


def _parameters(win_min: int, win_max: int):
    """ArUco detection at adaptive-threshold windows ``win_min`` .. ``win_max`` px (few
    scales: the markers are high-contrast on a matte black pad), the corners unrefined."""
    params = cv2.aruco.DetectorParameters()
    params.adaptiveThreshWinSizeMin = win_min
    params.adaptiveThreshWinSizeMax = win_max
    params.adaptiveThreshWinSizeStep = 16
    params.minMarkerPerimeterRate = 0.08  # >= 13 px sides at 640 px
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
    return params


class FiducialDetector:
    """Nested ArUco markers: every visible marker's corners fit one plane homography."""

    name = "fiducial"

    def __init__(self, camera: CameraModel = AR_DRONE2_BOTTOM,
                 layout: PadLayout = PadLayout()):
        self.camera, self.layout = camera, layout
        dic = cv2.aruco.getPredefinedDictionary(layout.dictionary)
        # The whole frame at two threshold scales; the window around the last fix at one, the
        # middle one (a miss there falls back to the whole frame; 11 px keeps the accuracy of
        # both on the photographs' descents, 23 px alone loses markers there).  Corners are refined here, once, on the
        # full-resolution grey (OpenCV's own refinement would do it again at half scale).
        self._detector = cv2.aruco.ArucoDetector(dic, _parameters(7, 23))
        self._tracker = cv2.aruco.ArucoDetector(dic, _parameters(11, 11))
        self._corners = {m.id: layout.marker_corners(m) for m in layout.markers}
        self._normalise = Undistorter(camera)
        self._side = 0.0  # px, smallest marker side seen in the last frame
        self._roi = None  # where to look first in the next frame

    def reset(self):
        self._side = 0.0
        self._roi = None

    @property
    def tracking(self) -> bool:
        """Whether the next frame is searched first where the pad was."""
        return self._roi is not None

    @staticmethod
    def _find(detector, grey: np.ndarray, k: int):
        """Markers in ``grey`` (subsampled by ``k`` first, then at full resolution):
        corners (px of ``grey``), ids."""
        if k > 1:
            small = cv2.resize(grey, (grey.shape[1] // k, grey.shape[0] // k),
                               interpolation=cv2.INTER_AREA)
            corners, ids, _ = detector.detectMarkers(small)
            if ids is not None and len(ids):
                return [c * float(k) + 0.5 * (k - 1) for c in corners], ids
        corners, ids, _ = detector.detectMarkers(grey)
        return corners, (ids if ids is not None and len(ids) else None)

    def detect(self, image: np.ndarray, t: float = 0.0) -> PadFix | None:
        _check_image(image, self.camera)
        grey_of = (lambda a: a) if image.ndim == 2 else \
            (lambda a: cv2.cvtColor(a, cv2.COLOR_BGR2GRAY))
        # Search first where the pad was in the last frame (a disc around it, so any yaw
        # fits), at half resolution when the markers were large; else the whole frame, at
        # half resolution first (the search costs in proportion to the area searched; the
        # corners are refined at full resolution).
        corners, ids, off = None, None, (0, 0)
        if self._roi is not None:  # (only the window made grey)
            x0, y0, x1, y1 = self._roi
            grey = grey_of(image[y0:y1, x0:x1])
            corners, ids = self._find(self._tracker, grey, 2 if self._side > HALF_ABOVE_PX
                                      else 1)
            off = (x0, y0)
        if ids is None:
            grey, off = grey_of(image), (0, 0)
            corners, ids = self._find(self._detector, grey, 2)
        if ids is None:
            self._side, self._roi = 0.0, None
            return None
        obj, img, used = [], [], []
        for c, i in zip(corners, ids.ravel()):
            if int(i) in self._corners:
                obj.append(self._corners[int(i)])
                img.append(c.reshape(4, 2))
                used.append(f"aruco{int(i)}")
        if not used:
            self._side = 0.0
            return None
        obj = np.concatenate(obj)
        img_px = np.concatenate(img).astype(np.float32)  # in the searched part
        img_px = cv2.cornerSubPix(grey, img_px.reshape(-1, 1, 2), (3, 3), (-1, -1),
                                  _SUBPIX).reshape(-1, 2)
        img_px = img_px.astype(np.float64) + off
        side = img_px[1::4] - img_px[0::4]
        self._side = math.sqrt(float(np.min(np.einsum("ij,ij->i", side, side))))
        mean = img_px.mean(0)
        r = img_px - mean
        r2 = np.einsum("ij,ij->i", r, r)
        xn = self._normalise(img_px)
        H = homography(obj, xn)  # least squares over all corners
        if H is None:  # degenerate corners: no pose
            self._side, self._roi = 0.0, None
            return None
        proj = apply_homography(H, obj)
        centre = self.camera.normalized_to_pixel(H[:2, 2][None] / H[2, 2])[0]
        # Corner noise: the fit's residual (2n - 8 dof) pooled with a prior (few corners
        # leave few or no dof), then propagated as for a similarity fit with isotropic
        # noise: translation s2/n, rotation and scale s2/sum(r^2), r the corners' distances
        # from their centroid; the centre, D away from that centroid, adds D^2 x both.
        res = proj - xn
        n = len(obj)
        dof = 2 * n - 8
        s2 = ((self.camera.fx ** 2 * float(res[:, 0] @ res[:, 0])
               + self.camera.fy ** 2 * float(res[:, 1] @ res[:, 1])
               + CORNER_PRIOR_DOF * CORNER_STD_PX ** 2) / (dof + CORNER_PRIOR_DOF))
        sr2 = float(r2.sum())
        self._roi = _roi_around(mean, math.sqrt(float(r2.max())), image.shape)
        D = centre - mean
        cov = np.eye(2) * (s2 * (1.0 / n + 2.0 * float(D @ D) / sr2) + CENTRE_FLOOR_PX ** 2)
        # The yaw of the pad's 3-D axis needs the homography's perspective row, which one
        # small marker (under 80 px) does not determine: its corners' noise moves that row
        # more than the tilt does; there the axis's image direction is the better reading.
        if len(used) >= 2 or self._side >= 80.0:
            yaw = plane_yaw(H, (1.0, 0.0))
        else:
            ahead = self.camera.normalized_to_pixel(
                apply_homography(H, np.array([[0.1, 0.0]])))[0]
            yaw = math.atan2(centre[0] - ahead[0], centre[1] - ahead[1])
        return PadFix(t, centre, yaw, cov,
                      s2 / sr2 + YAW_FLOOR ** 2, tuple(used), self.name)


def _roi_around(c: np.ndarray, radius: float, shape, grow: float = 1.15, pad: float = 12.0):
    """A square window (x0, y0, x1, y1) holding a disc around ``c`` (px) of the points'
    farthest ``radius`` (px), grown for the motion between frames."""
    r = grow * radius + pad
    h, w = shape[:2]
    x0, y0 = max(0, int(c[0] - r)), max(0, int(c[1] - r))
    x1, y1 = min(w, int(c[0] + r) + 1), min(h, int(c[1] + r) + 1)
    if (x1 - x0) * (y1 - y0) > 0.85 * w * h:  # hardly smaller than the frame: no gain
        return None
    if (x1 - x0) * (y1 - y0) > 0.85 * w * h:  # hardly smaller than the frame: no gain
        return None
    return x0, y0, x1, y1
