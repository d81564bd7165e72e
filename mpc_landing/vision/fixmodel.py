"""A fast camera measurement model for long simulations, calibrated on renderer + detector.

Instead of rendering and detecting every frame, :class:`CameraFixModel` draws a pad fix from
the true geometry: the pad centre's pixel (camera model, with the drone's attitude) plus
Gaussian pixel noise ``sigma(h) = a + b h`` (so the error in metres grows faster than the
height), a drop-out probability that depends on the height, rare outliers, a latency, and the
field of view (no fix when the centre is outside the image margin or the height outside the
detector's range).

:func:`calibrate` measures those parameters on rendered frames with the real detectors:
``mpc-landing vision calibrate [--json]``.  The defaults of :class:`FixModelParams` are its
results for the fiducial detector (seed 0, 40 frames per height); see the issue note.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..units import wrap_angle
from .camera import AR_DRONE2_BOTTOM, CameraModel, Pose
from .padfix import PadFix


@dataclass(frozen=True)
class FixModelParams:
    sigma_px_a: float = 0.45  # px, pixel noise std, extrapolated to zero height
    sigma_px_b: float = -0.10  # px per m of height (large markers close up: larger px error)
    dropout_low: float = 0.15  # probability of no fix at min_height
    dropout_high: float = 0.0  # probability of no fix at max_height (linear in between)
    dropout: float = 0.0  # probability a frame is lost on the link, on top of the above
    outlier_rate: float = 0.0  # probability that a fix is an outlier
    outlier_std_px: float = 40.0  # px, spread of an outlier
    latency: float = 0.075  # s, video latency (docs/ardrone.md, tum_ardrone)
    latency_jitter: float = 0.01  # s, std
    frame_rate: float = 15.0  # Hz
    min_height: float = 0.3  # m, below: the markers fill more than the image
    max_height: float = 3.0  # m
    margin_px: float = 20.0  # the centre must be this far inside the image
    yaw_std: float = math.radians(0.5)  # rad

    def __post_init__(self):
        def need(name, ok, what):
            if not ok:
                raise ValueError(f"{name} must be {what}, got {getattr(self, name)!r}")

        for name in ("dropout_low", "dropout_high", "dropout", "outlier_rate"):
            need(name, 0 <= getattr(self, name) <= 1, "a probability in [0, 1]")
        for name, unit in (("outlier_std_px", "px"), ("latency", "s"),
                           ("latency_jitter", "s"), ("margin_px", "px"), ("yaw_std", "rad")):
            v = getattr(self, name)
            need(name, 0 <= v < math.inf, f"finite and >= 0 {unit}")
        need("frame_rate", 0 < self.frame_rate <= 1000, "in (0, 1000] Hz")
        need("min_height", 0 < self.min_height < self.max_height < math.inf,
             "> 0 m and below max_height")
        for h in (self.min_height, self.max_height):
            if not self.sigma_px_a + self.sigma_px_b * h > 0:
                raise ValueError(f"sigma_px_a + sigma_px_b h must be > 0 px over "
                                 f"[min_height, max_height], got {self.sigma_px_a} + "
                                 f"{self.sigma_px_b} x {h}")


@dataclass
class CameraFixModel:
    """Draws delayed, noisy :class:`PadFix` es from the truth."""

    params: FixModelParams
    camera: CameraModel
    rng: np.random.Generator
    _u: list = field(default_factory=list, init=False, repr=False)  # the block's uniforms
    _n: list = field(default_factory=list, init=False, repr=False)  # ... and normals
    _j: int = field(default=0, init=False, repr=False)  # the next frame in the block

    _BLOCK = 256  # frames' numbers drawn per Generator call

    def _frame_numbers(self) -> tuple[float, float, list[float]]:
        """The next frame's 2 uniforms and 6 normals, drawn ahead in blocks of frames (two
        Generator calls per block, not per frame: all the block's uniforms, then its
        normals)."""
        j = self._j
        if j == 0:
            self._u = self.rng.random(2 * self._BLOCK).tolist()
            self._n = self.rng.standard_normal(6 * self._BLOCK).tolist()
        self._j = (j + 1) % self._BLOCK
        u = self._u
        return u[2 * j], u[2 * j + 1], self._n[6 * j:6 * j + 6]

    def fix(self, t: float, drone: Pose, pad_xy, pad_yaw: float, pad_top: float):
        """A fix of the frame taken at ``t``, or None.  ``drone`` is the camera's world pose,
        ``pad_top`` the height of the pad's top (m).  Returns ``(arrival_time, PadFix)``.

        Every frame in view takes the same numbers (2 uniforms: drop-out, outlier; 6 normals:
        pixel noise, outlier offset, yaw, latency), whatever its fate.
        """
        p, cam = self.params, self.camera
        h = drone.z - pad_top
        if not p.min_height <= h <= p.max_height:
            return None
        px = cam.ground_point_to_pixel(pad_xy[0], pad_xy[1], drone, pad_top)
        if (px is None or not p.margin_px <= px[0] <= cam.width - 1 - p.margin_px
                or not p.margin_px <= px[1] <= cam.height - 1 - p.margin_px):
            return None
        drop, outlier, n = self._frame_numbers()
        frac = (h - p.min_height) / (p.max_height - p.min_height)
        p_miss = p.dropout_low + frac * (p.dropout_high - p.dropout_low)
        if drop < p_miss + p.dropout * (1.0 - p_miss):  # not detected, or lost on the link
            return None
        sigma = p.sigma_px_a + p.sigma_px_b * h
        cu, cv = px[0] + sigma * n[0], px[1] + sigma * n[1]
        if outlier < p.outlier_rate:
            cu, cv = cu + p.outlier_std_px * n[2], cv + p.outlier_std_px * n[3]
        yaw = wrap_angle(pad_yaw - drone.yaw + p.yaw_std * n[4])
        var = sigma ** 2
        fix = PadFix(t, (cu, cv), yaw, ((var, 0.0), (0.0, var)), p.yaw_std ** 2, ("model",),
                     "model")
        arrival = t + max(0.0, p.latency + p.latency_jitter * n[5])
        return arrival, fix


def calibrate(detector: str = "fiducial", per_height: int = 40,
              heights=(0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0), seed: int = 0,
              camera: CameraModel = AR_DRONE2_BOTTOM) -> dict:
    """Render ``per_height`` frames per height (random offsets inside the view, attitude up to
    5 deg, any yaw, sensor noise 2 grey levels, slight blur) and measure the detector.

    Returns per height the detection rate, RMS and 99th-percentile pixel error, the outlier
    rate (> 5 px), and the fitted ``sigma_px = a + b h``.
    """
    from .detect import DETECTORS
    from .render import RenderSettings, render, true_center_px

    rng = np.random.default_rng(seed)
    settings = RenderSettings(camera=camera)
    rows = []
    for h in heights:
        det = DETECTORS[detector](camera)
        errs, found = [], 0
        hx, hy = camera.half_fov
        for _ in range(per_height):
            pose = Pose(rng.uniform(-0.5, 0.5) * h * math.tan(hy), rng.uniform(-0.5, 0.5) * h *
                        math.tan(hy), h, rng.uniform(-0.087, 0.087), rng.uniform(-0.087, 0.087),
                        rng.uniform(-math.pi, math.pi))
            img = render(pose, settings, noise_std=2.0, blur_sigma=0.5, rng=rng)
            if hasattr(det, "reset"):
                det.reset()
            f = det.detect(img)
            if f is not None:
                found += 1
                errs.append(float(np.linalg.norm(f.center_px - true_center_px(pose, camera))))
        e = np.array(errs) if errs else np.array([np.nan])
        rows.append({"height_m": h, "detection_rate": found / per_height,
                     "rms_px": float(np.sqrt(np.mean(e ** 2))),
                     "p99_px": float(np.percentile(e, 99)),
                     "outlier_rate": float(np.mean(e > 5.0)) if errs else math.nan})
    good = [r for r in rows if np.isfinite(r["rms_px"])]
    hs = np.array([r["height_m"] for r in good])
    # per-axis sigma from the 2-D RMS: rms^2 = 2 sigma^2
    sig = np.array([r["rms_px"] for r in good]) / math.sqrt(2.0)
    b, a = np.polyfit(hs, sig, 1)
    return {"detector": detector, "frames_per_height": per_height, "seed": seed,
            "heights": rows, "sigma_px_a": float(a), "sigma_px_b": float(b)}
