"""The detectors' geometry: the centre of concentric rings from conics, circles and arcs
fitted to their edges (least squares; compiled by numba: the blob detector calls them on
every frame), and plane homographies."""

from __future__ import annotations

import cmath
import math

import numpy as np
from numba import njit

# Small dense linear algebra and the median by hand: numba's numpy.linalg, matmul and
# median took most of these kernels' compile time (tests/test_vision_kernels.py checks each
# against numpy).

@njit(cache=True)
def gram(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A.T @ B`` (A (n, p), B (n, q))."""
    out = np.zeros((A.shape[1], B.shape[1]))
    for k in range(A.shape[0]):
        for i in range(A.shape[1]):
            a = A[k, i]
            for j in range(B.shape[1]):
                out[i, j] += a * B[k, j]
    return out


@njit(cache=True)
def _select(a: np.ndarray, k: int) -> float:
    """The k-th smallest of ``a`` (reordered in place; Hoare's selection)."""
    lo, hi = 0, len(a) - 1
    while lo < hi:
        pivot = a[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                a[i], a[j] = a[j], a[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            break
    return a[k]


@njit(cache=True)
def median(a: np.ndarray) -> float:
    """The median of a 1-D array (not changed)."""
    b = a.copy()
    n = len(b)
    h = n // 2
    if n % 2:
        return _select(b, h)
    return 0.5 * (_select(b, h - 1) + _select(b, h))


@njit(cache=True)
def solve(A: np.ndarray, B: np.ndarray):
    """``X`` of ``A X = B`` (A (n, n), B (n, m)) by Gaussian elimination with partial
    pivoting, and whether ``A`` was regular (a zero pivot: not)."""
    n = A.shape[0]
    M, X = A.copy(), B.copy()
    for col in range(n):
        piv = col
        for r in range(col + 1, n):
            if abs(M[r, col]) > abs(M[piv, col]):
                piv = r
        if M[piv, col] == 0.0:
            return X, False
        if piv != col:
            for j in range(n):
                M[col, j], M[piv, j] = M[piv, j], M[col, j]
            for j in range(X.shape[1]):
                X[col, j], X[piv, j] = X[piv, j], X[col, j]
        for r in range(col + 1, n):
            f = M[r, col] / M[col, col]
            for j in range(col, n):
                M[r, j] -= f * M[col, j]
            for j in range(X.shape[1]):
                X[r, j] -= f * X[col, j]
    for col in range(n - 1, -1, -1):
        for j in range(X.shape[1]):
            acc = X[col, j]
            for c in range(col + 1, n):
                acc -= M[col, c] * X[c, j]
            X[col, j] = acc / M[col, col]
    return X, True


@njit(cache=True)
def smallest_eigenvector(S: np.ndarray) -> np.ndarray:
    """The unit eigenvector of the least eigenvalue of the symmetric matrix ``S`` (cyclic
    Jacobi rotations until the off-diagonal part vanishes against the diagonal)."""
    n = S.shape[0]
    A, V = S.copy(), np.eye(n)
    for _ in range(50):
        off = diag = 0.0
        for p in range(n):
            diag += A[p, p] * A[p, p]
            for q in range(p + 1, n):
                off += A[p, q] * A[p, q]
        if off <= 1e-32 * diag:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                if A[p, q] == 0.0:
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * A[p, q])
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    akp, akq = A[k, p], A[k, q]
                    A[k, p], A[k, q] = c * akp - s * akq, s * akp + c * akq
                for k in range(n):
                    apk, aqk = A[p, k], A[q, k]
                    A[p, k], A[q, k] = c * apk - s * aqk, s * apk + c * aqk
                for k in range(n):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p], V[k, q] = c * vkp - s * vkq, s * vkp + c * vkq
    i = 0
    for j in range(1, n):
        if A[j, j] < A[i, i]:
            i = j
    return V[:, i].copy()


@njit(cache=True)
def fit_conic(points: np.ndarray):
    """Algebraic least-squares conic through points (N, 2) (Hartley-normalised): the 3x3
    symmetric matrix ``C`` of ``[x y 1] C [x y 1]' = 0`` and whether it is an ellipse."""
    n = points.shape[0]
    mx, my = points[:, 0].sum() / n, points[:, 1].sum() / n
    ss = 0.0
    for i in range(n):
        ss += (points[i, 0] - mx) ** 2 + (points[i, 1] - my) ** 2
    sc = math.sqrt(2.0) / max(math.sqrt(ss / n), 1e-12)
    D = np.empty((n, 6))
    for i in range(n):
        x, y = (points[i, 0] - mx) * sc, (points[i, 1] - my) * sc
        D[i, 0], D[i, 1], D[i, 2], D[i, 3], D[i, 4], D[i, 5] = x * x, x * y, y * y, x, y, 1.0
    v = smallest_eigenvector(gram(D, D))
    a, b, c, dd, e, f = v[0], v[1], v[2], v[3], v[4], v[5]
    Cn = np.array([[a, b / 2, dd / 2], [b / 2, c, e / 2], [dd / 2, e / 2, f]])
    T = np.array([[sc, 0.0, -sc * mx], [0.0, sc, -sc * my], [0.0, 0.0, 1.0]])
    return gram(T, gram(Cn, T)), b * b - 4.0 * a * c < 0.0  # T' Cn T (Cn symmetric)


@njit(cache=True)
def cubic_roots(b: float, c: float, d: float) -> np.ndarray:
    """The three (complex) roots of ``x^3 + b x^2 + c x + d`` (Cardano, in complex
    arithmetic so that three real roots come out too)."""
    p = c - b * b / 3.0
    q = 2.0 * b ** 3 / 27.0 - b * c / 3.0 + d
    r = cmath.sqrt(complex(q * q / 4.0 + p ** 3 / 27.0))
    # (of -q/2 +- r the larger: the smaller is a difference of near-equal numbers)
    u3 = -q / 2.0 + r if abs(-q / 2.0 + r) >= abs(-q / 2.0 - r) else -q / 2.0 - r
    u = u3 ** (1.0 / 3.0)
    out = np.empty(3, np.complex128)
    w = complex(-0.5, math.sqrt(3.0) / 2.0)
    for k in range(3):
        uk = u * w ** k
        out[k] = (uk - p / (3.0 * uk) if abs(uk) > 1e-300 else 0.0) - b / 3.0
    return out


@njit(cache=True)
def concentric_centre(outer: np.ndarray, inner: np.ndarray) -> np.ndarray | None:
    """Image of the common centre of two concentric circles from points on their images.

    With conics ``C1`` (outer) and ``C2`` (inner), the centre's image is the eigenvector of
    ``M = C2^-1 C1`` of its simple eigenvalue (the other two are equal): it has the same
    polar line, the image of the line at infinity of the circles' plane, for both conics.
    The eigenvalues are the roots of M's characteristic cubic; complex ones give None (the
    cubic gives a double root to sqrt(eps) only: imaginary parts under 1e-6 of the roots'
    size are rounding)."""
    (C1, ellipse1), (C2, ellipse2) = fit_conic(outer), fit_conic(inner)
    if not (ellipse1 and ellipse2):
        return None
    M, regular = solve(C2, C1)
    if not regular:
        return None
    tr = M[0, 0] + M[1, 1] + M[2, 2]
    minors = (M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0] + M[0, 0] * M[2, 2] - M[0, 2] * M[2, 0]
              + M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1])
    det = (M[0, 0] * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1])
           - M[0, 1] * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
           + M[0, 2] * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0]))
    w = cubic_roots(-tr, minors, -det)
    if np.max(np.abs(w.imag)) > 1e-6 * np.max(np.abs(w)):
        return None
    best, lam = -1.0, 0.0
    for j in range(3):
        dev = abs(w[j].real - 0.5 * (w[(j + 1) % 3].real + w[(j + 2) % 3].real))
        if dev > best:
            best, lam = dev, w[j].real
    for _ in range(2):  # Newton on the cubic (a simple root: well conditioned)
        df = (3.0 * lam - 2.0 * tr) * lam + minors
        if df == 0.0:
            break
        lam -= (((lam - tr) * lam + minors) * lam - det) / df
    # the eigenvector: M - lam I has rank 2; its null vector is the largest cross product
    # of two of its rows
    N = M - lam * np.eye(3)
    v, size = np.zeros(3), 0.0
    for i, j in ((0, 1), (0, 2), (1, 2)):
        a, b = N[i], N[j]
        x = np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                      a[0] * b[1] - a[1] * b[0]])
        s = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
        if s > size:
            v, size = x, s
    if size == 0.0 or abs(v[2]) < 1e-12 * size:
        return None
    return np.array([v[0] / v[2], v[1] / v[2]])


