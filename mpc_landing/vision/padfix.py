"""What a detector returns: :class:`PadFix`, and the checks and conventions the detectors
share (yaw: the angle of the pad's +x axis in the drone's body frame, counter-clockwise,
REP-103, i.e. ``pad yaw - drone yaw`` when level; the image top is the drone's front and the
image left the drone's left, see :mod:`mpc_landing.vision.camera`)."""

from __future__ import annotations

import cv2
import numpy as np

from ..messages import PadFix
from .camera import CameraModel

__all__ = ["PadFix"]  # (the record lives in messages; the detectors' helpers here)


def _check_image(image: np.ndarray, camera: CameraModel):
    """An 8-bit grey (H, W) or BGR (H, W, 3) numpy image of the camera's size, else a
    ValueError saying what it is."""
    if not isinstance(image, np.ndarray):
        raise ValueError(f"image: expected a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise ValueError(f"image: expected 8-bit pixels (uint8), got {image.dtype}")
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
        raise ValueError(f"image: expected (H, W) grey or (H, W, 3) BGR, got shape "
                         f"{image.shape}")
    h, w = image.shape[:2]
    if (w, h) != (camera.width, camera.height):
        raise ValueError(f"image: {w}x{h} does not match the camera "
                         f"{camera.name} ({camera.width}x{camera.height})")


class Undistorter:
    """Pixels (N, 2) -> ideal normalised coordinates by OpenCV's undistortion (its five
    fixed-point steps leave < 1e-4 px for this lens; 10 us for a marker's corners against
    the camera model's 180 us, and a third of its table lookup's time on a contour)."""

    def __init__(self, camera: CameraModel):
        self._K, self._dist = camera.K, np.array(camera.dist, dtype=np.float64)

    def __call__(self, px: np.ndarray) -> np.ndarray:
        px = np.asarray(px, dtype=np.float64).reshape(-1, 1, 2)
        return cv2.undistortPoints(px, self._K, self._dist).reshape(-1, 2)
