"""The thesis's colour-blob detector: concentric colour rings found by contours and fitted
by conics, with an adaptive threshold for changing light (OpenCV)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from .camera import AR_DRONE2_BOTTOM, CameraModel
from .fitting import (apply_homography, concentric_centre, fit_circle, fit_two_arcs,
                      homography, median, plane_yaw)
from .padfix import PadFix, Undistorter, _check_image
from .render import PadLayout


@lru_cache(maxsize=64)
def _pairs(n: int):
    """The index pairs (i < j) of n candidates."""
    return np.triu_indices(n, 1)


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
        self._discs = {d.colour: d for d in layout.discs}
        # per disc colour: index, centre in image-oriented pad axes (complex), radius
        self._colour_index = {c: n for n, c in enumerate(self._discs)}
        self._obj_z = np.array([complex(-d.center[1], -d.center[0])
                                for d in self._discs.values()])
        self._radius = np.array([d.radius for d in self._discs.values()])
        q = layout.size / 2  # the pad's centre and corners
        self._reach = max(math.hypot(*d.center) + d.radius for d in layout.discs) / (
            q * math.sqrt(2))  # of the pad's extent, the share its discs reach
        self._outline = np.array([[0.0, 0.0], [q, q], [q, -q], [-q, -q], [-q, q]])
        self._obj = {c: np.array([-d.center[1], -d.center[0]]) for c, d in self._discs.items()}
        lut = np.zeros(256, np.uint8)
        for index, (_, lo, hi) in enumerate(settings.hues, start=1):
            h = np.arange(256)
            lut[((h >= lo) | (h <= hi)) if lo > hi else ((h >= lo) & (h <= hi))] = index
        self._lut = lut
        self._names = [c for c, _, _ in settings.hues]
        self._magenta = self._names.index("magenta") + 1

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
        hue = hsv[..., 0]
        bx, by, bw, bh, area = stats.T
        fill = area / (bw * bh)
        # the largest disc a pad shows (at 0.3 m, with the size check's 1.6 tolerance)
        max_disc = math.pi * (1.6 * max(self._radius) * self.camera.fx / 0.3 / k) ** 2
        cut = (bx == 0) | (by == 0) | (bx + bw >= W) | (by + bh >= H)
        disc_like = (fill >= s.min_fill) & ~cut & ((area <= max_disc) | (not s.strict))
        ok = (area >= s.min_area_px) & (2 * bw > bh) & (2 * bh > bw) & (disc_like | (fill < 0.6))
        ok[0] = False  # the background
        labs = np.nonzero(ok)[0]
        cuv = np.rint(cents[labs]).astype(np.intp)  # (a centroid lies inside the frame)
        cu, cv = cuv[:, 0], cuv[:, 1]
        on = labels[cv, cu] == labs
        colour_of = np.where(on, self._lut[hue[cv, cu]], 0).astype(int)
        for j in np.nonzero(~on & (fill[labs] < 0.6))[0].tolist():
            # a ring-like blob: the colour of its first pixel in raster order (its top row)
            lab = int(labs[j])
            top, left, width = int(by[lab]), int(bx[lab]), int(bw[lab])
            first = left + labels[top, left:left + width].tolist().index(lab)
            colour_of[j] = self._lut[hue[top, first]]
        magenta = self._magenta
        found: dict = {}
        ring_labs = labs[(colour_of == magenta) & (fill[labs] < 0.6)]  # (the thesis: a blob)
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
        d = (colour_of > 0) & (colour_of != magenta) & disc_like[labs]
        dl, dc = labs[d], colour_of[d]
        rank = np.abs(fill[dl] - math.pi / 4) if s.strict else -area[dl].astype(float)
        n_keep = s.candidates if s.strict else 1
        discs = self._candidates(dl, dc, rank, n_keep, cents, area, k, origin)
        near = {}
        if "ring" in found:
            (ru, rv), rr, _ = found["ring"]
            r_disc = rr * float(np.max(self._radius)) / self.layout.ring[1] / k
            reach = rr * self.layout.size / math.sqrt(2) / self.layout.ring[1]
            size = np.sqrt(area[dl] / math.pi) / r_disc
            by_ring = (np.hypot(cents[dl, 0] * k + x0 - ru, cents[dl, 1] * k + y0 - rv)
                       < reach) & (size > 0.6) & (size < 1.6)
            near = self._candidates(dl[by_ring], dc[by_ring], np.abs(np.log(size[by_ring])),
                                    n_keep, cents, area, k, origin)
        return self._fit(found, near, discs, t, hsv[..., 2], k, origin)

    def _candidates(self, labs, colours, rank, n, cents, area, k, origin) -> dict:
        """Per colour name, the ``n`` best-ranked blobs: (centre px, area px)."""
        order = np.lexsort((rank, colours))  # by colour, then rank (a stable sort)
        cs = colours[order].tolist()
        centres = (cents[labs[order]] * k + origin).tolist()
        areas = (area[labs[order]] * float(k * k)).tolist()
        out: dict = {}
        for c, px, a in zip(cs, centres, areas):
            got = out.setdefault(self._names[c - 1], [])
            if len(got) < n:
                got.append((np.array(px), a))
        return out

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
        None."""
        w, h = size
        outer = outer.reshape(-1, 2)
        u, v = outer[:, 0], outer[:, 1]
        inside = (u > 1) & (u < w - 2) & (v > 1) & (v < h - 2)
        pts = outer[inside]  # not on the image border
        if len(pts) < 12:
            return None
        if len(pts) > 120:  # a large ring: a subsample of its contour fits as well
            pts = pts[:: len(pts) // 120 + 1]
        # Fit in undistorted normalised coordinates (the lens bends the circle), in units of
        # focal length scaled to pixels so the tolerances below stay in pixels.
        xn = self._normalise(pts * float(k) + origin) * self.camera.fx
        inner, outer_r = self.layout.ring
        centre, radius = fit_circle(xn)
        dist = np.hypot(*(xn - centre).T)
        # a glare or a reflection bulges part of the rim: refit on the points on the circle
        for _ in range(3):
            off = np.abs(dist - radius)
            keep = off <= max(float(k), 2.0 * float(median(off)))
            if keep.all() or keep.sum() < 12:
                break
            centre, radius = fit_circle(xn[keep])
            dist = np.hypot(*(xn - centre).T)
        outer_arc = xn
        opened = False  # the image cuts the ring's hole open: its inner arc is seen
        arcs = self._arcs(outer, inside, k, origin)
        if len(arcs) >= 2:
            # A ring the image cuts open has one boundary along both its arcs (the runs of
            # boundary between the image's edges): each run's own circle says which it is;
            # the two kinds are fitted as concentric circles of the layout's ratio.
            radii = [fit_circle(a)[1] for a in arcs]
            cut = math.sqrt(max(radii) * min(radii))
            outs = [a for a, r in zip(arcs, radii) if r >= cut]
            ins = [a for a, r in zip(arcs, radii) if r < cut]
            if max(radii) > 1.1 * min(radii) and sum(map(len, outs)) >= 12:
                centre, radius = fit_two_arcs(np.vstack(outs), np.vstack(ins) if ins else
                                               np.empty((0, 2)), inner / outer_r)
                outer_arc = np.vstack(outs)
                dist = np.hypot(*(outer_arc - centre).T)
                opened = bool(ins)
        # the ring's hole, not pinholes of noise: a quarter of the layout's inner circle
        least = 0.25 * math.pi * (radius * inner / outer_r / k) ** 2
        holes = [hl for hl in holes if cv2.contourArea(hl) >= least]
        broken = False
        if not holes and not opened:
            # no hole: the image cuts it without its inner arc (a disc), or a thin ring a
            # shadow breaks (a C around most of its circle)
            a = np.arctan2(*(xn - centre).T[::-1])
            turn = np.count_nonzero(np.bincount(((a + math.pi) / (2 * math.pi) * 12)
                                                .astype(int) % 12, minlength=12))
            if not inside.all() or turn < 10:
                return None
            broken = True
        # the outer boundary of a ring is a circle (no smaller than the ring at 3.2 m, the
        # camera's range); anything else is not our ring
        if len(outer_arc) < 12 or (radius < 0.8 * outer_r * self.camera.fx / 3.2
                or median(np.abs(dist - radius)) > 0.1 * radius + 1.0):
            return None
        # ... and its closed hole is the layout's inner circle: a round logo with a hole of
        # another size is not our ring (the ratio survives the perspective of a small tilt)
        # (one round hole: a logo's word across its centre splits the hole in parts)
        big_hole = max(holes, key=len).reshape(-1, 2) if holes else ()
        if len(big_hole) > 120:
            big_hole = big_hole[:: len(big_hole) // 120 + 1]
        if len(big_hole) >= 12 and radius >= 12.0:
            hole_areas = [cv2.contourArea(hl) for hl in holes]
            xh = self._normalise(big_hole * float(k) + origin) * self.camera.fx
            c_hole, r_hole = fit_circle(xh)
            if (abs(r_hole / radius - inner / outer_r) > 0.05 + 1.0 * k / radius
                    or max(hole_areas) < 0.8 * sum(hole_areas)
                    or median(np.abs(np.hypot(*(xh - c_hole).T) - r_hole))
                    > 0.1 * r_hole + 1.0):
                return None
        # With its hole, the two concentric boundaries give the image of the ring's centre
        # under any tilt, where a circle's centre is off by the perspective (~1.5 px at
        # 0.3 m and 5 deg of tilt, growing with the radius squared).  Only for a large ring:
        # a small one's conics are too noisy (and its circle is good); a ring cut open
        # leaves two short arcs, too little for two conics: its circle stands.
        hole = max(holes, key=len).reshape(-1, 2) if holes and radius >= 60.0 else ()
        if len(hole) >= 24:
            hole = hole[:: len(hole) // 120 + 1]
            c2 = concentric_centre(
                outer_arc,
                self._normalise(hole * float(k) + origin) * self.camera.fx)
            if c2 is not None and np.hypot(*(c2 - centre)) < 0.1 * radius + 2.0:
                centre = c2
        centre = self.camera.normalized_to_pixel(centre / self.camera.fx)[0]
        # a ring has a hole: the centre is not on the blob (inside a hole, or outside the
        # outer boundary when the image cuts the ring open)
        c = (float(centre[0] - origin[0]) / k, float(centre[1] - origin[1]) / k)
        if (cv2.pointPolygonTest(outer, c, False) > 0
                and not any(cv2.pointPolygonTest(hl, c, False) > 0 for hl in holes)):
            return None
        return centre, radius, broken

    def _arcs(self, outer: np.ndarray, inside: np.ndarray, k: int, origin: np.ndarray) -> list:
        """The runs of a boundary between its stretches on the image border (each of at
        least 8 points), in the fitting coordinates of :meth:`_ring`."""
        if inside.all() or not inside.any():
            return []
        start = int(np.argmin(inside))  # a border point: the runs do not wrap around it
        order = np.roll(np.arange(len(outer)), -start)
        runs, run = [], []
        for i in order:
            if inside[i]:
                run.append(i)
            elif run:
                runs.append(run)
                run = []
        if run:
            runs.append(run)
        cam = self.camera
        return [self._normalise(outer[r] * float(k) + origin) * cam.fx
                for r in runs if len(r) >= 8]

    def _similarity(self, obj, img):
        """Least-squares similarity ``img = scale R obj + c`` (proper rotation): in complex
        numbers ``img = z obj + c``, whose least-squares ``z`` is closed form."""
        o = obj[:, 0] + 1j * obj[:, 1]
        q = img[:, 0] + 1j * img[:, 1]
        om, qm = o.mean(), q.mean()
        z = complex(np.vdot(o - om, q - qm) / np.vdot(o - om, o - om).real)
        scale, cz, sz = abs(z), z.real / abs(z), z.imag / abs(z)
        c = qm - z * om
        return scale, np.array([[cz, -sz], [sz, cz]]), np.array([c.real, c.imag])

    def _discs_fit(self, found: dict, ring_n=None):
        """Choose one candidate per colour consistent with the layout: every pair of
        candidates of two colours proposes a similarity, the one that explains most
        candidates (position and apparent size) wins, refitted on its inliers.  With the
        ring's centre ``ring_n`` (normalised), a hypothesis must put the pad's centre there
        (within 3 cm); without it, hypotheses that tie on the colours they explain but
        disagree on the yaw (a red object on the floor read as a disc) give no fit."""
        cam = self.camera
        # Pad (x fwd, y left) -> image-oriented axes (right, down) = (-y, -x): a reflection,
        # after which pad -> image is a proper similarity.
        obj = self._obj
        flat = [(c, px, area) for c in self._discs if c in found for px, area in found[c]]
        if len(flat) < 2:
            return None
        xns = self._normalise(np.array([px for _, px, _ in flat]))
        # Pair hypotheses in complex form: img = z obj + c0 (z = scale e^{i angle}), all
        # pairs of candidates of two colours at once.
        ci = np.array([self._colour_index[c] for c, _, _ in flat])
        oz = self._obj_z[ci]
        iz = xns[:, 0] + 1j * xns[:, 1]
        rr = np.sqrt(np.array([a for _, _, a in flat]) / math.pi) / cam.fx
        rad = self._radius[ci]
        I, J = _pairs(len(flat))
        keep = ci[I] != ci[J]
        I, J = I[keep], J[keep]
        if not len(I):
            return None
        z = (iz[J] - iz[I]) / (oz[J] - oz[I])
        scale = np.abs(z)[:, None]
        err = np.abs(z[:, None] * oz + (iz[I] - z * oz[I])[:, None] - iz)  # (pairs, cands)
        ok = (err < 0.05 * scale) & (rr > 0.6 * scale * rad) & (rr < 1.6 * scale * rad)
        # colours explained by each pair; the first pair explaining the most wins
        n_col = ((ok @ (ci[:, None] == np.arange(len(self._colour_index)))) > 0).sum(1)
        if ring_n is not None:  # the pad's centre (the similarity's translation) at the ring
            c0 = iz[I] - z * oz[I]
            at_ring = np.abs(c0 - complex(ring_n[0], ring_n[1])) < 0.06 * np.abs(z)
            n_col = np.where(at_ring, n_col, 0)
        p_best = int(np.argmax(n_col))
        if n_col[p_best] < 2:
            return None
        if ring_n is None:
            tied = np.nonzero(n_col == n_col[p_best])[0]
            turn = np.angle(z[tied] / z[p_best])
            if np.max(np.abs(turn)) > math.radians(10.0):
                return None  # two readings of the colours: no yaw rather than a wrong one
        best: dict = {}
        for k_ in np.nonzero(ok[p_best])[0]:
            c = flat[k_][0]
            if c not in best or err[p_best, k_] < best[c][1]:
                best[c] = (xns[k_], err[p_best, k_])
        colours = list(best)
        o = np.array([obj[c] for c in colours])
        q = np.array([best[c][0] for c in colours])
        # The map pad -> image: a similarity from two discs; the perspective of a tilted
        # camera (~3 px at 2 m and 11 deg) needs more: an affine map from three discs, the
        # plane's homography from four (each exact: no dof is left to average noise).
        if len(colours) == 4:
            H = homography(o, q)
            if H is None:
                return None
        elif len(colours) == 3:
            A = np.linalg.solve(np.column_stack([o, np.ones(3)]), q).T
            H = np.vstack([A, [0.0, 0.0, 1.0]])
        else:
            scale, R, c = self._similarity(o, q)
            H = np.vstack([np.column_stack([scale * R, c]), [0.0, 0.0, 1.0]])
        return H, colours

    @staticmethod
    def _centred(fit, ring_n: np.ndarray) -> bool:
        """Whether a discs' fit puts the pad's centre at the ring (within 6 cm)."""
        H = fit[0]
        c = apply_homography(H, np.zeros((1, 2)))[0]
        return float(np.hypot(*(c - ring_n))) < 0.06 * float(np.hypot(*H[:2, 0]))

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
        for colour, cands in near.items():
            i = self._colour_index[colour]
            oz, rad = self._obj_z[i], self._radius[i]
            for px, area in cands:
                q = self._normalise(px)[0]
                z = (complex(q[0], q[1]) - r0) / oz
                rr = math.sqrt(area / math.pi) / self.camera.fx
                if abs(abs(z) / scale - 1.0) < 0.12 and 0.6 < rr / (scale * rad) < 1.6:
                    fits.append((colour, z))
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
            found = {**found, **cands}
            if not found:
                return None
            centre_px = np.mean([c[0][0] for c in found.values()], axis=0)
            return PadFix(t, centre_px, None, np.eye(2), None, tuple(found), self.name)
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
                    ring[2] or ring[1] < self.layout.ring[1] * cam.fx / 1.5):
                # a broken ring needs discs that agree with it; a whole ring this small
                # means 1.5 m or higher, where the discs around it would be in view: alone,
                # it is a round thing on the floor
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
