"""Synthetic bottom-camera images of the heliport over a textured floor.

The scene is two planes: the pad's top (z = 0 in the pad frame) and the floor ``pad_height``
below it.  Each is a texture warped into the image by its exact plane homography
``H = K R_cw [e1, e2, z_plane e3 - c]``, composited, then distorted with the camera's
plumb-bob model (a remap), lit, blurred, noised and occluded.  Deterministic for a seed.

The pad (:class:`PadLayout`) carries both marker families:

* a thesis-style coloured pattern: four coloured discs on the diagonals (each colour names its
  corner, so the yaw is known) and a magenta ring around the centre for close range;
* a nested ArUco layout (``DICT_4X4_50``): a small marker in the centre (visible down to
  touchdown) and four larger ones on the axes (visible from 3 m), each on a white quiet zone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from ..heliport.workspace import PAD_HEIGHT
from .camera import AR_DRONE2_BOTTOM, CameraModel, Pose

# BGR colours of the pattern
COLOURS = {"red": (30, 30, 210), "green": (40, 170, 30), "blue": (200, 60, 20),
           "yellow": (30, 200, 220), "magenta": (190, 40, 190)}


@dataclass(frozen=True)
class Marker:
    id: int
    center: tuple[float, float]  # m, pad frame
    size: float  # m, side of the black square


@dataclass(frozen=True)
class Disc:
    colour: str
    center: tuple[float, float]  # m
    radius: float  # m


@dataclass(frozen=True)
class PadLayout:
    """Geometry of the heliport's top, pad frame (x forward, y left, m)."""

    size: float = 0.70  # m, side of the (black, matte) square base
    markers: tuple[Marker, ...] = (
        Marker(0, (0.0, 0.0), 0.04), Marker(1, (0.22, 0.0), 0.14),
        Marker(2, (0.0, 0.22), 0.14), Marker(3, (-0.22, 0.0), 0.14),
        Marker(4, (0.0, -0.22), 0.14))
    discs: tuple[Disc, ...] = (
        Disc("red", (0.25, 0.25), 0.045), Disc("green", (-0.25, 0.25), 0.045),
        Disc("blue", (-0.25, -0.25), 0.045), Disc("yellow", (0.25, -0.25), 0.045))
    ring: tuple[float, float] = (0.040, 0.050)  # m, inner and outer radius of the magenta ring
    dictionary: int = cv2.aruco.DICT_4X4_50

    def marker_corners(self, m: Marker) -> np.ndarray:
        """(4, 2) pad-frame corners in ArUco order (top-left, top-right, bottom-right,
        bottom-left of the marker image, the image drawn with its top towards +x)."""
        cx, cy = m.center
        h = m.size / 2
        # image top -> +x (forward), image right -> -y (right)
        return np.array([[cx + h, cy + h], [cx + h, cy - h], [cx - h, cy - h], [cx - h, cy + h]])


@dataclass(frozen=True)
class Lighting:
    """Photometric changes: ``out = gain * 255 (in/255)^gamma + offset``."""

    gain: float = 1.0
    offset: float = 0.0  # grey levels
    gamma: float = 1.0


@dataclass(frozen=True)
class RenderSettings:
    camera: CameraModel = AR_DRONE2_BOTTOM
    layout: PadLayout = field(default_factory=PadLayout)
    pad_height: float = PAD_HEIGHT  # m, pad top above the floor (the robot)
    floor_seed: int = 0
    pad_resolution: float = 0.0005  # m per texture pixel
    floor_resolution: float = 0.005  # m per texture pixel
    floor_extent: float = 6.0  # m, half side of the floor texture


