"""The blob detector's compiled kernels (mpc_landing/vision/fitting.py, kernels.py) against
independent implementations of the same operations: numpy.linalg, numpy's median and roots,
OpenCV's undistortPoints, pointPolygonTest and contourArea."""

import math

import cv2
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from mpc_landing.vision import fitting as F
from mpc_landing.vision import kernels as K
from mpc_landing.vision.camera import AR_DRONE2_BOTTOM as CAM

CAM_VEC = np.array([CAM.fx, CAM.fy, CAM.cx, CAM.cy, *CAM.dist])
seeds = st.integers(0, 2**32 - 1)


@settings(max_examples=200, deadline=None)
@given(seeds, st.integers(1, 9), st.integers(1, 3))
def test_solve_matches_numpy(seed, n, m):
    rng = np.random.default_rng(seed)
    A, B = rng.normal(size=(n, n)), rng.normal(size=(n, m))
    X, regular = F.solve(A, B)
    assert regular
    np.testing.assert_allclose(A @ X, B, atol=1e-8 * np.linalg.cond(A))
    np.testing.assert_allclose(X, np.linalg.solve(A, B), rtol=1e-6 * np.linalg.cond(A),
                               atol=1e-9 * np.linalg.cond(A))


def test_solve_says_a_singular_matrix_is():
    assert not F.solve(np.zeros((3, 3)), np.ones((3, 1)))[1]
    assert not F.solve(np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 0.0], [4.0, 5.0, 6.0]]),
                       np.ones((3, 1)))[1]


@settings(max_examples=200, deadline=None)
@given(seeds, st.integers(2, 8))
def test_the_smallest_eigenvector_matches_numpy(seed, n):
    rng = np.random.default_rng(seed)
    Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    w = np.sort(rng.uniform(0.0, 1.0, n)) * 10.0 ** rng.uniform(-3, 6)
    w[1:] += 1e-3 * w[-1]  # a gap above the least
    S = (Q * w) @ Q.T
    v = F.smallest_eigenvector(S)
    ref = np.linalg.eigh(S)[1][:, 0]
    assert abs(abs(v @ ref) - 1.0) < 1e-8
    assert np.linalg.norm(v) == pytest.approx(1.0, abs=1e-12)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=300))
def test_median_matches_numpy_and_leaves_its_input(values):
    a = np.array(values)
    before = a.copy()
    assert F.median(a) == np.median(a)
    assert np.array_equal(a, before)


@settings(max_examples=300, deadline=None)
@given(seeds)
def test_cubic_roots_match_numpy(seed):
    rng = np.random.default_rng(seed)
    if rng.random() < 0.5:  # three real roots, two of them close (the concentric conics')
        r = rng.normal(size=3) * 10.0 ** rng.uniform(-2, 2)
        r[2] = r[1] * (1 + 10.0 ** rng.uniform(-6, -1))
        b, c, d = np.poly(r)[1:]
    else:
        b, c, d = rng.normal(size=3) * 10.0 ** rng.uniform(-2, 2, 3)
    got = np.sort_complex(F.cubic_roots(b, c, d))
    ref = np.sort_complex(np.roots([1.0, b, c, d]).astype(complex))
    scale = max(1.0, np.max(np.abs(ref)))
    # each root of one is a root of the other (1e-12 apart; a near double root ~1e-7: sqrt(eps))
    for z in got:
        assert np.min(np.abs(ref - z)) < 1e-6 * scale


def test_gram_is_the_transposed_product():
    rng = np.random.default_rng(3)
    A, B = rng.normal(size=(17, 6)), rng.normal(size=(17, 2))
    np.testing.assert_allclose(F.gram(A, B), A.T @ B, rtol=1e-13, atol=1e-13)


@settings(max_examples=100, deadline=None)
@given(seeds)
def test_two_arcs_match_numpys_least_squares(seed):
    rng = np.random.default_rng(seed)
    c, R, ratio = rng.uniform(-100, 100, 2), rng.uniform(20, 200), 0.8
    a_out, a_in = rng.uniform(0, 2, 40), rng.uniform(3, 5, int(rng.integers(0, 30)))
    outer = c + R * np.column_stack([np.cos(a_out), np.sin(a_out)]) + rng.normal(0, 0.5, (40, 2))
    inner = (c + ratio * R * np.column_stack([np.cos(a_in), np.sin(a_in)])
             + rng.normal(0, 0.5, (len(a_in), 2)))
    got_c, got_r = F.fit_two_arcs(outer, inner.reshape(-1, 2), ratio)
    pts = np.vstack([outer, inner])
    m = pts.mean(0)
    x, y = (pts - m).T
    is_in = np.r_[np.zeros(len(outer)), np.ones(len(inner))]
    A = np.column_stack([2 * x, 2 * y, np.ones_like(x), -is_in])
    a, b, d, e = np.linalg.lstsq(A, x * x + y * y, rcond=None)[0]
    r2 = e / (1 - ratio**2) if len(inner) else d + a * a + b * b
    np.testing.assert_allclose(got_c, [a + m[0], b + m[1]], atol=1e-7)
    assert got_r == pytest.approx(math.sqrt(r2), abs=1e-7)


@settings(max_examples=200, deadline=None)
@given(seeds)
def test_undistort_is_opencvs(seed):
    rng = np.random.default_rng(seed)
    px = rng.integers(-20, 340, (30, 2)).astype(np.int32)
    k, ox, oy = float(rng.integers(1, 5)), float(rng.integers(0, 300)), float(rng.integers(0, 200))
    ref = cv2.undistortPoints((px * k + [ox, oy]).reshape(-1, 1, 2).astype(np.float64), CAM.K,
                              np.array(CAM.dist)).reshape(-1, 2)
    np.testing.assert_allclose(K.undistort(px, k, ox, oy, CAM_VEC, 1.0), ref, atol=1e-12)


