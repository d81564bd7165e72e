"""The thesis's colour-blob detector: concentric colour rings found by contours and fitted
by conics, with an adaptive threshold for changing light (OpenCV; the per-blob work in
numba kernels, :mod:`.kernels`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .camera import AR_DRONE2_BOTTOM, CameraModel
from .fitting import apply_homography, plane_yaw
from .kernels import BROKEN, NONE, classify, discs_fit, ring_test
from .padfix import PadFix, Undistorter, _check_image
from .render import PadLayout


@dataclass
class _Adaptation:
    level: float | None = None  # the detector's idea of the scene brightness (grey levels)


@dataclass(frozen=True)
class BlobSettings:
    """Colour classification (OpenCV HSV: H 0-179) and lighting adaptation.

    The hue classes are the nearest of the pad's five hues (red 0, yellow 27, green 62,
    blue 113, magenta 150), split half-way: a white-balance cast of +-15 % moves no colour
    across a border.  (A grey-world model did that on rendered floors, and on real
    photographs moved the ring's magenta to blue: real floors are not grey on average.)"""

    hues: tuple = (("red", 165, 13), ("yellow", 14, 44), ("green", 45, 87),
                   ("blue", 88, 130), ("magenta", 131, 164))
    min_saturation: int = 120  # 0-255
    value_factor: float = 0.8  # a blob's brightness must exceed factor x scene level
    min_value: int = 64  # ... and this (0-255: below it a pixel's saturation is noise)
    adaptation: float = 0.15  # per frame, how fast the scene level follows the image
    candidates: int = 6  # blobs of the right size kept per colour, the roundest first
    min_area_px: int = 6  # at the working (half) resolution
    min_fill: float = 0.55  # disc: area / bounding-box area (pi/4 for a perfect disc)
    scale: int = 2  # work on the image subsampled by this factor (nearest pixel; speed)
    strict: bool = True  # False: the thesis's plain blob finding (largest blob per colour)


class BlobDetector:
    """The thesis's approach: colour classification + connected components, adapting its
    brightness threshold to the lighting with a first-order lag (so a lighting step makes it
    misjudge for a few frames, as in the thesis's flights, Sect. 6.2).  The components
    (``connectedComponentsWithStats``) are found on the image subsampled by ``scale``, or,
    while the pad is tracked, in a window around it at the coarsest scale its size allows.

    Discs: at least two, of the right colours at the right places for their apparent size
    (pairs of candidates propose similarities), give the yaw, and the centre when the ring
    is not seen; the map pad -> image is then refitted on them (a similarity from two, an
    affine map from three, the plane's homography from four).  The ring: a robust
    least-squares circle through its outer boundary (points on the image border and bulges
    of glare left out); a ring the image cuts is split into its outer and inner arcs and
    fitted as two concentric circles; it gives no yaw.

    Consistency checks (issues 13 and 31): a disc hypothesis must put the pad's centre on
    the ring (within 6 cm) when the ring is seen, and its discs are first sought at the
    ring's size near it; hypotheses that tie but disagree on the yaw give none; a ring must
    have one round hole of the layout's ratio (or be cut open by the image), be no smaller
    than at 3.2 m, and, when small (1.5 m or higher), come with its discs; a small ring
    (1.1 m or higher) that disagrees with all four discs yields to them; three or more discs
    that agree elsewhere overrule a ring.  A ring a shadow breaks (a C, no hole) counts only
    with discs that agree with it; near the image's edge one disc of the right distance and
    size can be enough.
    """

    name = "blob"

    def __init__(self, camera: CameraModel = AR_DRONE2_BOTTOM,
                 layout: PadLayout = PadLayout(), settings: BlobSettings = BlobSettings()):
        self.camera, self.layout, self.settings = camera, layout, settings
        self._state = _Adaptation()
        self._track = None  # (window, scale) where to look first in the next frame
        self._normalise = Undistorter(camera)
        self._cam = np.array([camera.fx, camera.fy, camera.cx, camera.cy, *camera.dist], float)
        self._discs = {d.colour: d for d in layout.discs}
        # per disc (layout index): colour, centre in image-oriented pad axes (complex), radius
        self._disc_names = list(self._discs)
        self._obj_z = np.array([complex(-d.center[1], -d.center[0])
                                for d in self._discs.values()])
        self._radius = np.array([d.radius for d in self._discs.values()])
        # the discs around the centre: their distance (m), their directions, their size (m)
        self._disc_reach = float(np.mean([math.hypot(*d.center) for d in layout.discs]))
        self._corners = np.array([math.atan2(-d.center[0], -d.center[1]) for d in layout.discs])
        self._disc_size = float(max(self._radius))
        self._yaws = np.linspace(0.0, 2 * math.pi, 73)[:-1]  # yaws every 5 deg
        q = layout.size / 2  # the pad's centre and corners
        self._reach = max(math.hypot(*d.center) + d.radius for d in layout.discs) / (
            q * math.sqrt(2))  # of the pad's extent, the share its discs reach
        self._outline = np.array([[0.0, 0.0], [q, q], [q, -q], [-q, -q], [-q, q]])
        lut = np.zeros(256, np.uint8)
        for index, (_, lo, hi) in enumerate(settings.hues, start=1):
            h = np.arange(256)
            lut[((h >= lo) | (h <= hi)) if lo > hi else ((h >= lo) & (h <= hi))] = index
        self._lut = lut
        names = [c for c, _, _ in settings.hues]
        self._magenta = names.index("magenta") + 1
        # hue class (1-5; 0: none) -> layout index of its disc (-1: no disc)
        self._layout_of = np.array([-1] + [self._disc_names.index(c) if c in self._discs
                                           else -1 for c in names], np.int64)

    def reset(self):
        self._state = _Adaptation()
        self._track = None

    @property
    def tracking(self) -> bool:
        """Whether the next frame is searched first where the pad was."""
        return self._track is not None

    def detect(self, image: np.ndarray, t: float = 0.0) -> PadFix | None:
        _check_image(image, self.camera)
        if image.ndim != 3:
            raise ValueError("image: the colour detector needs a colour image")
        s, st = self.settings, self._state
        # the scene's brightness (HSV value: the largest channel), from every 8th pixel
        sample = cv2.resize(image, (image.shape[1] // 8, image.shape[0] // 8),
                            interpolation=cv2.INTER_NEAREST)
        level = float(cv2.mean(cv2.max(cv2.max(sample[..., 0], sample[..., 1]),
                                       sample[..., 2]))[0])
        st.level = level if st.level is None else st.level + s.adaptation * (level - st.level)
        # First where the pad was, at the scale its size allows; the whole frame when lost.
        track, self._track = self._track, None
        if track is not None:
            fix = self._search(image, t, *track)
            if fix is not None:
                return fix
        return self._search(image, t, None, s.scale)

    def _search(self, image: np.ndarray, t: float, window, k: int) -> PadFix | None:
        """Find the pad in ``window`` (x0, y0, x1, y1; None: the frame) subsampled by ``k``
        (nearest pixel: working pixel (i, j) is full pixel (x0 + k j, y0 + k i))."""
        s = self.settings
        x0, y0, x1, y1 = window or (0, 0, image.shape[1], image.shape[0])
        origin = np.array([x0, y0], float)
        crop = image[y0:y1, x0:x1]
        if k > 1:  # nearest pixel, an exact factor: working (i, j) is crop pixel (k i, k j)
            w, h = (x1 - x0) // k, (y1 - y0) // k
            crop = cv2.resize(crop[:h * k, :w * k], (w, h), interpolation=cv2.INTER_NEAREST)
        hsv = cv2.cvtColor(crop, cv2.COLOR_BGR2HSV)
        vmin = int(min(254, max(s.min_value, s.value_factor * self._state.level)))
        # The blobs: 8-connected components of the saturated, bright pixels, each with its
        # pixel count, box and centroid.  A disc's colour is the hue class (a LUT) at its
        # centroid; a blob whose centroid is not on it (a ring) takes its first pixel's.
        mask = cv2.inRange(hsv, (0, s.min_saturation, vmin), (179, 255, 255))
        # (16-bit labels, a fifth faster: 8-connected components are at most a quarter of
        # the pixels, isolated ones every other row and column)
        H, W = mask.shape
        ltype = cv2.CV_16U if ((H + 1) // 2) * ((W + 1) // 2) < 65535 else cv2.CV_32S
        n, labels, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8,
                                                                   ltype=ltype)
        area = stats[:, 4]
        # the largest disc a pad shows (at 0.3 m, with the size check's 1.6 tolerance)
        max_disc = math.pi * (1.6 * self._disc_size * self.camera.fx / 0.3 / k) ** 2
        labs, colour_of, fill, disc_like = classify(stats, cents, labels, hsv, self._lut,
                                                    s.min_area_px, s.min_fill, max_disc,
                                                    s.strict)
        magenta = self._magenta
        found: dict = {}
        ring_labs = labs[(colour_of == magenta) & (fill < 0.6)]  # (the thesis: a blob)
        rings = sorted(zip((-area[ring_labs]).tolist(), ring_labs.tolist()))
        if rings and s.strict:
            # the largest first; a whole ring before a broken one
            for _, lab in rings[:s.candidates]:
                ring = self._ring(*self._boundaries(labels, stats[lab], lab), (W, H), k,
                                  origin)
                if ring is not None and ("ring" not in found or not ring[2]):
                    found["ring"] = ring
                    if not ring[2]:
                        break
        elif rings:
            lab = min(rings)[1]
            found["magenta"] = [(cents[lab] * k + origin, float(area[lab]) * k * k)]
        # Discs: the roundest first (a disc's fill is pi/4; the thesis: the largest); with
        # the ring, also those of its size (the layout's ratio, +-60 %) within reach of it,
        # the nearest in size first, which the fit tries first (clutter of the discs'
        # colours, round as they are, crowds them out of the roundest).
        d = (colour_of > 0) & (colour_of != magenta) & disc_like
        dl, dc = labs[d], colour_of[d]
        rank = np.abs(fill[d] - math.pi / 4) if s.strict else -area[dl].astype(float)
        n_keep = s.candidates if s.strict else 1
        discs = self._candidates(dl, dc, rank, n_keep, cents, area, k, origin)
        near = None
        if "ring" in found:
            (ru, rv), rr, _ = found["ring"]
            r_disc = rr * self._disc_size / self.layout.ring[1] / k
            reach = rr * self.layout.size / math.sqrt(2) / self.layout.ring[1]
            size = np.sqrt(area[dl] / math.pi) / r_disc
            by_ring = (np.hypot(cents[dl, 0] * k + x0 - ru, cents[dl, 1] * k + y0 - rv)
                       < reach) & (size > 0.6) & (size < 1.6)
            near = self._candidates(dl[by_ring], dc[by_ring], np.abs(np.log(size[by_ring])),
                                    n_keep, cents, area, k, origin)
        return self._fit(found, near, discs, t, hsv[..., 2], k, origin)

    def _candidates(self, labs, colours, rank, n, cents, area, k, origin):
        """The ``n`` best-ranked blobs of each colour, by colour (hue class) then rank: their
        colours (layout index), centres (px) and areas (px^2)."""
        order = np.lexsort((rank, colours))  # by colour, then rank (a stable sort)
        cs = colours[order]
        order = order[np.arange(len(cs)) - np.searchsorted(cs, cs) < n]  # (cs is sorted)
        return (self._layout_of[colours[order]], cents[labs[order]] * k + origin,
                area[labs[order]] * float(k * k))

    def _next_track(self, centre: np.ndarray, extent: float):
        """Where to look in the next frame: a window around the pad's discs (the share of its
        extent they reach, grown for the motion between frames), at the coarsest scale that leaves the ring's band 1.75
        working px wide (the settings' scale to 4); None when that is the full search."""
        if not self.settings.strict:
            return None
        band = extent * (self.layout.ring[1] - self.layout.ring[0]) / (
            self.layout.size / 2 * math.sqrt(2))
        k = int(min(4, max(self.settings.scale, band // 1.75)))
        r = 1.15 * self._reach * extent + 12.0
        W, H = self.camera.width, self.camera.height
        x0, y0 = max(0, int(centre[0] - r)), max(0, int(centre[1] - r))
        x1, y1 = min(W, int(centre[0] + r) + 1), min(H, int(centre[1] + r) + 1)
        if x1 - x0 < 16 or y1 - y0 < 16:
            return None
        window = (x0, y0, x1, y1) if (x1 - x0) * (y1 - y0) < 0.85 * W * H else None
        if window is None and k == self.settings.scale:
            return None
        return window, k

    @staticmethod
    def _boundaries(labels: np.ndarray, stat: np.ndarray, lab: int):
        """A blob's outer boundary and its holes' (``findContours``), in working pixels."""
        bx, by, bw, bh = (int(v) for v in stat[:4])
        ax, ay = max(bx - 1, 0), max(by - 1, 0)
        crop = (labels[ay:by + bh + 1, ax:bx + bw + 1] == lab).astype(np.uint8)
        contours, hier = cv2.findContours(crop, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE,
                                          offset=(ax, ay))
        top = [i for i in range(len(contours)) if hier[0, i, 3] == -1]
        i = max(top, key=lambda j: len(contours[j]))
        holes, child = [], hier[0, i, 2]
        while child != -1:
            holes.append(contours[child])
            child = hier[0, child, 0]
        return contours[i], holes

    def _ring(self, outer: np.ndarray, holes: list, size, k: int, origin: np.ndarray):
        """A ring from its outer boundary: its centre (px, full resolution), its radius and
        whether it is broken (no hole: a C, which only discs that agree make our ring), or
        None.  The tests and fits are :func:`.kernels.ring_test`'s (compiled)."""
        if holes:
            lens = [len(hl) for hl in holes]
            flat = np.concatenate(holes).reshape(-1, 2)
        else:
            lens, flat = [], np.empty((0, 2), np.int32)
        starts = np.zeros(len(lens) + 1, np.int64)
        np.cumsum(lens, out=starts[1:])
        kind, u, v, radius = ring_test(outer.reshape(-1, 2), flat, starts, size[0], size[1],
                                       float(k), float(origin[0]), float(origin[1]),
                                       self._cam, *self.layout.ring)
        if kind == NONE:
            return None
        return np.array([u, v]), radius, kind == BROKEN

    def _discs_fit(self, cands, ring_n=None):
        """Choose one candidate per colour consistent with the layout (:func:`.kernels.discs_fit`):
        every pair of candidates of two colours proposes a similarity, the one that explains
        most candidates (position and apparent size) wins, refitted on its inliers.  With the
        ring's centre ``ring_n`` (normalised), a hypothesis must put the pad's centre there
        (within 6 cm); without it, hypotheses that tie on the colours they explain but
        disagree on the yaw (a red object on the floor read as a disc) give no fit.  The map
        pad -> image-oriented pad axes (right, down) = (-y, -x) is a reflection, after which
        pad -> image is a proper similarity."""
        colours, px, area = cands
        at = (0.0, 0.0) if ring_n is None else (float(ring_n[0]), float(ring_n[1]))
        ok, H, used = discs_fit(colours, px, area, self._obj_z, self._radius, self._cam, *at,
                                ring_n is not None)
        return (H, [self._disc_names[c] for c in used.tolist()]) if ok else None

    @staticmethod
    def _centred(fit, ring_n: np.ndarray) -> bool:
        """Whether a discs' fit puts the pad's centre at the ring (within 6 cm)."""
        H = fit[0]
        c = apply_homography(H, np.zeros((1, 2)))[0]
        return float(np.hypot(*(c - ring_n))) < 0.06 * float(np.hypot(*H[:2, 0]))

    def _discs_in_view(self, ring) -> bool:
        """Whether, for every yaw of the pad, one of its discs would lie wholly in the image
        (6 px inside its edge) around this ring (its centre px, its radius: the scale)."""
        scale = ring[1] / self.layout.ring[1]  # px per m
        (u, v), reach = ring[0], self._disc_reach * scale
        margin = self._disc_size * scale + 6.0
        a = self._yaws[:, None] + self._corners[None, :]  # (yaws, discs)
        du, dv = u + reach * np.cos(a), v + reach * np.sin(a)
        inside = ((du >= margin) & (du <= self.camera.width - 1 - margin)
                  & (dv >= margin) & (dv <= self.camera.height - 1 - margin))
        return bool(inside.any(axis=1).all())

    def _one_disc(self, near: dict, ring_n: np.ndarray, ring_px: float, broken: bool):
        """With the ring, one disc can tell the pad (near the image's edge the others are out
        of view): a disc of its colour's corner's distance from the ring's centre and of the
        disc's size, at the ring's scale (+-12 %, +-60 %), gives the similarity of the two
        points; None if none, or if two such discs disagree on the yaw.  (A broken ring's
        radius is its band's middle, a whole one's its outer edge.)"""
        inner, outer = self.layout.ring
        scale = ring_px / self.camera.fx / (0.5 * (inner + outer) if broken else outer)
        r0 = complex(ring_n[0], ring_n[1])
        fits = []
        colours, pxs, areas = near
        for i, px, area in zip(colours.tolist(), pxs, areas.tolist()):
            oz, rad = self._obj_z[i], self._radius[i]
            q = self._normalise(px)[0]
            z = (complex(q[0], q[1]) - r0) / oz
            rr = math.sqrt(area / math.pi) / self.camera.fx
            if abs(abs(z) / scale - 1.0) < 0.12 and 0.6 < rr / (scale * rad) < 1.6:
                fits.append((self._disc_names[i], z))
        if not fits or any(abs(np.angle(z / fits[0][1])) > math.radians(10.0)
                           for _, z in fits):
            return None
        colour, z = fits[0]
        H = np.array([[z.real, -z.imag, r0.real], [z.imag, z.real, r0.imag], [0.0, 0.0, 1.0]])
        return H, [colour]

    def _fit(self, found: dict, near: dict, cands: dict, t: float, value: np.ndarray, k: int,
             origin: np.ndarray) -> PadFix | None:
        """The pad from the ring (``found``), the disc candidates of the ring's size near it
        (``near``) and all of them (``cands``)."""
        cam = self.camera
        if not self.settings.strict:
            # The thesis: the centre pixel of the blobs found, no model of the pattern.
            colours, pxs, _ = cands
            names = [*found, *(self._disc_names[c] for c in colours.tolist())]
            if not names:
                return None
            centre_px = np.mean([c[0][0] for c in found.values()] + list(pxs), axis=0)
            return PadFix(t, centre_px, None, np.eye(2), None, tuple(names), self.name)
        centre_px = yaw = None
        used: list[str] = []
        found = dict(found)
        ring = found.pop("ring", None)
        discs = None
        if ring is not None:
            ring_n = self._normalise(np.asarray(ring[0], dtype=float)[None])[0]
            discs = self._discs_fit(near, ring_n) or self._discs_fit(cands, ring_n)
            other = self._discs_fit(cands) if discs is None or len(discs[1]) < 3 else None
            if other is not None and len(other[1]) >= 3 and not self._centred(other, ring_n):
                ring = None  # three or more discs agree elsewhere: not our ring
                discs = other
            elif discs is None:
                discs = self._one_disc(near, ring_n, ring[1], ring[2])
            if ring is not None and discs is None and (
                    ring[2] or ring[1] < self.layout.ring[1] * cam.fx / 1.5
                    or (not len(near[0]) and self._discs_in_view(ring))):
                # a broken ring needs discs that agree with it; a whole ring this small
                # means 1.5 m or higher, where the discs around it would be in view; and a
                # ring with nothing of the discs' size near it where, whatever the pad's
                # yaw, one of its discs would be in view: alone, it is a round thing on the
                # floor
                ring = None
                discs = other
        else:
            discs = self._discs_fit(cands)
        if ring is not None:
            found["ring"] = ring[0]
        if discs is not None and "ring" not in found and len(discs[1]) == 2:
            # Two discs and no ring: only a pad whose centre is out of view (else the ring
            # would be seen) with its black paint between the two discs.
            H, colours = discs
            pa, pb = (np.array([-self._discs[c].center[1], -self._discs[c].center[0]])
                      for c in colours)
            c_px, mid = cam.normalized_to_pixel(
                apply_homography(H, np.array([[0.0, 0.0], 0.5 * (pa + pb)])))
            mu, mv = np.round((mid - origin) / k).astype(int)
            dark = (0 <= mv < value.shape[0] and 0 <= mu < value.shape[1]
                    and value[mv, mu] < 0.6 * self._state.level)
            if cam.in_image(c_px, 10.0)[0] or not dark:
                discs = None
        corners = None  # the pad's corners in the image (px)
        if discs is not None:
            H, colours = discs
            # (image-oriented pad axes: the pad's +x is (0, -1)); its centre and corners
            centre_px, *corners = cam.normalized_to_pixel(apply_homography(H, self._outline))
            yaw = plane_yaw(H, (0.0, -1.0))
            used = colours
        if "ring" in found:
            # The ring sits at the centre: its fit is exact where the discs' similarity fit
            # ignores perspective (a few px at 5 deg of tilt); the discs then give the yaw.
            # But a small ring (1.1 m or higher) is a few pixels of blurred rim, which a glare
            # or a reflection moves; there three or more discs that agree are better.
            ring_px = np.asarray(found["ring"], dtype=float)
            small = ring[1] < self.layout.ring[1] * cam.fx / 1.1
            if not (small and centre_px is not None and len(used) == 4
                    and np.hypot(*(ring_px - centre_px)) > 1.5):
                centre_px = ring_px
                used = used + ["ring"]
        if centre_px is None:
            return None
        # the pad's extent in the image (px, from its centre to its farthest corner)
        if corners is not None:
            extent = float(np.max(np.hypot(*(np.array(corners) - centre_px).T)))
        else:
            extent = ring[1] * self.layout.size / 2 * math.sqrt(2) / self.layout.ring[1]
        self._track = self._next_track(np.asarray(centre_px, float), extent)
        var = 0.5 if len(used) > 1 else 1.0  # px^2 (see the calibration in measurement.py)
        yaw_var = math.radians(3.0) ** 2 if yaw is not None else None
        return PadFix(t, np.asarray(centre_px, dtype=float), yaw, np.eye(2) * var, yaw_var,
                      tuple(used), self.name)
