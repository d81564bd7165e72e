"""The blob detector's compiled kernels (numba): the blobs' shape and colour
(:func:`classify`), the test and fit of the magenta ring (:func:`ring_test`) and the choice
of one disc per colour (:func:`discs_fit`), each in one call, where numpy's per-call cost on
a few hundred contour points or a few dozen candidates was most of a frame's time (issue
31).  The undistortion is OpenCV's ``undistortPoints``
(its five fixed-point steps, tested against it), the point test ``pointPolygonTest``'s and
the area ``contourArea``'s."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .fitting import (concentric_centre, fit_circle, fit_two_arcs, homography, median,
                      similarity, solve)

NONE, WHOLE, BROKEN = 0, 1, 2  # what :func:`ring_test` found


@njit(cache=True)
def undistort(px, k, ox, oy, cam, scale):
    """Working pixels (N, 2) at scale ``k`` from ``(ox, oy)`` -> ideal normalised coordinates
    x ``scale``.  ``cam``: fx, fy, cx, cy, k1, k2, p1, p2, k3.
    OpenCV's ``undistortPoints``: five fixed-point steps (its default criteria)."""
    fx, fy, cx, cy, k1, k2, p1, p2, k3 = cam
    out = np.empty((px.shape[0], 2))
    for i in range(px.shape[0]):
        x0 = (px[i, 0] * k + ox - cx) * (1.0 / fx)
        y0 = (px[i, 1] * k + oy - cy) * (1.0 / fy)
        x, y = x0, y0
        for _ in range(5):
            r2 = x * x + y * y
            icdist = 1.0 / (1.0 + ((k3 * r2 + k2) * r2 + k1) * r2)
            if icdist < 0.0:
                x, y = x0, y0
                break
            dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
            dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
            x, y = (x0 - dx) * icdist, (y0 - dy) * icdist
        out[i, 0], out[i, 1] = x * scale, y * scale
    return out


@njit(cache=True)
def _distances(p, c):
    d = np.empty(p.shape[0])
    for i in range(p.shape[0]):
        d[i] = math.hypot(p[i, 0] - c[0], p[i, 1] - c[1])
    return d


@njit(cache=True)
def _area(c):
    """``contourArea`` of an integer contour (N, 2): the shoelace's |sum| / 2."""
    a, n = 0.0, c.shape[0]
    for i in range(n):
        j = i - 1 if i else n - 1
        a += float(c[j, 0]) * float(c[i, 1]) - float(c[i, 0]) * float(c[j, 1])
    return abs(a) * 0.5


@njit(cache=True)
def inside_contour(c, x, y):
    """``pointPolygonTest(c, (x, y), False) > 0``: strictly inside the integer contour (N, 2)
    by the crossing count (a point on an edge is not inside)."""
    x, y = np.float32(x), np.float32(y)  # (OpenCV's Point2f)
    n, counter = c.shape[0], 0
    vx, vy = float(c[n - 1, 0]), float(c[n - 1, 1])
    for i in range(n):
        v0x, v0y = vx, vy
        vx, vy = float(c[i, 0]), float(c[i, 1])
        if (v0y <= y and vy <= y) or (v0y > y and vy > y) or (v0x < x and vx < x):
            if y == vy and (x == vx or (y == v0y and ((v0x <= x <= vx) or (vx <= x <= v0x)))):
                return False
            continue
        dist = (y - v0y) * (vx - v0x) - (x - v0x) * (vy - v0y)
        if dist == 0.0:
            return False
        if vy < v0y:
            dist = -dist
        counter += dist > 0.0
    return counter % 2 == 1