def _contour(rng):
    """An OpenCV contour of a random blob (integer points, (N, 2))."""
    img = np.zeros((60, 60), np.uint8)
    for _ in range(int(rng.integers(1, 4))):
        cv2.ellipse(img, (int(rng.integers(15, 45)), int(rng.integers(15, 45))),
                    (int(rng.integers(3, 14)), int(rng.integers(3, 14))),
                    float(rng.uniform(0, 180)), 0, 360, 255, -1)
    contours, _ = cv2.findContours(img, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return max(contours, key=len)


@settings(max_examples=100, deadline=None)
@given(seeds)
def test_point_in_contour_and_area_are_opencvs(seed):
    rng = np.random.default_rng(seed)
    c = _contour(rng)
    assert K._area(c.reshape(-1, 2)) == cv2.contourArea(c)
    for x, y in rng.uniform(0, 60, (40, 2)):
        assert K.inside_contour(c.reshape(-1, 2), x, y) == (
            cv2.pointPolygonTest(c, (float(x), float(y)), False) > 0)
    for x, y in c.reshape(-1, 2)[:10]:  # on the boundary: not inside
        assert not K.inside_contour(c.reshape(-1, 2), float(x), float(y))


def _numpy_conic(points):
    m = points.mean(0)
    d = points - m
    sc = math.sqrt(2.0) / math.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2))
    x, y = d[:, 0] * sc, d[:, 1] * sc
    D = np.column_stack([x * x, x * y, y * y, x, y, np.ones_like(x)])
    a, b, c, dd, e, f = np.linalg.eigh(D.T @ D)[1][:, 0]
    T = np.array([[sc, 0.0, -sc * m[0]], [0.0, sc, -sc * m[1]], [0.0, 0.0, 1.0]])
    Cn = np.array([[a, b / 2, dd / 2], [b / 2, c, e / 2], [dd / 2, e / 2, f]])
    return T.T @ Cn @ T, b * b - 4 * a * c < 0


@settings(max_examples=200, deadline=None)
@given(seeds)
@example(20511)  # (two nearly equal conics: a "centre" 8e4 px away, matched to 2.7e-7)
def test_conics_and_their_concentric_centre_match_numpy_linalg(seed):
    """Noisy ring edges (a tilted ring's two ellipses, 0.3 px noise): the conic fit by Jacobi
    rotations and the centre from the characteristic cubic against numpy.linalg's eigh and
    eig (LAPACK); where its eigenvalues come out complex, numpy's are too (or within 1e-6 of
    real), and neither gives a centre."""
    rng = np.random.default_rng(seed)
    a = np.sort(rng.uniform(0, 2 * math.pi, int(rng.integers(24, 120))))
    rvec = np.array([math.pi + rng.normal(0, 0.15), rng.normal(0, 0.15), rng.uniform(-3, 3)])
    tvec = np.array([rng.normal(0, 0.05), rng.normal(0, 0.05), rng.uniform(0.3, 1.5)])

    def edge(r):
        P = np.column_stack([r * np.cos(a), r * np.sin(a), 0 * a])
        q = cv2.projectPoints(P, rvec, tvec, np.eye(3), None)[0].reshape(-1, 2) * 700.0
        return q + rng.normal(0, 0.3, q.shape)

    outer, inner = edge(0.05), edge(0.04)
    C, ellipse = F.fit_conic(outer)
    C_ref, ellipse_ref = _numpy_conic(outer)
    assert ellipse == ellipse_ref
    s = np.sign(np.vdot(C, C_ref))  # (a conic's matrix up to its sign)
    np.testing.assert_allclose(s * C, C_ref, atol=1e-9 * np.abs(C_ref).max())
    got = F.concentric_centre(outer, inner)
    C2, ellipse2 = _numpy_conic(inner)
    assert F.fit_conic(inner)[1] == ellipse2
    if not (ellipse_ref and ellipse2):
        assert got is None
        return
    w, V = np.linalg.eig(np.linalg.solve(C2, C_ref))
    if np.max(np.abs(w.imag)) > 1e-9 * np.max(np.abs(w)):
        assert got is None or np.max(np.abs(w.imag)) < 1e-5 * np.max(np.abs(w))
        return
    i = int(np.argmax([abs(w[j] - 0.5 * (w[(j + 1) % 3] + w[(j + 2) % 3])) for j in range(3)]))
    v = V[:, i].real
    # (relative too: where the two conics nearly coincide the centre runs to 1e4-1e5 px, and
    # both computations agree there to double precision's conditioning, not to 1e-6 px)
    np.testing.assert_allclose(got, v[:2] / v[2], rtol=1e-6, atol=1e-6)


def test_the_warm_up_compiles_what_the_detectors_call():
    """`make`'s warm-up (python -m mpc_landing.vision.kernels) compiles each kernel for the
    argument types the detectors pass: detecting adds no signature (no compile on a frame)."""
    from mpc_landing.vision.blob import BlobDetector
    from mpc_landing.vision.camera import Pose
    from mpc_landing.vision.fiducial import FiducialDetector
    from mpc_landing.vision.render import render

    K._compile(0)
    K._compile(1)
    blob, fiducial = BlobDetector(), FiducialDetector()
    for h in (1.5, 0.8, 0.35):
        image = render(Pose(0.05 * h, 0.0, h, 0.02, -0.03, 0.4))
        assert "ring" in blob.detect(image).markers
        assert fiducial.detect(image) is not None
    for kernel in (K.ring_test, K.classify, K.discs_fit, K.homography):
        assert len(kernel.signatures) == 1, (kernel.__name__, kernel.signatures)