@njit(cache=True)
def fit_circle(points: np.ndarray):
    """Algebraic (Kasa) least-squares circle through points (N, 2): centre, radius.
    In coordinates centred on the points' mean its normal equations for the centre are 2x2,
    ``[Suu Suv; Suv Svv] c = (Suuu + Suvv, Svvv + Svuu) / 2``, solved by Cramer's rule."""
    n = points.shape[0]
    mx, my = points[:, 0].sum() / n, points[:, 1].sum() / n
    suu = svv = suv = bu = bv = 0.0
    for i in range(n):
        u, v = points[i, 0] - mx, points[i, 1] - my
        uu, vv = u * u, v * v
        suu += uu
        svv += vv
        suv += u * v
        bu += u * (uu + vv)
        bv += v * (uu + vv)
    bu, bv = 0.5 * bu, 0.5 * bv
    det = suu * svv - suv * suv
    if det == 0.0:
        return np.array([mx, my]), 0.0
    cu, cv = (bu * svv - bv * suv) / det, (suu * bv - suv * bu) / det
    return np.array([cu + mx, cv + my]), math.sqrt(cu * cu + cv * cv + (suu + svv) / n)


@njit(cache=True)
def fit_two_arcs(outer: np.ndarray, inner: np.ndarray, ratio: float):
    """Concentric circles of radii R (``outer`` points) and ``ratio`` R (``inner``), jointly
    (Kasa, linear least squares by its normal equations): centre, R.
    ``x^2 + y^2 = 2 a x + 2 b y + d`` on the outer circle and ``... + d - (1 - ratio^2) R^2``
    on the inner one."""
    no, ni = outer.shape[0], inner.shape[0]
    n, m = no + ni, 4 if ni else 3
    mx = (outer[:, 0].sum() + inner[:, 0].sum()) / n
    my = (outer[:, 1].sum() + inner[:, 1].sum()) / n
    A, rhs = np.zeros((n, m)), np.empty((n, 1))
    for i in range(n):
        x = (outer[i, 0] if i < no else inner[i - no, 0]) - mx
        y = (outer[i, 1] if i < no else inner[i - no, 1]) - my
        A[i, 0], A[i, 1], A[i, 2] = 2 * x, 2 * y, 1.0
        if i >= no:
            A[i, 3] = -1.0
        rhs[i, 0] = x * x + y * y
    s = solve(gram(A, A), gram(A, rhs))[0][:, 0]
    a, b, d = s[0], s[1], s[2]
    r2 = s[3] / (1.0 - ratio * ratio) if ni else d + a * a + b * b
    return np.array([a + mx, b + my]), math.sqrt(max(r2, 0.0))


