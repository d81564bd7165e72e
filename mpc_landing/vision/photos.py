"""The real-photograph test set (issue 31): the pad composited into photographs that
scikit-image ships (CC0 or public domain, see :data:`PHOTOS`), through OpenCV's camera model
(``cv2.projectPoints``, ``cv2.undistortPoints``; not this package's camera code), with the
lighting, shading, colour cast, motion blur, sensor noise and JPEG a landing meets.

The photograph is the floor ``PAD_HEIGHT`` below the pad's top, tiled by reflection; the pad
and the clutter are textures on their planes.  Each plane is warped into a pinhole image at
twice the resolution by the homography of four of its points projected by OpenCV, then the
lens distortion is applied by a remap from OpenCV's own inverse, and the image is averaged
down to the camera's size (so edges are anti-aliased as a sensor's are).

Frame kinds (:func:`photo_set`): ``full`` (the whole pad in view, 1.45-3 m), ``close``
(0.3-1.45 m, the ring in view), ``none`` (no pad), ``clutter`` (no pad; pad-like things: discs
of the pad's colours, an orange disc, a purple ring-like logo, a red box) and ``clutter_pad``
(the pad with that clutter beside it).  Deterministic for a seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from ..heliport.workspace import PAD_HEIGHT
from .camera import AR_DRONE2_BOTTOM, CameraModel
from .render import COLOURS, PadLayout, pad_texture


@dataclass(frozen=True)
class Photo:
    name: str  # scikit-image's ``skimage.data`` loader
    metres_per_px: float  # its scale on the floor
    tint: tuple[float, float, float] | None  # BGR gains of a grey photograph's natural colour
    source: str  # where it comes from and its licence


PHOTOS = (
    Photo("brick", 0.003, (0.62, 0.78, 1.10),
          "CC0Textures Bricks25 (scikit-image data.brick), CC0; terracotta tint"),
    Photo("gravel", 0.0015, (0.88, 0.95, 1.02),
          "CC0Textures Gravel04 (scikit-image data.gravel), CC0; stone tint"),
    Photo("grass", 0.0015, (0.55, 0.95, 0.75),
          "linolafett, Grass 01, DeviantArt (scikit-image data.grass), CC0; green tint"),
    Photo("coffee", 0.001,  None,
          "Rachel Michetti, a coffee cup on a wooden table (scikit-image data.coffee), CC0"),
    Photo("chelsea", 0.0012, None,
          "Stefan van der Walt, Chelsea the cat (scikit-image data.chelsea), CC0"),
    Photo("astronaut", 0.0012, None,
          "NASA, Eileen Collins (scikit-image data.astronaut), public domain"),
    Photo("rocket", 0.003, None,
          "SpaceX, the DSCOVR launch (scikit-image data.rocket), public domain"),
)
KINDS = ("full", "close", "none", "clutter", "clutter_pad")

# Optical axes in body (REP-103 FLU) axes, as columns: image right = -y, image down = -x,
# the optical axis = -z (the camera looks down; image top = the drone's front).
_R_BODY_OPTICAL = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_SS = 2  # supersampling factor


@dataclass(frozen=True)
class Frame:
    kind: str
    photo: str
    image: np.ndarray  # BGR uint8
    pad_in_view: bool
    centre_px: np.ndarray | None  # the pad centre's true pixel (OpenCV's projection)
    yaw: float | None  # the pad's yaw relative to the drone (rad): pad yaw - drone yaw
    height: float  # camera height above the pad's top (m)


def _load(name: str) -> np.ndarray:
    try:
        import skimage.data
    except ImportError as e:  # the test set's one optional dependency
        raise RuntimeError("the real-photograph set needs scikit-image "
                           "(pip install 'mpc-landing[photos]')") from e
    img = getattr(skimage.data, name)()
    if img.ndim == 2:
        return img
    return cv2.cvtColor(img[..., :3], cv2.COLOR_RGB2BGR)


@lru_cache(maxsize=16)
def floor_image(photo: Photo, level: int = 0) -> np.ndarray:
    """The photograph in BGR (a grey one with its tint), ``level`` pyramid steps down."""
    img = _load(photo.name)
    if img.ndim == 2:
        img = np.clip(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR).astype(np.float32)
                      * np.array(photo.tint, np.float32), 0, 255).astype(np.uint8)
    for _ in range(level):
        img = cv2.pyrDown(img)
    return img


@lru_cache(maxsize=4)
def _distortion_map(camera: CameraModel):
    """Per pixel of the supersampled distorted image, its place in the supersampled pinhole
    image (OpenCV's iterative inverse of the plumb-bob model)."""
    W, H = camera.width * _SS, camera.height * _SS
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    # supersampled pixel p has its centre at camera pixel (p + 0.5) / SS - 0.5
    pts = np.stack([(u + 0.5) / _SS - 0.5, (v + 0.5) / _SS - 0.5], -1).reshape(-1, 1, 2)
    K = _K(camera)
    xn = cv2.undistortPoints(pts, K, np.array(camera.dist), None, None, None,
                             (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12))
    xn = xn.reshape(H, W, 2)
    mx = (_SS * (camera.fx * xn[..., 0] + camera.cx + 0.5) - 0.5).astype(np.float32)
    my = (_SS * (camera.fy * xn[..., 1] + camera.cy + 0.5) - 0.5).astype(np.float32)
    return mx, my


def _K(camera: CameraModel) -> np.ndarray:
    return np.array([[camera.fx, 0.0, camera.cx], [0.0, camera.fy, camera.cy], [0, 0, 1.0]])


def _K_super(camera: CameraModel) -> np.ndarray:
    s = _SS
    return np.array([[s * camera.fx, 0.0, s * (camera.cx + 0.5) - 0.5],
                     [0.0, s * camera.fy, s * (camera.cy + 0.5) - 0.5], [0, 0, 1.0]])


class _View:
    """The camera's extrinsics for OpenCV: world (x fwd, y left, z up; the pad's top z = 0)."""

    def __init__(self, x, y, h, roll, pitch, yaw):
        R_wb = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
        R_cw = (R_wb @ _R_BODY_OPTICAL).T
        self.rvec = cv2.Rodrigues(R_cw)[0]
        self.tvec = -R_cw @ np.array([x, y, h])
        self.ground = np.array([x, y])

    def project(self, pts_world: np.ndarray, K, dist=None) -> np.ndarray:
        out, _ = cv2.projectPoints(np.asarray(pts_world, np.float64).reshape(-1, 1, 3),
                                   self.rvec, self.tvec, K,
                                   None if dist is None else np.array(dist))
        return out.reshape(-1, 2)

    def plane_homography(self, z: float, K, around: np.ndarray) -> np.ndarray:
        """Plane (x, y) at height z -> supersampled pinhole pixels, from four points of the
        plane near ``around`` projected by OpenCV."""
        sq = around + 0.15 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
        px = self.project(np.column_stack([sq, np.full(4, z)]), K)
        return cv2.getPerspectiveTransform(sq.astype(np.float32), px.astype(np.float32))


def _pad_level(footprint: float) -> float:
    """The pad texture's resolution for a supersampled pixel's footprint (m)."""
    for res in (0.002, 0.001):
        if footprint >= res:
            return res
    return 0.0005


def _clutter(rng: np.random.Generator, near: np.ndarray, avoid: np.ndarray | None,
             reach: float, n: int):
    """Pad-like things on the floor within ``reach`` of ``near``, outside the pad's square
    ``avoid`` (its centre) when the pad is there: (shape, centre, size, angle, BGR)."""
    kinds = ("disc", "disc", "orange", "logo", "box")
    things = []
    for _ in range(50 * n):
        if len(things) == n:
            break
        c = near + rng.uniform(-reach, reach, 2)
        if avoid is not None and np.max(np.abs(c - avoid)) < 0.55:
            continue
        kind = kinds[int(rng.integers(len(kinds)))]
        if kind == "disc":
            colour = COLOURS[("red", "green", "blue", "yellow")[int(rng.integers(4))]]
            things.append(("disc", c, 0.045, 0.0, colour))
        elif kind == "orange":
            things.append(("disc", c, rng.uniform(0.035, 0.06), 0.0, (20, 110, 235)))
        elif kind == "logo":
            things.append(("logo", c, rng.uniform(0.05, 0.12), 0.0, (160, 40, 150)))
        else:
            things.append(("box", c, rng.uniform(0.05, 0.12), rng.uniform(0, math.pi),
                           (30, 30, 200)))
    return things


def _draw_clutter(things, origin: np.ndarray, res: float, size: int) -> np.ndarray:
    """The clutter as a BGRA texture of ``size`` px at ``res`` m/px, its centre at
    ``origin`` (x fwd, y left): texture col = -y, row = -x."""
    tex = np.zeros((size, size, 4), np.uint8)

    def px(p):
        return (int(round(size / 2 - (p[1] - origin[1]) / res)),
                int(round(size / 2 - (p[0] - origin[0]) / res)))

    for shape, c, r, angle, colour in things:
        col = (*colour, 255)
        rp = max(int(round(r / res)), 2)
        if shape == "disc":
            cv2.circle(tex, px(c), rp, col, -1, cv2.LINE_AA)
        elif shape == "logo":  # a purple ring with a white centre and a word across it
            cv2.circle(tex, px(c), rp, col, -1, cv2.LINE_AA)
            cv2.circle(tex, px(c), int(0.55 * rp), (235, 235, 235, 255), -1, cv2.LINE_AA)
            cv2.putText(tex, "LOGO", (px(c)[0] - rp // 2, px(c)[1] + rp // 8),
                        cv2.FONT_HERSHEY_SIMPLEX, rp / 60, col, max(rp // 25, 1), cv2.LINE_AA)
        else:  # a red box, 1 x 2.5
            box = cv2.boxPoints(((float(px(c)[0]), float(px(c)[1])), (rp, 2.5 * rp),
                                 math.degrees(angle)))
            cv2.fillConvexPoly(tex, box.astype(np.int32), col, cv2.LINE_AA)
    return tex


def _warp(src, H, size, border=cv2.BORDER_CONSTANT):
    return cv2.warpPerspective(src, H, size, flags=cv2.INTER_LINEAR, borderMode=border)


@lru_cache(maxsize=4)
def _opaque(shape) -> np.ndarray:
    """A texture's coverage: all of it."""
    return np.full(shape, 255, np.uint8)


def _over(back: np.ndarray, front: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """``front`` over ``back`` (uint8 BGR) with the coverage ``alpha`` (uint8)."""
    a = alpha.astype(np.float32) * (1.0 / 255.0)
    return cv2.blendLinear(front, back, a, 1.0 - a)


def compose(photo: Photo, *, x: float, y: float, h: float, roll: float, pitch: float,
            yaw: float, pad: tuple[float, float, float] | None, clutter=(),
            camera: CameraModel = AR_DRONE2_BOTTOM, layout: PadLayout = PadLayout(),
            pad_height: float = PAD_HEIGHT) -> np.ndarray:
    """The camera's image (BGR uint8, before the photometric effects) of the floor photo,
    the clutter on the floor and the pad (x, y, yaw) with its top at z = 0, the camera at
    (x, y, h) with the REP-103 attitude."""
    view = _View(x, y, h, roll, pitch, yaw)
    K2 = _K_super(camera)
    size = (camera.width * _SS, camera.height * _SS)
    # the floor, the photograph tiled by reflection, at the pyramid level of the footprint
    floor_z = -pad_height
    footprint = (h - floor_z) / (_SS * camera.fx)
    level = max(0, int(math.floor(math.log2(max(footprint / photo.metres_per_px, 1.0)))))
    tex = floor_image(photo, level)
    m = photo.metres_per_px * 2 ** level
    A = np.array([[m, 0.0, 0.0], [0.0, -m, 0.0], [0.0, 0.0, 1.0]])  # photo px -> floor (x, y)
    Hf = view.plane_homography(floor_z, K2, view.ground)
    img = _warp(tex, Hf @ A, size, cv2.BORDER_REFLECT_101)
    if clutter:
        res = 0.002
        n = 1600
        origin = view.ground
        ctex = _draw_clutter(clutter, origin, res, n)
        # texture (col, row) -> (x, y): x = ox + (n/2 - row) res, y = oy + (n/2 - col) res
        Ac = np.array([[0.0, -res, origin[0] + n / 2 * res],
                       [-res, 0.0, origin[1] + n / 2 * res], [0.0, 0.0, 1.0]])
        c = _warp(ctex, Hf @ Ac, size)
        img = _over(img, c[..., :3], c[..., 3])
    if pad is not None:
        px_, py_, pyaw = pad
        res = _pad_level(h / (_SS * camera.fx))
        ptex, T = pad_texture(layout, res)  # texture -> pad frame
        cz, sz = math.cos(pyaw), math.sin(pyaw)
        P = np.array([[cz, -sz, px_], [sz, cz, py_], [0.0, 0.0, 1.0]])  # pad -> world
        Hp = view.plane_homography(0.0, K2, np.array([px_, py_])) @ P @ T
        img = _over(img, _warp(ptex, Hp, size), _warp(_opaque(ptex.shape[:2]), Hp, size))
    mx, my = _distortion_map(camera)
    img = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return cv2.resize(img, (camera.width, camera.height), interpolation=cv2.INTER_AREA)


@dataclass(frozen=True)
class Light:
    """A landing's light and sensor (see :func:`photometric`)."""

    gain: float
    gamma: float
    offset: float
    cast: tuple[float, float, float]  # BGR gains
    vignette: float
    shadow: float  # depth of a soft shadow edge
    shadow_angle: float
    shadow_width: float  # px
    shadow_shift: float
    blur: float  # px, motion blur length
    blur_angle: float
    noise: float  # grey levels, std
    jpeg: int  # quality

    @classmethod
    def draw(cls, rng: np.random.Generator) -> "Light":
        return cls(rng.uniform(0.6, 1.4), rng.uniform(0.7, 1.4), rng.uniform(-10, 10),
                   (rng.uniform(0.85, 1.15), 1.0, rng.uniform(0.85, 1.15)),
                   rng.uniform(0.0, 0.35), rng.uniform(0.0, 0.35), rng.uniform(0, 2 * math.pi),
                   rng.uniform(20, 120), rng.uniform(-3, 3), rng.uniform(0.0, 5.0),
                   rng.uniform(0, math.pi), rng.uniform(1.0, 5.0), int(rng.integers(40, 96)))


def photometric(img: np.ndarray, light: Light, rng: np.random.Generator) -> np.ndarray:
    """The light and the sensor: gain, gamma and offset; a white-balance cast; shading
    (vignetting and a soft shadow edge); motion blur; sensor noise (``rng``); JPEG."""
    hgt, wid = img.shape[:2]
    L = light
    lut = L.gain * 255.0 * (np.arange(256) / 255.0) ** L.gamma + L.offset
    # the tone curve and the cast, a float table per channel
    out = np.stack([(lut * L.cast[c]).astype(np.float32)[img[..., c]] for c in range(3)], -1)
    # shading at a quarter of the size (it is smooth), then resized
    v, u = np.mgrid[0:hgt:4, 0:wid:4].astype(np.float32)
    r2 = ((u - wid / 2) ** 2 + (v - hgt / 2) ** 2) / (wid / 2) ** 2
    s = ((u - wid / 2) * math.cos(L.shadow_angle) + (v - hgt / 2) * math.sin(L.shadow_angle)
         ) / L.shadow_width
    shade = (1.0 - L.vignette * r2) * (1.0 - L.shadow / (1.0 + np.exp(-s - L.shadow_shift)))
    shade = cv2.resize(shade.astype(np.float32), (wid, hgt), interpolation=cv2.INTER_LINEAR)
    out = out * shade[..., None]
    if L.blur >= 1.0:
        k = int(math.ceil(L.blur)) | 1
        kernel = np.zeros((k, k), np.float32)
        d = np.array([math.cos(L.blur_angle), math.sin(L.blur_angle)]) * L.blur / 2
        cv2.line(kernel, tuple(int(round(k / 2 - 0.5 + e)) for e in -d),
                 tuple(int(round(k / 2 - 0.5 + e)) for e in d), 1.0, 1, cv2.LINE_AA)
        out = cv2.filter2D(out, -1, kernel / kernel.sum())
    out = out + L.noise * rng.standard_normal(out.shape, dtype=np.float32)
    out = np.clip(out, 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, L.jpeg])
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)


def _truth(view_args, pad, camera, layout):
    """OpenCV's pixels of the pad's centre and of its four corners."""
    view = _View(*view_args)
    px_, py_, pyaw = pad
    cz, sz = math.cos(pyaw), math.sin(pyaw)
    half = layout.size / 2
    corners = np.array([[px_ + cz * a - sz * b, py_ + sz * a + cz * b, 0.0]
                        for a, b in ((half, half), (half, -half), (-half, -half),
                                     (-half, half))])
    centre = view.project(np.array([[px_, py_, 0.0]]), _K(camera), camera.dist)[0]
    return centre, view.project(corners, _K(camera), camera.dist)


def _inside(px: np.ndarray, camera: CameraModel, margin: float) -> bool:
    return bool(np.all((px[:, 0] >= margin) & (px[:, 0] <= camera.width - 1 - margin)
                       & (px[:, 1] >= margin) & (px[:, 1] <= camera.height - 1 - margin)))


def frame(kind: str, rng: np.random.Generator, camera: CameraModel = AR_DRONE2_BOTTOM,
          layout: PadLayout = PadLayout(), photo: Photo | None = None) -> Frame:
    """One frame of ``kind`` (see the module's docstring), its pose drawn from ``rng``."""
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    photo = photo or PHOTOS[int(rng.integers(len(PHOTOS)))]
    lo, hi = {"full": (1.45, 3.0), "close": (0.3, 1.45), "none": (0.3, 3.0),
              "clutter": (0.5, 2.5), "clutter_pad": (1.45, 3.0)}[kind]
    with_pad = kind in ("full", "close", "clutter_pad")
    for _ in range(1000):  # a pose that shows what the kind needs (rejection sampling)
        h = rng.uniform(lo, hi)
        tilt = 0.2  # rad (11.5 deg): a landing's tilt limit is 12 deg
        roll, pitch = rng.uniform(-tilt, tilt, 2)
        yaw, pad_yaw = rng.uniform(-math.pi, math.pi, 2)
        reach = 0.6 * h
        x, y = rng.uniform(-reach, reach, 2)
        pad = (0.0, 0.0, pad_yaw)
        args = (x, y, h, roll, pitch, yaw)
        if not with_pad:
            pad = (x + 50.0, y + 50.0, pad_yaw)  # far out of view
            break
        centre, corners = _truth(args, pad, camera, layout)
        if kind == "close":
            r_ring = layout.ring[1] * camera.fx / h
            ok = _inside(centre[None], camera, r_ring + 4.0)
        else:
            ok = _inside(corners, camera, 2.0)
        if ok:
            break
    else:
        raise RuntimeError(f"no pose found for a {kind} frame")
    things = ()
    if kind.startswith("clutter"):
        things = _clutter(rng, np.array([x, y]), np.array(pad[:2]) if with_pad else None,
                          0.7 * h, int(rng.integers(3, 7)))
    img = compose(photo, x=x, y=y, h=h, roll=roll, pitch=pitch, yaw=yaw,
                  pad=pad if with_pad else None, clutter=things, camera=camera,
                  layout=layout)
    img = photometric(img, Light.draw(rng), rng)
    if not with_pad:
        return Frame(kind, photo.name, img, False, None, None, h)
    rel = (pad_yaw - yaw + math.pi) % (2 * math.pi) - math.pi
    return Frame(kind, photo.name, img, True, centre, rel, h)  # centre: the accepted pose's


def descent(rng: np.random.Generator, n: int = 60, camera: CameraModel = AR_DRONE2_BOTTOM,
            layout: PadLayout = PadLayout(), photo: Photo | None = None) -> list[Frame]:
    """A landing's frames: ``n`` from 3 m down to 0.3 m over the pad, the drone's offset
    shrinking and its attitude and heading wandering as in a windy approach; one light."""
    photo = photo or PHOTOS[int(rng.integers(len(PHOTOS)))]
    light = Light.draw(rng)
    pad = (0.0, 0.0, rng.uniform(-math.pi, math.pi))
    x0, y0 = rng.uniform(-0.5, 0.5, 2)
    yaw0, phase = rng.uniform(-math.pi, math.pi), rng.uniform(0, 2 * math.pi, 3)
    out = []
    for i, h in enumerate(np.linspace(3.0, 0.3, n)):
        f = h / 3.0
        x, y = x0 * f * f + 0.02 * math.sin(0.3 * i + phase[0]), y0 * f * f
        roll = 0.15 * math.sin(0.21 * i + phase[1])
        pitch = 0.15 * math.sin(0.17 * i + phase[2])
        yaw = yaw0 + 0.01 * i
        img = compose(photo, x=x, y=y, h=h, roll=roll, pitch=pitch, yaw=yaw, pad=pad,
                      camera=camera, layout=layout)
        img = photometric(img, light, rng)
        centre, _ = _truth((x, y, h, roll, pitch, yaw), pad, camera, layout)
        rel = (pad[2] - yaw + math.pi) % (2 * math.pi) - math.pi
        inside = _inside(centre[None], camera, 0.0)
        out.append(Frame("descent", photo.name, img, inside, centre, rel, h))
    return out


def photo_set(counts: dict[str, int], seed: int = 0, camera: CameraModel = AR_DRONE2_BOTTOM):
    """Frames of each kind (``{"full": 150, ...}``), the photographs taken in turn."""
    out = []
    for i, kind in enumerate(KINDS):
        rng = np.random.default_rng([seed, i])
        for n in range(counts.get(kind, 0)):
            out.append(frame(kind, rng, camera, photo=PHOTOS[n % len(PHOTOS)]))
    return out


def score(frames, make_detector) -> dict:
    """Per kind: frames, fixes, the centre error's p95 (px), fixes with a yaw and those
    within 5 deg.  A fresh detector per frame (the frames are unrelated)."""
    out = {}
    for kind in KINDS:
        fs = [f for f in frames if f.kind == kind]
        if not fs:
            continue
        fixes = [make_detector().detect(f.image) for f in fs]
        row = {"frames": len(fs), "fixes": sum(x is not None for x in fixes)}
        if fs[0].pad_in_view:
            err = [float(np.hypot(*(x.center_px - f.centre_px)))
                   for f, x in zip(fs, fixes) if x is not None]
            yaw_err = [abs(math.degrees((x.yaw - f.yaw + math.pi) % (2 * math.pi) - math.pi))
                       for f, x in zip(fs, fixes) if x is not None and x.yaw is not None]
            row.update(p95_px=float(np.percentile(err, 95)) if err else math.nan,
                       max_px=max(err, default=math.nan), with_yaw=len(yaw_err),
                       yaw_within_5deg=sum(e <= 5.0 for e in yaw_err))
        out[kind] = row
    return out
