import math

import numpy as np
import pytest

from mpc_landing.vision.camera import AR_DRONE2_BOTTOM, Pose
from mpc_landing.vision.detect import BlobDetector, FiducialDetector
from mpc_landing.vision.fixmodel import CameraFixModel, FixModelParams
from mpc_landing.vision.render import Lighting, render, true_center_px

CAM = AR_DRONE2_BOTTOM


def poses(seed, heights=(3.0, 2.0, 1.0, 0.6, 0.3), per=6):
    rng = np.random.default_rng(seed)
    _, hy = CAM.half_fov
    for h in heights:
        for _ in range(per):
            yield Pose(rng.uniform(-0.3, 0.3) * h * math.tan(hy),
                       rng.uniform(-0.3, 0.3) * h * math.tan(hy), h,
                       rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05),
                       rng.uniform(-math.pi, math.pi))


@pytest.mark.parametrize("Det", [FiducialDetector, BlobDetector])
def test_centre_within_2_px_from_3_m_to_0_3_m(Det):
    rng = np.random.default_rng(11)
    errs, missed = [], 0
    for pose in poses(5):
        det = Det()
        fix = det.detect(render(pose, noise_std=2.0, rng=rng))
        if fix is None:
            missed += 1
            continue
        errs.append(np.linalg.norm(fix.center_px - true_center_px(pose)))
    assert missed <= 2
    assert max(errs) < 2.0, max(errs)


def test_fiducial_yaw():
    pose = Pose(0.05, -0.02, 1.2, 0.02, -0.01, 0.8)
    fix = FiducialDetector().detect(render(pose))
    # the pad's yaw relative to the drone is -0.8 rad (pad yaw 0)
    assert fix.yaw == pytest.approx(-0.8, abs=math.radians(1.0))
    blob = BlobDetector().detect(render(pose))
    assert blob.yaw == pytest.approx(-0.8, abs=math.radians(2.0))


@pytest.mark.stats
def test_no_pad_no_fix_on_1000_frames():
    rng = np.random.default_rng(7)
    fid, blob = FiducialDetector(), BlobDetector()
    false = 0
    for i in range(1000):
        pose = Pose(rng.uniform(-4, 4), rng.uniform(-4, 4), rng.uniform(0.3, 3.0),
                    rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-3, 3))
        img = render(pose, with_pad=False, noise_std=2.0, rng=rng,
                     lighting=Lighting(gain=rng.uniform(0.6, 1.6)))
        false += (fid.detect(img) is not None) + (blob.detect(img) is not None)
    assert false == 0


def test_partial_pad_and_occlusion():
    # Pad centre near the image edge, a dark band over half the image: still found or None,
    # never a wrong centre.
    pose = Pose(0.0, 0.0, 1.0)
    img = render(pose, occlusions=((0.0, 0.0, 0.45, 1.0),))
    for det in (FiducialDetector(), BlobDetector()):
        fix = det.detect(img)
        if fix is not None:
            assert np.linalg.norm(fix.center_px - true_center_px(pose)) < 2.0


def test_wrong_colours_are_not_a_pad():
    pose = Pose(0.0, 0.0, 1.5)
    img = render(pose)
    swapped = img[..., ::-1].copy()  # BGR <-> RGB: red and blue trade places, hues shift
    fix = BlobDetector().detect(swapped)
    # the ring is magenta either way; the discs are now in the wrong corners
    assert fix is None or fix.yaw is None or "ring" in fix.markers


def test_bad_images():
    with pytest.raises(ValueError, match="does not match"):
        FiducialDetector().detect(np.zeros((240, 320, 3), np.uint8))
    with pytest.raises(ValueError, match="colour"):
        BlobDetector().detect(np.zeros((360, 640), np.uint8))


def test_renderer_is_deterministic_and_rejects_impossible_poses():
    a = render(Pose(0, 0, 1.0), noise_std=3.0, rng=np.random.default_rng(1))
    b = render(Pose(0, 0, 1.0), noise_std=3.0, rng=np.random.default_rng(1))
    assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="height"):
        render(Pose(0, 0, -1.0))