@njit(cache=True)
def similarity(obj: np.ndarray, img: np.ndarray) -> np.ndarray:
    """Least-squares similarity ``img = scale R obj + c`` (a proper rotation) from N >= 2
    point pairs (N, 2), as a 3x3 homography: in complex numbers ``img = z obj + c``, whose
    least-squares ``z`` is closed form."""
    o, q = obj[:, 0] + 1j * obj[:, 1], img[:, 0] + 1j * img[:, 1]
    om, qm = o.mean(), q.mean()
    z = np.vdot(o - om, q - qm) / np.vdot(o - om, o - om).real
    c = qm - z * om
    return np.array([[z.real, -z.imag, c.real], [z.imag, z.real, c.imag], [0.0, 0.0, 1.0]])


@njit(cache=True)
def homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray | None:
    """Least-squares homography ``dst ~ H src`` (``H[2, 2] = 1``) from N >= 4 point pairs
    (N, 2), the algebraic DLT's normal equations (8 x 8).  Without Hartley's normalisation:
    for coordinates of order 0.1-1 on both sides (a pad's metres, normalised image
    coordinates) they are well conditioned.  None if the points are degenerate."""
    n = src.shape[0]
    A, b = np.zeros((2 * n, 8)), np.empty(2 * n)
    for i in range(n):
        X, Y, x, y = src[i, 0], src[i, 1], dst[i, 0], dst[i, 1]
        A[2 * i, 0], A[2 * i, 1], A[2 * i, 2] = X, Y, 1.0
        A[2 * i + 1, 3], A[2 * i + 1, 4], A[2 * i + 1, 5] = X, Y, 1.0
        A[2 * i, 6], A[2 * i, 7] = -x * X, -x * Y
        A[2 * i + 1, 6], A[2 * i + 1, 7] = -y * X, -y * Y
        b[2 * i], b[2 * i + 1] = x, y
    h, regular = solve(gram(A, A), gram(A, b.reshape(-1, 1)))
    if not regular:  # (three of four points in a line)
        return None
    H = np.ones(9)
    H[:8] = h[:, 0]
    return H.reshape(3, 3)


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
