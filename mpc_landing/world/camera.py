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


def render_view(drone: Pose, pad_xy, pad_yaw: float, pad_top: float, lighting,
                noise_std: float, rng: np.random.Generator):
    """The bottom camera's image (BGR) of the pad and floor from the drone's true pose, or
    None outside the heights the renderer models (0.05 .. 5 m above the pad)."""
    from ..vision.render import render

    h = drone.z - pad_top
    if not 0.05 < h < 5.0:
        return None
    # the drone's pose in the pad's frame (the renderer's)
    x, y = world_to_body(pad_yaw, drone.x - pad_xy[0], drone.y - pad_xy[1])
    pose = Pose(x, y, h, drone.roll, drone.pitch, drone.yaw - pad_yaw)
    return render(pose, pad_world=(float(pad_xy[0]), float(pad_xy[1]), pad_yaw),
                  lighting=lighting, noise_std=noise_std, rng=rng)


class RenderedFixes:
    """Rendered bottom-camera frames through the fiducial detector: the same ``fix(t, drone,
    pad_xy, pad_yaw, pad_top)`` as :class:`CameraFixModel` (slow, but every fix comes from
    an image)."""

    def __init__(self, params: FixModelParams, camera: CameraModel, rng: np.random.Generator,
                 noise_std: float = 2.0, lighting=None):
        from ..vision.detect import FiducialDetector
        from ..vision.render import Lighting

        self.params, self.camera = params, camera
        self.detector = FiducialDetector(camera)
        self.rng, self.noise_std = rng, noise_std
        self.lighting = Lighting(**lighting) if lighting else Lighting()

    def fix(self, t, drone: Pose, pad_xy, pad_yaw: float, pad_top: float):
        if not 0.05 < drone.z - pad_top < 5.0:
            return None
        p = self.params
        lost, jitter = self.rng.random(), self.rng.standard_normal()
        img = render_view(drone, pad_xy, pad_yaw, pad_top, self.lighting, self.noise_std,
                          self.rng)
        fix = self.detector.detect(img, t)
        if fix is None or lost < p.dropout:
            return None
        return t + max(0.0, p.latency + p.latency_jitter * jitter), fix


def scenario_fix_params(sc) -> FixModelParams:
    """The camera model's parameters for a scenario (its latency, jitter, outliers, drop-outs
    and frame rate; the calibrated noise and detection range kept)."""
    return replace(FixModelParams(), latency=sc.camera_latency, latency_jitter=sc.camera_jitter,
                   outlier_rate=sc.camera_outliers, dropout=sc.camera_dropout,
                   frame_rate=sc.frame_rate)


class SimCamera:
    """Frames of the world at ``params.frame_rate``; ``fixes(t)`` returns those that arrived.

    ``world`` gives the truth (``camera_pose()``, ``pad``, ``pad_top``, ``on_pad``);
    ``blackout`` is a (from, to) band of heights above the pad (m) with no fixes.
    """

    def __init__(self, world, kind: str, params: FixModelParams, rng: np.random.Generator,
                 blackout=None, lighting=None, camera: CameraModel = AR_DRONE2_BOTTOM):
        if kind == "model":
            self.source = CameraFixModel(params, camera, rng)
        elif kind == "render":  # the detector's own errors, not the model's outliers
            self.source = RenderedFixes(replace(params, outlier_rate=0.0), camera, rng,
                                        lighting=lighting)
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
        pending = self._pending
        ready = tuple([f for a, f in pending if a <= t])
        if len(ready) == len(pending):  # the common case: all that was pending arrived
            self._pending, self._due = [], math.inf
        else:
            self._pending = [p for p in pending if p[0] > t]
            self._due = min(p[0] for p in self._pending)
        return ready