@lru_cache(maxsize=8)
def pad_texture(layout: PadLayout, res: float):
    """BGR texture of the pad and the pad-frame -> texture affine map."""
    n = int(round(layout.size / res))
    img = np.full((n, n, 3), 18, np.uint8)  # matte black paint

    def px(x, y):  # pad (x fwd, y left) -> texture (col, row): col <- -y, row <- -x
        return (int(round((layout.size / 2 - y) / res)), int(round((layout.size / 2 - x) / res)))

    dic = cv2.aruco.getPredefinedDictionary(layout.dictionary)
    for m in layout.markers:
        side = int(round(m.size / res))
        quiet = int(round(m.size / 6 / res))  # one cell of white border
        c, r = px(*m.center)
        img[r - side // 2 - quiet:r + side // 2 + quiet, c - side // 2 - quiet:c + side // 2 + quiet] = 235
        mk = cv2.aruco.generateImageMarker(dic, m.id, side)
        img[r - side // 2:r - side // 2 + side, c - side // 2:c - side // 2 + side] = \
            np.where(mk[..., None] > 127, 235, 12)
    for d in layout.discs:
        cv2.circle(img, px(*d.center), int(round(d.radius / res)), COLOURS[d.colour], -1,
                   cv2.LINE_AA)
    ri, ro = layout.ring
    c = px(0.0, 0.0)
    cv2.circle(img, c, int(round((ri + ro) / 2 / res)), COLOURS["magenta"],
               int(round((ro - ri) / res)), cv2.LINE_AA)
    # texture (col, row, 1) -> pad (x, y, 1)
    T = np.array([[0.0, -res, layout.size / 2], [-res, 0.0, layout.size / 2], [0.0, 0.0, 1.0]])
    return img, T


@lru_cache(maxsize=8)
def floor_texture(seed: int, res: float, extent: float):
    """A seeded floor: low-frequency grey noise, tiles, scuffs and dull coloured patches (the
    distractors a colour detector must reject).  World (x, y) -> texture via the affine."""
    rng = np.random.default_rng(seed)
    n = int(round(2 * extent / res))
    base = rng.normal(0, 1, (n // 32 + 1, n // 32 + 1)).astype(np.float32)
    base = cv2.resize(base, (n, n), interpolation=cv2.INTER_CUBIC)
    grey = np.clip(120 + 25 * base, 0, 255).astype(np.uint8)
    img = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
    tile = int(round(0.5 / res))
    img[::tile, :] = 70
    img[:, ::tile] = 70
    for _ in range(400):  # scuffs
        p = tuple(int(v) for v in rng.integers(0, n, 2))
        q = (p[0] + int(rng.integers(-60, 60)), p[1] + int(rng.integers(-60, 60)))
        cv2.line(img, p, q, (int(rng.integers(60, 180)),) * 3, int(rng.integers(1, 4)))
    # dull and darker than the floor: below a colour detector's brightness threshold in
    # normal light, above a stale one after the light brightens
    dull = [(40, 40, 85), (40, 80, 40), (85, 55, 40), (40, 80, 88), (80, 35, 80)]
    for _ in range(150):  # dull coloured patches (boxes, tape, cables)
        p = tuple(int(v) for v in rng.integers(0, n, 2))
        r = int(rng.integers(8, 40))
        cv2.circle(img, p, r, dull[int(rng.integers(0, len(dull)))], -1)
    T = np.array([[res, 0.0, -extent], [0.0, -res, extent], [0.0, 0.0, 1.0]])
    return img, T


@lru_cache(maxsize=4)
def _distortion_maps(camera: CameraModel):
    """For every distorted output pixel, where it is in the ideal pinhole image."""
    u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64),
                       np.arange(camera.height, dtype=np.float64))
    xn = camera.pixel_to_normalized(np.column_stack([u.ravel(), v.ravel()]))
    mx = (camera.fx * xn[:, 0] + camera.cx).reshape(u.shape).astype(np.float32)
    my = (camera.fy * xn[:, 1] + camera.cy).reshape(u.shape).astype(np.float32)
    return mx, my


def _plane_homography(camera: CameraModel, pose: Pose, plane_z: float) -> np.ndarray:
    R_cw = pose.R_wc.T
    c = pose.position
    A = np.array([[1.0, 0.0, -c[0]], [0.0, 1.0, -c[1]], [0.0, 0.0, plane_z - c[2]]])
    return camera.K @ R_cw @ A


@lru_cache(maxsize=16)
def _lighting_table(lighting: Lighting) -> np.ndarray:
    levels = np.arange(256, dtype=np.float32)
    return lighting.gain * 255.0 * (levels / 255.0) ** lighting.gamma + lighting.offset


def render(pose: Pose, settings: RenderSettings = RenderSettings(), *,
           pad_world: tuple[float, float, float] = (0.0, 0.0, 0.0), with_pad: bool = True,
           lighting: Lighting = Lighting(), blur_sigma: float = 0.0, noise_std: float = 0.0,
           occlusions: tuple[tuple[float, float, float, float], ...] = (),
           rng: np.random.Generator | None = None) -> np.ndarray:
    """Render the bottom-camera image (BGR uint8) for the drone ``pose`` in the pad frame.

    ``pose.z`` is the camera height above the pad's top.  ``pad_world`` = (x, y, yaw) of the
    pad on the floor (the floor texture moves under a driving robot).  ``occlusions`` are
    rectangles (u0, v0, u1, v1) in image fractions painted dark.  ``rng`` drives the noise.
    """
    cam = settings.camera
    if pose.z <= 0.02:
        raise ValueError(f"pose: camera height above the pad must be > 0.02 m, got {pose.z}")
    size = (cam.width, cam.height)
    # Floor: world (x, y) -> pad frame is the inverse of the pad's pose.
    fx, fy, fyaw = pad_world
    c, s = math.cos(fyaw), math.sin(fyaw)
    world_to_pad = np.array([[c, s, -(c * fx + s * fy)], [-s, c, s * fx - c * fy], [0, 0, 1]])
    ftex, fT = floor_texture(settings.floor_seed, settings.floor_resolution,
                             settings.floor_extent)
    Hf = _plane_homography(cam, pose, -settings.pad_height) @ world_to_pad @ fT
    img = cv2.warpPerspective(ftex, Hf, size, flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=(90, 90, 90))
    if with_pad:
        ptex, pT = pad_texture(settings.layout, settings.pad_resolution)
        Hp = _plane_homography(cam, pose, 0.0) @ pT
        pad = cv2.warpPerspective(ptex, Hp, size, flags=cv2.INTER_AREA
                                  if pose.z > 1.0 else cv2.INTER_LINEAR)
        mask = cv2.warpPerspective(np.full(ptex.shape[:2], 255, np.uint8), Hp, size,
                                   flags=cv2.INTER_LINEAR)
        x0, y0, w, h = cv2.boundingRect(mask)  # (outside it the blend is the floor, exactly)
        if w and h:
            win = np.s_[y0:y0 + h, x0:x0 + w]
            a = (mask[win].astype(np.float32) / 255.0)[..., None]
            img[win] = (a * pad[win] + (1 - a) * img[win]).astype(np.uint8)
    mx, my = _distortion_maps(cam)
    img = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    if lighting != Lighting():  # (per grey level, a table: the same float32 values)
        out = _lighting_table(lighting)[img]
    else:
        out = img.astype(np.float32)
    for (u0, v0, u1, v1) in occlusions:
        out[int(v0 * cam.height):int(v1 * cam.height), int(u0 * cam.width):int(u1 * cam.width)] *= 0.15
    if blur_sigma > 0:
        out = cv2.GaussianBlur(out, (0, 0), blur_sigma)
    if noise_std > 0:
        rng = rng if rng is not None else np.random.default_rng(0)
        # (standard_normal x std: rng.normal(0, std)'s numbers bit for bit, without its
        # per-element loop)
        out = out + (rng.standard_normal(out.shape) * noise_std).astype(np.float32)
    return np.clip(out, 0, 255).astype(np.uint8)


def true_center_px(pose: Pose, camera: CameraModel = AR_DRONE2_BOTTOM) -> np.ndarray:
    """Where the pad's centre projects (the reference for the detectors' accuracy)."""
    px, front = camera.ground_to_pixel([[0.0, 0.0]], pose)
    return px[0] if front[0] else np.array([np.nan, np.nan])
