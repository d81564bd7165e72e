"""The simulated bottom camera: frames at the frame rate from the truth, each turned into a
pad fix by the calibrated measurement model or by rendering the frame and running the
fiducial detector; the fixes arrive late (video latency), as a live camera's do."""

from __future__ import annotations

import math

from dataclasses import replace

import numpy as np

from ..units import world_to_body
from ..vision.camera import AR_DRONE2_BOTTOM, CameraModel, Pose
from ..vision.fixmodel import CameraFixModel, FixModelParams

CAMERAS = ("model", "render")


class RenderedFixes:
    """Rendered bottom-camera frames through the fiducial detector: the same ``fix(t, drone,
    pad_xy, pad_yaw, pad_top)`` as :class:`CameraFixModel` (slow, but every fix comes from
    an image)."""

    def __init__(self, params: FixModelParams, camera: CameraModel, rng: np.random.Generator,
                 noise_std: float = 2.0):
        from ..vision.detect import FiducialDetector

        self.params, self.camera = params, camera
        self.detector = FiducialDetector(camera)
        self.rng, self.noise_std = rng, noise_std

    def fix(self, t, drone: Pose, pad_xy, pad_yaw: float, pad_top: float):
        from ..vision.render import render

        h = drone.z - pad_top
        if not 0.05 < h < 5.0:
            return None
        # the drone's pose in the pad's frame (the renderer's)
        x, y = world_to_body(pad_yaw, drone.x - pad_xy[0], drone.y - pad_xy[1])
        pose = Pose(x, y, h, drone.roll, drone.pitch, drone.yaw - pad_yaw)
        img = render(pose, pad_world=(float(pad_xy[0]), float(pad_xy[1]), pad_yaw),
                     noise_std=self.noise_std, rng=self.rng)
        fix = self.detector.detect(img, t)
        return None if fix is None else (t + self.params.latency, fix)


class SimCamera:
    """Frames of the world at ``params.frame_rate``; ``fixes(t)`` returns those that arrived.

    ``world`` gives the truth (``camera_pose()``, ``pad``, ``pad_top``, ``on_pad``);
    ``blackout`` is a (from, to) band of heights above the pad (m) with no fixes.
    """

    def __init__(self, world, kind: str, latency: float, outliers: float,
                 rng: np.random.Generator, blackout=None, camera: CameraModel = AR_DRONE2_BOTTOM):
        if kind == "model":
            self.source = CameraFixModel(replace(FixModelParams(), latency=latency,
                                                 outlier_rate=outliers), camera, rng)
        elif kind == "render":
            self.source = RenderedFixes(replace(FixModelParams(), latency=latency), camera, rng)
        else:
            raise ValueError(f"camera: one of {', '.join(CAMERAS)}, got {kind!r}")
        self.world, self.blackout = world, blackout
        self._period = 1.0 / self.source.params.frame_rate
        self._next = 0.0
        self._pending: list = []  # (arrival time, PadFix)
        self._due = math.inf  # the earliest arrival pending

    def fixes(self, t: float) -> tuple:
        w = self.world
        if t >= self._next - 1e-9 and not w.on_pad:
            self._next += self._period
            drone = w.camera_pose()
            h = drone.z - w.pad_top
            b = self.blackout
            fx = None if b is not None and b[0] >= h >= b[1] else self.source.fix(
                t, drone, w.pad.position, w.pad.yaw, w.pad_top)
            if fx is not None:
                self._pending.append(fx)
                self._due = min(self._due, fx[0])
        if t < self._due:
            return ()
        ready = tuple(f for a, f in self._pending if a <= t)
        self._pending = [p for p in self._pending if p[0] > t]
        self._due = min((p[0] for p in self._pending), default=math.inf)
        return ready