@njit(cache=True)
def classify(stats, cents, labels, hsv, lut, min_area, min_fill, max_disc, strict):
    """The blobs worth a look (``connectedComponentsWithStats``' ``stats``, ``cents`` and
    ``labels`` of the working image ``hsv``): of the right size and aspect, and round (a
    disc: fill >= ``min_fill``, not cut by the image's edge, no larger than ``max_disc``
    px^2 unless not ``strict``) or not (a ring: fill < 0.6).  Returns their labels, hue
    classes (``lut`` of the hue at the centroid; a blob whose centroid is not on it, a ring,
    takes its first pixel's in raster order, on its top row; 0 for none), fills and whether
    they are disc-like."""
    n = stats.shape[0]
    H, W = labels.shape
    labs, colour = np.empty(n, np.int64), np.zeros(n, np.int64)
    fills, discs = np.empty(n), np.empty(n, np.bool_)
    m = 0
    for lab in range(1, n):  # (0: the background)
        bx, by, bw, bh, area = stats[lab, 0], stats[lab, 1], stats[lab, 2], stats[lab, 3], \
            stats[lab, 4]
        fill = area / (bw * bh)
        cut = bx == 0 or by == 0 or bx + bw >= W or by + bh >= H
        disc = fill >= min_fill and not cut and (area <= max_disc or not strict)
        if not (area >= min_area and 2 * bw > bh and 2 * bh > bw and (disc or fill < 0.6)):
            continue
        cu, cv = int(np.rint(cents[lab, 0])), int(np.rint(cents[lab, 1]))
        if labels[cv, cu] == lab:
            colour[m] = lut[hsv[cv, cu, 0]]
        elif fill < 0.6:
            for x in range(bx, bx + bw):
                if labels[by, x] == lab:
                    colour[m] = lut[hsv[by, x, 0]]
                    break
        labs[m], fills[m], discs[m] = lab, fill, disc
        m += 1
    return labs[:m], colour[:m], fills[:m], discs[:m]


