"""Pad detectors: the thesis's colour blobs (:mod:`.blob`), and nested ArUco fiducials
(:mod:`.fiducial`).

Both return a :class:`~.padfix.PadFix` (or ``None``): the pad centre in the image, the pad's
yaw relative to the camera (None when the visible markers cannot tell it), a pixel covariance
and the markers used.  Geometry is computed in undistorted normalised coordinates, so lens
distortion costs no accuracy.
"""

from __future__ import annotations

from .blob import BlobDetector, BlobSettings
from .fiducial import FiducialDetector
from .padfix import PadFix

__all__ = ["BlobDetector", "BlobSettings", "DETECTORS", "FiducialDetector", "PadFix"]

DETECTORS = {"blob": BlobDetector, "fiducial": FiducialDetector}