def test_fix_model_field_of_view_noise_and_latency():
    model = CameraFixModel(FixModelParams(dropout_low=0.0), CAM, np.random.default_rng(0))
    # pad far outside the view: nothing
    assert model.fix(0.0, Pose(0, 0, 1.35), (3.0, 0.0), 0.0, 0.35) is None
    # too high: nothing
    assert model.fix(0.0, Pose(0, 0, 5.0), (0.0, 0.0), 0.0, 0.35) is None
    errs = []
    for i in range(500):
        arrival, fix = model.fix(i * 0.1, Pose(0, 0, 1.35), (0.05, 0.0), 0.3, 0.35)
        assert arrival > fix.t
        errs.append(fix.center_px - true_center_px(Pose(-0.05, 0, 1.0)))
    sigma = FixModelParams().sigma_px_a + FixModelParams().sigma_px_b * 1.0
    assert np.std(np.array(errs)[:, 0]) == pytest.approx(sigma, rel=0.15)


def test_fix_model_draws_the_same_numbers_per_frame_whatever_its_fate():
    """A dropped frame consumes the stream like a kept one: the next frame's noise does not
    depend on what became of this one."""
    keep = CameraFixModel(FixModelParams(dropout_low=0.0, dropout_high=0.0), CAM,
                          np.random.default_rng(3))
    drop = CameraFixModel(FixModelParams(dropout_low=1.0, dropout_high=1.0), CAM,
                          np.random.default_rng(3))
    assert keep.fix(0.0, Pose(0, 0, 1.35), (0.05, 0.0), 0.3, 0.35) is not None
    assert drop.fix(0.0, Pose(0, 0, 1.35), (0.05, 0.0), 0.3, 0.35) is None
    assert keep._frame_numbers() == drop._frame_numbers()  # the next frame: the same draws


def test_similarity_fit_matches_umeyama():
    """The closed-form complex least-squares similarity against Umeyama's SVD solution."""
    from mpc_landing.vision.fitting import similarity

    rng = np.random.default_rng(5)
    for _ in range(50):
        n = int(rng.integers(2, 6))
        obj = rng.normal(size=(n, 2))
        img = obj @ rng.normal(size=(2, 2)) + rng.normal(size=2) + 0.1 * rng.normal(size=(n, 2))
        oc, ic = obj.mean(0), img.mean(0)
        U, S, Vt = np.linalg.svd((img - ic).T @ (obj - oc))
        D = np.diag([1.0, np.sign(np.linalg.det(U @ Vt))])
        R = U @ D @ Vt
        scale = np.trace(np.diag(S) @ D) / np.sum((obj - oc) ** 2)
        H = similarity(obj, img)
        np.testing.assert_allclose(H[:2, :2], scale * R, atol=1e-10)
        np.testing.assert_allclose(H[:2, 2], ic - scale * oc @ R.T, atol=1e-10)
        np.testing.assert_allclose(H[2], [0.0, 0.0, 1.0])


def test_homography_matches_opencv():
    """The pad's corners (m) -> normalised image coordinates, exact and with corner noise."""
    import cv2

    from mpc_landing.vision.fitting import apply_homography, homography

    rng = np.random.default_rng(11)
    for _ in range(50):
        n = int(rng.integers(4, 30))
        src = rng.uniform(-0.3, 0.3, (n, 2))
        H0 = np.eye(3) + 0.1 * rng.normal(size=(3, 3))
        dst = apply_homography(H0, src)
        np.testing.assert_allclose(homography(src, dst), H0 / H0[2, 2], atol=1e-7)
        noisy = dst + 1e-4 * rng.normal(size=(n, 2))
        ref = cv2.findHomography(src, noisy, 0)[0]
        np.testing.assert_allclose(apply_homography(homography(src, noisy), src),
                                   apply_homography(ref, src), atol=2e-5)


