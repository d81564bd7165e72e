"""The thesis's colour-blob detector: concentric colour rings found by contours and fitted
by conics, with an adaptive threshold for changing light (OpenCV)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .camera import AR_DRONE2_BOTTOM, CameraModel
from .fitting import concentric_centre, fit_circle, fit_two_arcs, pixel_count
from .padfix import PadFix, _check_image, _image_yaw
from .render import PadLayout


@dataclass
class _Adaptation:
    level: float | None = None  # the detector's idea of the scene brightness (grey levels)
    balance: np.ndarray | None = None  # BGR gains that make the scene's mean grey


@dataclass(frozen=True)
class BlobSettings:
    """Colour classification (OpenCV HSV: H 0-179) and lighting adaptation."""

    hues: tuple = (("red", 170, 8), ("yellow", 22, 38), ("green", 45, 80),
                   ("blue", 100, 125), ("magenta", 140, 160))
    min_saturation: int = 120  # 0-255
    value_factor: float = 1.05  # a blob's brightness must exceed factor x scene level
    adaptation: float = 0.15  # per frame, how fast the scene level follows the image
    white_balance: bool = True  # grey-world colour model, adapting like the level
    min_area_px: int = 6  # at the working (half) resolution
    min_fill: float = 0.55  # disc: area / bounding-box area (pi/4 for a perfect disc)
    scale: int = 2  # work on the image subsampled by this factor (nearest pixel; speed)
    strict: bool = True  # False: the thesis's plain blob finding (largest blob per colour)


class BlobDetector:
    """The thesis's approach: colour classification + connected components, adapting its
    brightness threshold to the lighting with a first-order lag (so a lighting step makes it
    misjudge for a few frames, as in the thesis's flights, Sect. 6.2).  The components are
    found by tracing their boundaries (``findContours``, with their holes) on the image
    subsampled by ``scale``: a blob's size, fill and centroid come from its boundary.

    Discs: at least two, of the right colours at the right places for their apparent size
    (similarity fit), give the yaw, and the centre when the ring is not seen.  The ring: a
    least-squares circle through its outer boundary (points on the image border left out);
    a ring the image cuts is split into its outer and inner arcs and fitted as two
    concentric circles; it gives no yaw.

    Consistency checks (issue 13): a disc hypothesis must put the pad's centre on the ring
    when the ring is seen; hypotheses that tie but disagree on the yaw give none; a ring must
    have the layout's hole ratio (or be cut open by the image), be no smaller than at 3.2 m,
    and, when small (1.5 m or higher), come with its discs; a small ring (1.1 m or higher)
    that disagrees with three or more discs yields to them.  Colours are classified after a
    grey-world white balance that adapts like the brightness level.
    """

    name = "blob"

    def __init__(self, camera: CameraModel = AR_DRONE2_BOTTOM,
                 layout: PadLayout = PadLayout(), settings: BlobSettings = BlobSettings()):
        self.camera, self.layout, self.settings = camera, layout, settings
        self._state = _Adaptation()
        self._discs = {d.colour: d for d in layout.discs}
        # per disc colour: index, centre in image-oriented pad axes (complex), radius
        self._colour_index = {c: n for n, c in enumerate(self._discs)}
        self._obj_z = np.array([complex(-d.center[1], -d.center[0])
                                for d in self._discs.values()])
        self._radius = np.array([d.radius for d in self._discs.values()])
        lut = np.zeros(256, np.uint8)
        for index, (_, lo, hi) in enumerate(settings.hues, start=1):
            h = np.arange(256)
            lut[((h >= lo) | (h <= hi)) if lo > hi else ((h >= lo) & (h <= hi))] = index
        self._lut = lut

    def reset(self):
        self._state = _Adaptation()

    def detect(self, image: np.ndarray, t: float = 0.0) -> PadFix | None:
        _check_image(image, self.camera)
        if image.ndim != 3:
            raise ValueError("image: the colour detector needs a colour image")
        s, k = self.settings, self.settings.scale
        # nearest-neighbour subsampling: working pixel (i, j) is full pixel (k i, k j)
        small = cv2.resize(image, (image.shape[1] // k, image.shape[0] // k),
                           interpolation=cv2.INTER_NEAREST) if k > 1 else image
        st = self._state
        if s.white_balance and s.strict:
            # A colour cast (white balance, tinted light) moves every hue; the grey-world
            # model (the scene's mean is grey) undoes it, adapting at the level's rate.
            mean = np.array(cv2.mean(small)[:3]) + 1.0
            gains = mean.mean() / mean
            st.balance = gains if st.balance is None else \
                st.balance + s.adaptation * (gains - st.balance)
            small = cv2.convertScaleAbs(small * st.balance[None, None, :])
        hsv = cv2.cvtColor(small, cv2.COLOR_BGR2HSV)
        level = float(cv2.mean(hsv)[2])
        st.level = level if st.level is None else st.level + s.adaptation * (level - st.level)
        vmin = int(min(254, s.value_factor * st.level))
        # Colour index of every saturated, bright pixel (a hue LUT); the blobs are the outer
        # boundaries of the mask (with their holes); a blob's colour is the index of its
        # first pixel in raster order, where its boundary starts.
        mask = cv2.inRange(hsv, (0, s.min_saturation, vmin), (179, 255, 255))
        cidx = cv2.LUT(hsv[..., 0], self._lut)
        contours, hier = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
        found: dict = {}
        best: dict = {}
        names = [c for c, _, _ in s.hues]
        H, W = mask.shape
        for i, cnt in enumerate(contours):
            if hier[0, i, 3] != -1:
                continue  # a hole
            x, y, w, h = cv2.boundingRect(cnt)
            if not 0.5 < w / h < 2.0:
                continue
            holes = []
            child = hier[0, i, 2]
            while child != -1:
                holes.append(contours[child])
                child = hier[0, child, 0]
            area = pixel_count(cnt, holes)
            if area < s.min_area_px:
                continue
            ci = int(cidx[cnt[0, 0, 1], cnt[0, 0, 0]])
            if ci == 0:
                continue
            colour = names[ci - 1]
            fill = area / (w * h)
            if colour != "magenta" and (x == 0 or y == 0 or x + w >= W or y + h >= H):
                continue  # a disc the image cuts has a biased centroid
            ok = fill < 0.6 if colour == "magenta" else fill >= s.min_fill
            if ok:
                best.setdefault(colour, []).append((area, i, holes))
        for colour, cands in best.items():
            cands.sort(key=lambda c: -c[0])
            if colour == "magenta" and s.strict:
                for area, i, holes in cands[:3]:
                    ring = self._ring(contours[i], holes, (W, H), k)
                    if ring is not None:
                        found["ring"] = ring
                        break
            else:  # the thesis's blob finding (not strict): the largest blob of each colour
                found[colour] = [(self._centroid(contours[i]) * k, area * k * k)
                                 for area, i, _ in cands[:3 if s.strict else 1]]
        return self._fit(found, t, hsv[..., 2], k)

    @staticmethod
    def _centroid(cnt: np.ndarray) -> np.ndarray:
        """Centroid of a blob from its boundary polygon (a disc's, to a fraction of a px)."""
        m = cv2.moments(cnt)
        if m["m00"] <= 0:  # a blob one pixel thin: its boundary points
            return cnt.reshape(-1, 2).mean(0)
        return np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]])

    def _ring(self, outer: np.ndarray, holes: list, size, k: int):
        """Centre (px, full resolution) of a ring from its outer boundary, or None."""
        w, h = size
        outer = outer.reshape(-1, 2)
        u, v = outer[:, 0], outer[:, 1]
        inside = (u > 1) & (u < w - 2) & (v > 1) & (v < h - 2)
        pts = outer[inside]  # not on the image border
        if len(pts) < 12 or (not holes and inside.all()):
            return None  # (a ring without its hole must be one the image cuts open)
        if len(pts) > 240:  # a large ring: a subsample of its contour fits as well
            pts = pts[:: len(pts) // 240 + 1]
        # Fit in undistorted normalised coordinates (the lens bends the circle), in units of
        # focal length scaled to pixels so the tolerances below stay in pixels.
        xn = self.camera.pixel_to_normalized(pts * float(k)) * self.camera.fx
        inner, outer_r = self.layout.ring
        centre, radius = fit_circle(xn)
        dist = np.hypot(*(xn - centre).T)
        outer_arc = xn
        arcs = self._arcs(outer, inside, k)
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
        # the outer boundary of a ring is a circle (no smaller than the ring at 3.2 m, the
        # camera's range); anything else is not our ring
        if len(outer_arc) < 12 or (radius < 0.8 * outer_r * self.camera.fx / 3.2
                or np.median(np.abs(dist - radius)) > 0.1 * radius + 1.0):
            return None
        # ... and its closed hole is the layout's inner circle: a round logo with a hole of
        # another size is not our ring (the ratio survives the perspective of a small tilt)
        big_hole = max(holes, key=len).reshape(-1, 2) if holes else ()
        if len(big_hole) >= 12 and radius >= 12.0:
            _, r_hole = fit_circle(self.camera.pixel_to_normalized(big_hole * float(k))
                                    * self.camera.fx)
            if abs(r_hole / radius - inner / outer_r) > 0.05 + 1.0 * k / radius:
                return None
        # With its hole, the two concentric boundaries give the image of the ring's centre
        # under any tilt, where a circle's centre is off by the perspective (~1.5 px at
        # 0.3 m and 5 deg of tilt, growing with the radius squared).  Only for a large ring:
        # a small one's conics are too noisy (and its circle is good); a ring cut open
        # leaves two short arcs, too little for two conics: its circle stands.
        hole = max(holes, key=len).reshape(-1, 2) if holes and radius >= 60.0 else ()
        if len(hole) >= 24:
            hole = hole[:: len(hole) // 240 + 1]
            c2 = concentric_centre(
                outer_arc, self.camera.pixel_to_normalized(hole * float(k)) * self.camera.fx)
            if c2 is not None and np.hypot(*(c2 - centre)) < 0.1 * radius + 2.0:
                centre = c2
        centre = self.camera.normalized_to_pixel(centre / self.camera.fx)[0]
        # a ring has a hole: the centre is not on the blob (inside a hole, or outside the
        # outer boundary when the image cuts the ring open)
        c = (float(centre[0]) / k, float(centre[1]) / k)
        if (cv2.pointPolygonTest(outer, c, False) > 0
                and not any(cv2.pointPolygonTest(hl, c, False) > 0 for hl in holes)):
            return None
        return centre, radius

    def _arcs(self, outer: np.ndarray, inside: np.ndarray, k: int) -> list:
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
        return [cam.pixel_to_normalized(outer[r] * float(k)) * cam.fx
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
        obj = {c: np.array([-d.center[1], -d.center[0]]) for c, d in self._discs.items()}
        flat = [(c, px, area) for c in self._discs if c in found for px, area in found[c]]
        if len(flat) < 2:
            return None
        xns = cam.pixel_to_normalized(np.array([px for _, px, _ in flat]))
        # Pair hypotheses in complex form: img = z obj + c0 (z = scale e^{i angle}), all
        # pairs of candidates of two colours at once.
        ci = np.array([self._colour_index[c] for c, _, _ in flat])
        oz = self._obj_z[ci]
        iz = xns[:, 0] + 1j * xns[:, 1]
        rr = np.sqrt(np.array([a for _, _, a in flat]) / math.pi) / cam.fx
        rad = self._radius[ci]
        I, J = np.triu_indices(len(flat), 1)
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
            at_ring = np.abs(c0 - complex(ring_n[0], ring_n[1])) < 0.03 * np.abs(z)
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
        fit = self._similarity(np.array([obj[c] for c in colours]),
                               np.array([best[c][0] for c in colours]))
        return fit, colours

    def _fit(self, found: dict, t: float, value: np.ndarray, k: int) -> PadFix | None:
        cam = self.camera
        if not self.settings.strict:
            # The thesis: the centre pixel of the blobs found, no model of the pattern.
            if not found:
                return None
            centre_px = np.mean([c[0][0] for c in found.values()], axis=0)
            return PadFix(t, centre_px, None, np.eye(2), None, tuple(found), self.name)
        centre_px = yaw = None
        used: list[str] = []
        ring = found.pop("ring", None)
        discs = None
        if ring is not None:
            ring_n = cam.pixel_to_normalized(np.asarray(ring[0], dtype=float)[None])[0]
            discs = self._discs_fit(found, ring_n)
            if discs is None:
                other = self._discs_fit(found)
                if other is not None and len(other[1]) >= 3:
                    ring = None  # three or more discs agree elsewhere: not our ring
                    discs = other
                elif ring[1] < self.layout.ring[1] * cam.fx / 1.5:
                    # a ring this small means 1.5 m or higher, where the discs around it
                    # would be in view: alone, it is a round thing on the floor
                    ring = None
        else:
            discs = self._discs_fit(found)
        if ring is not None:
            found["ring"] = ring[0]
        if discs is not None and "ring" not in found and len(discs[1]) == 2:
            # Two discs and no ring: only a pad whose centre is out of view (else the ring
            # would be seen) with its black paint between the two discs.
            (scale, R, centre_n), colours = discs
            c_px = cam.normalized_to_pixel(centre_n)[0]
            pa, pb = (np.array([-self._discs[c].center[1], -self._discs[c].center[0]])
                      for c in colours)
            mid = cam.normalized_to_pixel(centre_n + scale * (0.5 * (pa + pb)) @ R.T)[0]
            mu, mv = np.round(mid / k).astype(int)
            dark = (0 <= mv < value.shape[0] and 0 <= mu < value.shape[1]
                    and value[mv, mu] < 0.6 * self._state.level)
            if cam.in_image(c_px, 10.0)[0] or not dark:
                discs = None
        if discs is not None:
            (scale, R, centre_n), colours = discs
            centre_px = cam.normalized_to_pixel(centre_n)[0]
            ahead = cam.normalized_to_pixel(centre_n + scale * np.array([0.0, -0.1]) @ R.T)[0]
            yaw = _image_yaw(ahead - centre_px)
            used = colours
        if "ring" in found:
            # The ring sits at the centre: its fit is exact where the discs' similarity fit
            # ignores perspective (a few px at 5 deg of tilt); the discs then give the yaw.
            # But a small ring (1.1 m or higher) is a few pixels of blurred rim, which a glare
            # or a reflection moves; there three or more discs that agree are better.
            ring_px = np.asarray(found["ring"], dtype=float)
            small = ring[1] < self.layout.ring[1] * cam.fx / 1.1
            if not (small and centre_px is not None and len(used) >= 3
                    and np.hypot(*(ring_px - centre_px)) > 1.5):
                centre_px = ring_px
                used = used + ["ring"]
        if centre_px is None:
            return None
        var = 0.5 if len(used) > 1 else 1.0  # px^2 (see the calibration in measurement.py)
        yaw_var = math.radians(3.0) ** 2 if yaw is not None else None
        return PadFix(t, np.asarray(centre_px, dtype=float), yaw, np.eye(2) * var, yaw_var,
                      tuple(used), self.name)
