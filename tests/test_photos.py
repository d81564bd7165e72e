"""Both detectors on the real-photograph set (issue 31): the pad composited into CC0 and
public-domain photographs through OpenCV's camera model (mpc_landing/vision/photos.py), with
the light, blur, noise and JPEG of a landing.  The truth is OpenCV's projection of the pad's
centre, not this package's camera code."""

import math

import numpy as np
import pytest

from mpc_landing.vision import photos
from mpc_landing.vision.blob import BlobDetector
from mpc_landing.vision.camera import AR_DRONE2_BOTTOM, Pose
from mpc_landing.vision.fiducial import FiducialDetector

pytestmark = pytest.mark.photos
COUNTS = {"full": 150, "close": 150, "none": 150, "clutter": 75, "clutter_pad": 75}
DETECTORS = {"blob": BlobDetector, "fiducial": FiducialDetector}


@pytest.fixture(scope="module")
def frames():
    return photos.photo_set(COUNTS, seed=31)


@pytest.fixture(scope="module")
def scores(frames):
    return {name: photos.score(frames, D) for name, D in DETECTORS.items()}


@pytest.mark.parametrize("name", DETECTORS)
@pytest.mark.parametrize("kind", ["full", "close", "clutter_pad"])
def test_the_pad_is_found_where_it_is_on_real_floors(scores, name, kind):
    """>= 99 % found, centre p95 <= 2 px, yaw within 5 deg on >= 99 % of the yaws.
    Before (30cb691) the blob detector found 70/80 full and 63/80 close frames."""
    r = scores[name][kind]
    assert r["fixes"] >= 0.99 * r["frames"], r
    assert r["p95_px"] <= 2.0, r
    assert r["yaw_within_5deg"] >= 0.99 * r["with_yaw"], r


@pytest.mark.parametrize("name", DETECTORS)
@pytest.mark.parametrize("kind", ["none", "clutter"])
def test_no_fix_without_the_pad(scores, name, kind):
    """No pad in view (real floors; or discs of the pad's colours, an orange disc, a purple
    ring-like logo and a red box beside nothing): no fix at all."""
    assert scores[name][kind]["fixes"] == 0, scores[name][kind]


def test_the_set_covers_every_photograph_and_kind(frames):
    assert {f.photo for f in frames} == {p.name for p in photos.PHOTOS}
    assert {f.kind: sum(g.kind == f.kind for g in frames) for f in frames} == COUNTS
    heights = {k: [f.height for f in frames if f.kind == k] for k in ("full", "close")}
    assert 1.45 <= min(heights["full"]) and max(heights["full"]) <= 3.0
    assert 0.3 <= min(heights["close"]) and max(heights["close"]) <= 1.45


def test_opencv_projection_agrees_with_the_camera_model():
    """The set's truth (OpenCV) and the package's camera (used by the detectors) agree on
    where the pad's centre is, under tilt and lens distortion: the two models are one lens."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        x, y = rng.uniform(-0.6, 0.6, 2)
        h = rng.uniform(0.5, 3.0)
        roll, pitch, yaw = rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-3, 3)
        view = photos._View(x, y, h, roll, pitch, yaw)
        cv = view.project(np.array([[0.0, 0.0, 0.0]]), photos._K(AR_DRONE2_BOTTOM),
                          AR_DRONE2_BOTTOM.dist)[0]
        ours, front = AR_DRONE2_BOTTOM.ground_to_pixel([[0.0, 0.0]],
                                                       Pose(x, y, h, roll, pitch, yaw))
        if front[0] and AR_DRONE2_BOTTOM.in_image(ours)[0]:
            np.testing.assert_allclose(ours[0], cv, atol=1e-6)


@pytest.mark.parametrize("name", DETECTORS)
def test_tracking_loses_nothing_on_descents(name):
    """Landing sequences (3 m to 0.3 m, one light each): a detector that looks first where
    the pad was finds what a fresh detector on every frame finds, as accurately."""
    D = DETECTORS[name]
    tracked, fresh, err_t, err_f = 0, 0, [], []
    for i in range(4):
        seq = photos.descent(np.random.default_rng([31, i]), 40, photo=photos.PHOTOS[2 * i])
        det = D()
        for f in seq:
            a, b = det.detect(f.image), D().detect(f.image)
            if not f.pad_in_view:
                continue
            if a is not None:
                tracked += 1
                err_t.append(float(np.hypot(*(a.center_px - f.centre_px))))
            if b is not None:
                fresh += 1
                err_f.append(float(np.hypot(*(b.center_px - f.centre_px))))
    assert tracked >= fresh - 1, (tracked, fresh)
    assert np.percentile(err_t, 95) <= max(2.0, np.percentile(err_f, 95) + 0.2)


def test_a_missing_scikit_image_is_one_clear_message(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_skimage(name, *a, **k):
        if name.startswith("skimage"):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_skimage)
    with pytest.raises(RuntimeError, match="scikit-image"):
        photos._load("brick")
    with pytest.raises(ValueError, match="kind"):
        photos.frame("floor", np.random.default_rng(0))
    assert math.isfinite(photos.PHOTOS[0].metres_per_px)


def test_the_compiled_blob_detector_gives_the_fixes_of_the_numpy_one():
    """Issue 31's kernels (numba) replaced numpy code without changing a fix: on 7 tracked
    descents over the photographs (280 frames, the windowed search and the whole frame), the
    fixes of the numpy detector at a253a0f (tests/golden/blob_descents.json) to 1e-6 px."""
    import json
    from pathlib import Path

    golden = json.loads((Path(__file__).parent / "golden" / "blob_descents.json").read_text())
    got = []
    for i, photo in enumerate(photos.PHOTOS):
        det = BlobDetector()
        got += [det.detect(f.image)
                for f in photos.descent(np.random.default_rng([0, i]), 40, photo=photo)]
    assert len(got) == len(golden["frames"]) == 280
    for n, (fix, ref) in enumerate(zip(got, golden["frames"])):
        assert (fix is None) == (ref is None), n
        if fix is not None:
            np.testing.assert_allclose(fix.center_px, ref["center_px"], atol=1e-6, err_msg=n)
            assert list(fix.markers) == ref["markers"], n
            assert (fix.yaw is None) == (ref["yaw"] is None), n
            if fix.yaw is not None:
                assert fix.yaw == pytest.approx(ref["yaw"], abs=1e-9), n


def test_a_purple_logo_alone_is_not_the_ring():
    """The held-out seed 7's one false fix before: a purple logo 1.4 m below, its blurred
    white centre read as the ring's hole (ratio 0.67 against 0.8, within the tolerance at
    24 px).  With nothing of the discs' size near it, where whatever the pad's yaw one of its
    discs would be in view, a ring alone is not the pad."""
    rng = np.random.default_rng([7, photos.KINDS.index("clutter")])
    frames = [photos.frame("clutter", rng, photo=photos.PHOTOS[n % len(photos.PHOTOS)])
              for n in range(42)]
    assert BlobDetector().detect(frames[41].image) is None
