"""The detectors' geometry: the centre of concentric rings from conics, circles and arcs
fitted to their edges (least squares, numpy), and plane homographies."""

from __future__ import annotations

import math

import numpy as np

def fit_conic(points: np.ndarray) -> np.ndarray | None:
    """Algebraic least-squares conic through points (N, 2) (Hartley-normalised): the 3x3
    symmetric matrix ``C`` of ``[x y 1] C [x y 1]' = 0``, or None unless an ellipse."""
    m = points.mean(0)
    d = points - m
    sc = math.sqrt(2.0) / max(float(np.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2))), 1e-12)
    x, y = d[:, 0] * sc, d[:, 1] * sc
    D = np.column_stack([x * x, x * y, y * y, x, y, np.ones_like(x)])
    a, b, c, dd, e, f = np.linalg.eigh(D.T @ D)[1][:, 0]
    if b * b - 4.0 * a * c >= 0.0:
        return None
    Cn = np.array([[a, b / 2, dd / 2], [b / 2, c, e / 2], [dd / 2, e / 2, f]])
    T = np.array([[sc, 0.0, -sc * m[0]], [0.0, sc, -sc * m[1]], [0.0, 0.0, 1.0]])
    return T.T @ Cn @ T


def concentric_centre(outer: np.ndarray, inner: np.ndarray) -> np.ndarray | None:
    """Image of the common centre of two concentric circles from points on their images.

    With conics ``C1`` (outer) and ``C2`` (inner), the centre's image is the eigenvector of
    ``C2^-1 C1`` of its simple eigenvalue (the other two are equal): it has the same polar
    line, the image of the line at infinity of the circles' plane, for both conics."""
    C1, C2 = fit_conic(outer), fit_conic(inner)
    if C1 is None or C2 is None:
        return None
    w, V = np.linalg.eig(np.linalg.solve(C2, C1))
    if np.max(np.abs(w.imag)) > 1e-9 * np.max(np.abs(w)):
        return None
    w = w.real
    i = int(np.argmax([abs(w[j] - 0.5 * (w[(j + 1) % 3] + w[(j + 2) % 3])) for j in range(3)]))
    v = V[:, i].real
    if abs(v[2]) < 1e-12:
        return None
    return v[:2] / v[2]


def fit_circle(points: np.ndarray):
    """Algebraic (Kasa) least-squares circle through points (N, 2): centre, radius.
    In coordinates centred on the points' mean its normal equations for the centre are 2x2,
    ``[Suu Suv; Suv Svv] c = (Suuu + Suvv, Svvv + Svuu) / 2``, solved by Cramer's rule."""
    m = points.sum(0) / len(points)
    u, v = points[:, 0] - m[0], points[:, 1] - m[1]
    uu, vv = u * u, v * v
    suu, svv, suv = float(uu.sum()), float(vv.sum()), float(u @ v)
    r = uu + vv
    bu, bv = 0.5 * float(u @ r), 0.5 * float(v @ r)
    det = suu * svv - suv * suv
    if det == 0.0:
        return m.copy(), 0.0
    cu, cv = (bu * svv - bv * suv) / det, (suu * bv - suv * bu) / det
    r2 = cu * cu + cv * cv + (suu + svv) / len(u)
    return np.array([cu + m[0], cv + m[1]]), math.sqrt(r2)


def median(a: np.ndarray) -> float:
    """The median of a 1-D array (a partition: numpy's median costs ten times as much on the
    few hundred points of a contour)."""
    n = len(a)
    h = n // 2
    p = np.partition(a, h if n % 2 else (h - 1, h))
    return float(p[h]) if n % 2 else 0.5 * float(p[h - 1] + p[h])


def fit_two_arcs(outer: np.ndarray, inner: np.ndarray, ratio: float):
    """Concentric circles of radii R (``outer`` points) and ``ratio`` R (``inner``), jointly
    (Kasa, linear): centre, R.  ``x^2 + y^2 = 2 a x + 2 b y + d`` on the outer circle and
    ``... + d - (1 - ratio^2) R^2`` on the inner one."""
    pts = np.vstack([outer, inner])
    m = pts.mean(0)
    x, y = pts[:, 0] - m[0], pts[:, 1] - m[1]
    is_in = np.r_[np.zeros(len(outer)), np.ones(len(inner))]
    A = np.column_stack([2 * x, 2 * y, np.ones_like(x), -is_in])
    a, b, d, e = np.linalg.lstsq(A, x * x + y * y, rcond=None)[0]
    r2 = e / (1.0 - ratio * ratio) if len(inner) else d + a * a + b * b
    return np.array([a + m[0], b + m[1]]), math.sqrt(max(r2, 0.0))


def homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray | None:
    """Least-squares homography ``dst ~ H src`` (``H[2, 2] = 1``) from N >= 4 point pairs
    (N, 2), the algebraic DLT's normal equations (8 x 8).  Without Hartley's normalisation:
    for coordinates of order 0.1-1 on both sides (a pad's metres, normalised image
    coordinates) they are well conditioned; 25 us against OpenCV's 55-85 us (its LM
    refinement moves the result by < 1e-6).  None if the points are degenerate."""
    X, Y = src[:, 0], src[:, 1]
    x, y = dst[:, 0], dst[:, 1]
    A = np.zeros((2 * len(src), 8))
    A[0::2, 0], A[0::2, 1], A[0::2, 2] = X, Y, 1.0
    A[1::2, 3], A[1::2, 4], A[1::2, 5] = X, Y, 1.0
    A[0::2, 6], A[0::2, 7] = -x * X, -x * Y
    A[1::2, 6], A[1::2, 7] = -y * X, -y * Y
    try:
        h = np.linalg.solve(A.T @ A, A.T @ dst.reshape(-1))
    except np.linalg.LinAlgError:  # (three of four points in a line)
        return None
    return np.append(h, 1.0).reshape(3, 3)


def apply_homography(H: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Points (N, 2) through the homography ``H``."""
    q = p @ H[:2, :2].T + H[:2, 2]
    w = p @ H[2, :2] + H[2, 2]
    return q / w[:, None]


def plane_yaw(H: np.ndarray, axis) -> float:
    """Yaw (rad) of a plane's direction ``axis`` (in ``H``'s input coordinates) in the body
    frame of the camera, from the plane's homography ``H`` into undistorted normalised
    coordinates: ``H ~ [r1 r2 t]`` of the plane's axes in the optical frame, so the direction
    is ``H[:, :2] @ axis`` in 3-D (the image of the direction is bent by the perspective; the
    3-D axis is not).  Optical -> body (FLU): x_opt = -y, y_opt = -x, z_opt = -z."""
    d = H[:, :2] @ np.asarray(axis, dtype=float)
    return math.atan2(-d[0], -d[1])