def test_points_through_a_homography_match_opencv():
    import cv2

    from mpc_landing.vision.fitting import apply_homography

    rng = np.random.default_rng(11)
    for _ in range(50):
        src = rng.uniform(-0.3, 0.3, (int(rng.integers(1, 30)), 2))
        H = np.eye(3) + 0.1 * rng.normal(size=(3, 3))
        np.testing.assert_allclose(apply_homography(H, src),
                                   cv2.perspectiveTransform(src[:, None], H)[:, 0], atol=1e-12)


def test_fiducial_covariance_matches_its_errors():
    """The reported centre covariance and yaw variance against the errors on rendered frames
    (1 to 5 markers seen, pad anywhere in view, tilt up to 4.6 deg): normalised errors
    squared average near their degrees of freedom, with no 5-sigma outliers."""
    from mpc_landing.vision.render import RenderSettings

    rng = np.random.default_rng(21)
    det = FiducialDetector(AR_DRONE2_BOTTOM)
    hy = AR_DRONE2_BOTTOM.half_fov[1]
    zc, zy = [], []
    for _ in range(150):
        h = rng.uniform(0.4, 3.0)
        pose = Pose(rng.uniform(-0.9, 0.9) * h * math.tan(hy),
                    rng.uniform(-0.9, 0.9) * h * math.tan(hy), h, rng.uniform(-0.08, 0.08),
                    rng.uniform(-0.08, 0.08), rng.uniform(-math.pi, math.pi))
        img = render(pose, RenderSettings(camera=AR_DRONE2_BOTTOM), noise_std=2.0,
                     blur_sigma=0.5, rng=rng)
        det.reset()
        f = det.detect(img)
        if f is None:
            continue
        e = f.center_px - true_center_px(pose, AR_DRONE2_BOTTOM)
        zc.append(float(e @ np.linalg.solve(f.cov_px, e)))
        ey = (f.yaw + pose.yaw + math.pi) % (2 * math.pi) - math.pi  # pad yaw 0
        zy.append(ey * ey / f.yaw_var)
    assert len(zc) > 100
    assert 0.5 < np.mean(zc) / 2 < 2.0 and max(zc) < 25.0
    assert 0.4 < np.mean(zy) < 2.0 and max(zy) < 25.0


def test_concentric_circles_give_the_projected_centre_under_tilt():
    """Two concentric circles on a tilted plane, projected by OpenCV: the two-conic centre is
    the image of the circles' centre exactly; a circle fit through the outer image is not."""
    import cv2

    from mpc_landing.vision.fitting import concentric_centre, fit_circle

    rng = np.random.default_rng(4)
    a = np.linspace(0, 2 * math.pi, 200, endpoint=False)
    circle_err = []
    for _ in range(20):
        rvec = np.array([math.pi + rng.normal(0, 0.15), rng.normal(0, 0.15), rng.uniform(-3, 3)])
        tvec = np.array([rng.normal(0, 0.05), rng.normal(0, 0.05), 0.3])
        proj = lambda P: cv2.projectPoints(P, rvec, tvec, np.eye(3), None)[0].reshape(-1, 2)  # noqa: E731
        ring = lambda r: np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)])  # noqa: E731
        outer, inner = proj(ring(0.05)) * 700.0, proj(ring(0.04)) * 700.0
        centre = proj(np.zeros((1, 3)))[0] * 700.0
        np.testing.assert_allclose(concentric_centre(outer, inner), centre, atol=1e-6)
        circle_err.append(np.linalg.norm(fit_circle(outer)[0] - centre))
    assert max(circle_err) > 1.0  # px: the perspective error the two conics remove