@njit(cache=True)
def ring_test(outer, holes, starts, w, h, k, ox, oy, cam, inner, outer_r):
    """A ring from its outer boundary (integer contour (N, 2), working pixels) and its holes
    (``holes[starts[i]:starts[i + 1]]``): ``(kind, u, v, radius)``, the centre in full-resolution
    pixels, ``kind`` :data:`NONE` (not our ring), :data:`WHOLE` or :data:`BROKEN` (no hole: a C,
    which only discs that agree make our ring).  The checks are those the
    :class:`~.blob.BlobDetector` docstring lists for a ring."""
    fx = cam[0]
    n = outer.shape[0]
    inside = np.empty(n, np.bool_)
    for i in range(n):
        u, v = outer[i, 0], outer[i, 1]
        inside[i] = u > 1 and u < w - 2 and v > 1 and v < h - 2
    pts = outer[inside]  # not on the image border
    if pts.shape[0] < 12:
        return NONE, 0.0, 0.0, 0.0
    if pts.shape[0] > 120:  # a large ring: a subsample of its contour fits as well
        pts = pts[:: pts.shape[0] // 120 + 1]
    # Fit in undistorted normalised coordinates (the lens bends the circle), in units of
    # focal length scaled to pixels so the tolerances below stay in pixels.
    xn = undistort(pts, k, ox, oy, cam, fx)
    centre, radius = fit_circle(xn)
    dist = _distances(xn, centre)
    # a glare or a reflection bulges part of the rim: refit on the points on the circle
    for _ in range(3):
        off = np.abs(dist - radius)
        keep = off <= max(float(k), 2.0 * median(off))
        if keep.all() or keep.sum() < 12:
            break
        centre, radius = fit_circle(xn[keep])
        dist = _distances(xn, centre)
    outer_arc = xn
    opened = False  # the image cuts the ring's hole open: its inner arc is seen
    if inside.any() and not inside.all():
        # A ring the image cuts open has one boundary along both its arcs (the runs of
        # boundary between the image's edges, each of at least 8 points): each run's own
        # circle says which it is; the two kinds are fitted as concentric circles of the
        # layout's ratio.
        first = np.argmin(inside)  # a border point: the runs do not wrap around it
        order = np.empty(n, np.int64)
        for i in range(n):
            order[i] = (first + i) % n
        # the runs [lo, hi) of order, their points undistorted one after the other
        lo_hi = np.empty((n, 2), np.int64)
        runs, lo = 0, -1
        for j in range(n + 1):
            if j < n and inside[order[j]]:
                if lo < 0:
                    lo = j
            elif lo >= 0:
                if j - lo >= 8:
                    lo_hi[runs, 0], lo_hi[runs, 1] = lo, j
                    runs += 1
                lo = -1
        if runs >= 2:
            arcs = undistort(outer[order], k, ox, oy, cam, fx)
            radii = np.empty(runs)
            for r in range(runs):
                radii[r] = fit_circle(arcs[lo_hi[r, 0]:lo_hi[r, 1]])[1]
            rmax, rmin = radii.max(), radii.min()
            cut = math.sqrt(rmax * rmin)
            is_out = radii >= cut
            n_out = n_in = 0
            for r in range(runs):
                if is_out[r]:
                    n_out += lo_hi[r, 1] - lo_hi[r, 0]
                else:
                    n_in += lo_hi[r, 1] - lo_hi[r, 0]
            if rmax > 1.1 * rmin and n_out >= 12:
                outs, ins = np.empty((n_out, 2)), np.empty((n_in, 2))
                io = ii = 0
                for r in range(runs):
                    m = lo_hi[r, 1] - lo_hi[r, 0]
                    if is_out[r]:
                        outs[io:io + m] = arcs[lo_hi[r, 0]:lo_hi[r, 1]]
                        io += m
                    else:
                        ins[ii:ii + m] = arcs[lo_hi[r, 0]:lo_hi[r, 1]]
                        ii += m
                centre, radius = fit_two_arcs(outs, ins, inner / outer_r)
                outer_arc = outs
                dist = _distances(outer_arc, centre)
                opened = n_in > 0
    # the ring's hole, not pinholes of noise: a quarter of the layout's inner circle
    least = 0.25 * math.pi * (radius * inner / outer_r / k) ** 2
    kept, areas, n_kept = np.empty(len(starts), np.int64), np.empty(len(starts)), 0
    for i in range(len(starts) - 1):
        a = _area(holes[starts[i]:starts[i + 1]])
        if a >= least:
            kept[n_kept], areas[n_kept] = i, a
            n_kept += 1
    kept, areas = kept[:n_kept], areas[:n_kept]
    kind = WHOLE
    if not n_kept and not opened:
        # no hole: the image cuts it without its inner arc (a disc), or a thin ring a
        # shadow breaks (a C around most of its circle)
        bins = np.zeros(12, np.int64)
        for i in range(xn.shape[0]):
            a = math.atan2(xn[i, 1] - centre[1], xn[i, 0] - centre[0])
            bins[int((a + math.pi) / (2 * math.pi) * 12) % 12] = 1
        if not inside.all() or bins.sum() < 10:
            return NONE, 0.0, 0.0, 0.0
        kind = BROKEN
    # the outer boundary of a ring is a circle (no smaller than the ring at 3.2 m, the
    # camera's range); anything else is not our ring
    if outer_arc.shape[0] < 12 or (radius < 0.8 * outer_r * fx / 3.2
                                   or median(np.abs(dist - radius)) > 0.1 * radius + 1.0):
        return NONE, 0.0, 0.0, 0.0
    # ... and its closed hole is the layout's inner circle: a round logo with a hole of
    # another size is not our ring (the ratio survives the perspective of a small tilt)
    # (one round hole: a logo's word across its centre splits the hole in parts)
    big = -1  # the longest hole (the first of them)
    for i in kept:
        if big < 0 or starts[i + 1] - starts[i] > starts[big + 1] - starts[big]:
            big = i
    if big >= 0:
        hole = holes[starts[big]:starts[big + 1]]
        m = hole.shape[0]
        sub = hole[:: m // 120 + 1] if m > 120 else hole
        if sub.shape[0] >= 12 and radius >= 12.0:
            xh = undistort(sub, k, ox, oy, cam, fx)
            c_hole, r_hole = fit_circle(xh)
            if (abs(r_hole / radius - inner / outer_r) > 0.05 + 1.0 * k / radius
                    or areas.max() < 0.8 * areas.sum()
                    or median(np.abs(_distances(xh, c_hole) - r_hole))
                    > 0.1 * r_hole + 1.0):
                return NONE, 0.0, 0.0, 0.0
        # With its hole, the two concentric boundaries give the image of the ring's centre
        # under any tilt, where a circle's centre is off by the perspective (~1.5 px at
        # 0.3 m and 5 deg of tilt, growing with the radius squared).  Only for a large
        # ring: a small one's conics are too noisy (and its circle is good); a ring cut
        # open leaves two short arcs, too little for two conics: its circle stands.
        if radius >= 60.0 and m >= 24:
            c2 = concentric_centre(outer_arc, undistort(hole[:: m // 120 + 1], k, ox, oy, cam, fx))
            if c2 is not None and math.hypot(c2[0] - centre[0], c2[1] - centre[1]) < (
                    0.1 * radius + 2.0):
                centre = c2
    # to pixels (the camera's distortion)
    fy, cx, cy, k1, k2, p1, p2, k3 = cam[1], cam[2], cam[3], cam[4], cam[5], cam[6], cam[7], cam[8]
    x, y = centre[0] / fx, centre[1] / fx
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    u = fx * (x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)) + cx
    v = fy * (y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y) + cy
    # a ring has a hole: the centre is not on the blob (inside a hole, or outside the
    # outer boundary when the image cuts the ring open)
    cu, cv = (u - ox) / k, (v - oy) / k
    if inside_contour(outer, cu, cv):
        on_blob = True
        for i in kept:
            if inside_contour(holes[starts[i]:starts[i + 1]], cu, cv):
                on_blob = False
        if on_blob:
            return NONE, 0.0, 0.0, 0.0
    return kind, u, v, radius


_TEN_DEG = math.radians(10.0)


@njit(cache=True)
def discs_fit(colour, px, area, obj_z, radius, cam, ring_x, ring_y, use_ring):
    """One candidate per colour consistent with the layout (:meth:`BlobDetector._discs_fit`):
    candidates of colour ``colour`` (layout index), pixel ``px`` (N, 2) and area (px^2); the
    layout's discs at ``obj_z`` (complex, image-oriented pad axes) of ``radius``.  Every pair
    of candidates of two colours proposes a similarity (complex ``img = z obj + c0``), the
    first that explains most colours (position within 5 %, size within 0.6-1.6) wins; with
    the ring (``use_ring``, its centre normalised) it must put the pad's centre there
    (within 6 cm), without it hypotheses that tie but turn by more than 10 deg give none.
    Returns ``(ok, H, colours)``: the map pad -> normalised image (a similarity from two
    discs, affine from three, the homography from four) and the colours used, in the order
    of the candidates (by colour, then rank)."""
    none = (False, np.eye(3), np.zeros(0, np.int64))
    n = colour.shape[0]
    if n < 2:
        return none
    order, m = np.empty(n, np.int64), 0  # by colour, each colour's ranks kept
    for c in range(len(obj_z)):
        for i in range(n):
            if colour[i] == c:
                order[m] = i
                m += 1
    order, n = order[:m], m
    ci = colour[order]
    xn = undistort(px[order], 1.0, 0.0, 0.0, cam, 1.0)
    iz = xn[:, 0] + 1j * xn[:, 1]
    oz = obj_z[ci]
    rad = radius[ci]
    rr = np.sqrt(area[order] / math.pi) / cam[0]
    ring = complex(ring_x, ring_y)
    best_p, best_n = -1, 1
    n_col = np.zeros(n * n, np.int64)
    zs = np.zeros(n * n, np.complex128)
    for i in range(n):
        for j in range(i + 1, n):
            if ci[i] == ci[j]:
                continue
            p = i * n + j
            z = (iz[j] - iz[i]) / (oz[j] - oz[i])
            s = abs(z)
            c0 = iz[i] - z * oz[i]
            zs[p] = z
            if use_ring and not abs(c0 - ring) < 0.06 * s:
                continue
            seen = 0
            for c in range(n):
                if (abs(z * oz[c] + c0 - iz[c]) < 0.05 * s and rr[c] > 0.6 * s * rad[c]
                        and rr[c] < 1.6 * s * rad[c]):
                    seen |= 1 << ci[c]
            m = 0
            while seen:
                m += seen & 1
                seen >>= 1
            n_col[p] = m
            if m > best_n:
                best_p, best_n = p, m
    if best_p < 0:  # (no pair explains two colours)
        return none
    zb = zs[best_p]
    if not use_ring:
        for p in range(n * n):
            if n_col[p] == best_n and abs(np.angle(zs[p] / zb)) > _TEN_DEG:
                return none  # two readings of the colours: no yaw rather than a wrong one
    i = best_p // n
    c0 = iz[i] - zb * oz[i]
    s = abs(zb)
    pick = -np.ones(len(obj_z), np.int64)  # per colour, the candidate of least error
    err = np.full(len(obj_z), np.inf)
    colours, m = np.empty(len(obj_z), np.int64), 0  # in the order of their candidates
    for c in range(n):
        e = abs(zb * oz[c] + c0 - iz[c])
        if e < 0.05 * s and rr[c] > 0.6 * s * rad[c] and rr[c] < 1.6 * s * rad[c]:
            if pick[ci[c]] < 0:
                colours[m] = ci[c]
                m += 1
            if e < err[ci[c]]:
                pick[ci[c]], err[ci[c]] = c, e
    colours = colours[:m]
    o, q = np.empty((m, 2)), np.empty((m, 2))
    for r in range(m):
        o[r, 0], o[r, 1] = obj_z[colours[r]].real, obj_z[colours[r]].imag
        q[r] = xn[pick[colours[r]]]
    # The map pad -> image: a similarity from two discs; the perspective of a tilted
    # camera (~3 px at 2 m and 11 deg) needs more: an affine map from three discs, the
    # plane's homography from four (each exact: no dof is left to average noise).
    if m == 4:
        H = homography(o, q)
        if H is None:
            return none
        return True, H, colours
    if m == 3:
        M = np.ones((3, 3))
        M[:, :2] = o
        H = np.eye(3)
        H[:2] = solve(M, q)[0].T
        return True, H, colours
    return True, similarity(o, q), colours


def _compile(part: int) -> None:
    """Compile (and cache) half of the kernels, with the types the detectors pass."""
    cam = np.zeros(9)
    cam[:4] = 700.0, 700.0, 320.0, 180.0
    if part == 0:
        square = np.array([[10, 10], [10, 40], [40, 40], [40, 10]], np.int32)
        ring_test(square, square.copy(), np.array([0, 4], np.int64), 320, 180, 2.0, 0.0, 0.0,
                  cam, 0.04, 0.05)
    else:
        classify(np.ones((2, 5), np.int32), np.zeros((2, 2)), np.zeros((4, 4), np.uint16),
                 np.zeros((4, 4, 3), np.uint8), np.zeros(256, np.uint8), 6, 0.55, 100.0, True)
        discs_fit(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0),
                  np.zeros(4, np.complex128), np.zeros(4), cam, 0.0, 0.0, False)
        homography(np.eye(4, 2), np.eye(4, 2))  # (the fiducial detector's, from Python)


def warm() -> None:
    """Compile every kernel into numba's cache (``__pycache__`` beside this file), the two
    halves in two processes: ~30 s of one core on a fresh clone, then ~0.3 s to load."""
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(2) as pool:
        list(pool.map(_compile, (0, 1)))


if __name__ == "__main__":
    warm()