@pytest.mark.parametrize("name", ["blob", "fiducial"])
def test_detectors_name_what_is_wrong_with_an_array(name):
    from mpc_landing.vision.camera import AR_DRONE2_BOTTOM as cam
    from mpc_landing.vision.detect import DETECTORS

    det = DETECTORS[name](cam)
    h, w = cam.height, cam.width
    for img, needle in ((np.zeros((h, w, 3)), "uint8"), (np.zeros((h, w, 3), np.uint16), "uint8"),
                        (np.zeros((h, w, 3), bool), "uint8"), (np.zeros((h, w, 4), np.uint8),
                                                               "got shape"),
                        (np.zeros((h, w, 3, 1), np.uint8), "got shape"), ("x", "numpy array"),
                        (None, "numpy array"), (np.zeros((5, 5, 3), np.uint8), "does not match")):
        with pytest.raises(ValueError, match=needle):
            det.detect(img)


def _faults_module():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "detector_faults.py"
    spec = importlib.util.spec_from_file_location("detector_faults", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("kind, check", [
    ("distractor", lambda r: r["yaw_over_20deg"] == 0),  # before: 9 of 181 in 300 frames
    ("edge_ring", lambda r: r["off_over_5px"] == 0),  # before: 44 of 297
    # a glare on a small ring; before: p95 8.65 px.  The ring's robust circle fit holds it
    # to ~1.3 px; the discs no longer outvote it unless all four give a homography (three
    # give an affine map, 4-12 px off at 1.1-1.5 m and 11 deg of tilt on real frames)
    ("far", lambda r: r["p95_px"] < 2.0),
    ("cast", lambda r: r["found"] >= 38),  # before: 88 %, now as without the cast (99 %)
    ("logo", lambda r: r["false_fixes"] == 0),  # before: every frame
])
def test_blob_detector_survives_the_photographs_failure_kinds(kind, check):
    """40 rendered frames of each failure kind (benchmarks/detector_faults.py has the 300)."""
    from mpc_landing.vision.blob import BlobDetector

    D = _faults_module()
    i = ("distractor", "edge_ring", "far", "cast", "logo").index(kind)
    rng = np.random.default_rng([0, i])
    poses, fixes = [], []
    for _ in range(40):
        pose, img = D._frame(kind, rng)
        poses.append(pose)
        fixes.append(BlobDetector(D.CAM).detect(D._fault(kind, img, pose, rng)))
    r = D._score(kind, fixes, poses)
    assert check(r), r


def test_render_s_shortcuts_give_the_full_frame_image_bit_for_bit(monkeypatch):
    """The pad is blended within its bounding box only, the lighting applied per grey level and
    the noise drawn as standard_normal
    x std: the same image as blending the whole frame (boundingRect made the whole frame) and
    adding rng.normal(0, std) to the noise-free render."""
    import cv2

    from mpc_landing.vision import render as R
    from mpc_landing.vision.camera import Pose

    poses = [Pose(0.1, 0.05, 2.0, 0.0, 0.05, 0.3), Pose(0.0, 0.0, 0.25, 0.02, 0.0, 1.0),
             Pose(2.5, 0.0, 1.0)]  # (far, filling the frame, the pad out of view)
    fast = [R.render(p) for p in poses]
    noisy = R.render(poses[0], noise_std=3.0, rng=np.random.default_rng(4))
    monkeypatch.setattr(R.cv2, "boundingRect", lambda m: (0, 0, m.shape[1], m.shape[0]))
    for p, img in zip(poses, fast):
        assert np.array_equal(img, R.render(p))
    ref = R.render(poses[0]).astype(np.float32) + np.random.default_rng(4).normal(
        0.0, 3.0, fast[0].shape).astype(np.float32)
    assert np.array_equal(noisy, np.clip(ref, 0, 255).astype(np.uint8))
    for light in (R.Lighting(gain=1.7), R.Lighting(gain=0.6, offset=-8.0, gamma=1.4)):
        out = fast[0].astype(np.float32)  # (the lighting per grey level: the formula's values)
        out = light.gain * 255.0 * (out / 255.0) ** light.gamma + light.offset
        assert np.array_equal(R.render(poses[0], lighting=light),
                              np.clip(out, 0, 255).astype(np.uint8))
    assert cv2 is R.cv2
