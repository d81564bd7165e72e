import math

import cv2
import numpy as np
import pytest

from mpc_landing.vision.camera import (AR_DRONE1_BOTTOM, AR_DRONE2_BOTTOM, Pose, R_BC, eq4,
                                       rotation_world_body)

CAM = AR_DRONE2_BOTTOM


def test_projection_matches_opencv():
    rng = np.random.default_rng(0)
    pose = Pose(0.3, -0.2, 1.7, 0.05, -0.08, 0.6)
    pts = np.column_stack([rng.uniform(-0.6, 0.6, 50), rng.uniform(-0.6, 0.6, 50), np.zeros(50)])
    ours, front = CAM.world_to_pixel(pts, pose)
    R_cw = pose.R_wc.T
    rvec, _ = cv2.Rodrigues(R_cw)
    tvec = -R_cw @ pose.position
    ref, _ = cv2.projectPoints(pts, rvec, tvec, CAM.K, np.array(CAM.dist))
    assert front.all()
    np.testing.assert_allclose(ours, ref.reshape(-1, 2), atol=1e-6)


def _cv_ground(u, v, pose):
    """Reference ray cast: OpenCV's undistortion, then the plane intersection by hand."""
    xn = cv2.undistortPoints(np.array([[[u, v]]]), CAM.K, np.array(CAM.dist),
                             criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100,
                                       1e-15)).reshape(2)
    ray = pose.R_wc @ np.array([xn[0], xn[1], 1.0])
    return pose.position[:2] + (0.0 - pose.z) / ray[2] * ray[:2]


def test_single_point_paths_match_opencv():
    rng = np.random.default_rng(3)
    for _ in range(30):
        pose = Pose(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.3, 3.0),
                    rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-3, 3))
        u, v = rng.uniform(0, CAM.width - 1), rng.uniform(0, CAM.height - 1)
        (gx, gy), J = CAM.pixel_to_ground_jacobian(u, v, pose)
        np.testing.assert_allclose((gx, gy), _cv_ground(u, v, pose), atol=1e-9)
        h = 1e-3  # px, central differences of the OpenCV reference
        Jn = np.column_stack([(_cv_ground(u + h, v, pose) - _cv_ground(u - h, v, pose)) / (2 * h),
                              (_cv_ground(u, v + h, pose) - _cv_ground(u, v - h, pose)) / (2 * h)])
        np.testing.assert_allclose(J, Jn, rtol=1e-5, atol=1e-10)
        R_cw = pose.R_wc.T
        ref, _ = cv2.projectPoints(np.array([[gx, gy, 0.0]]), cv2.Rodrigues(R_cw)[0],
                                   -R_cw @ pose.position, CAM.K, np.array(CAM.dist))
        np.testing.assert_allclose(CAM.ground_point_to_pixel(gx, gy, pose), ref.reshape(2),
                                   atol=1e-6)
    assert CAM.ground_point_to_pixel(0.0, 0.0, Pose(0, 0, -1.0)) is None  # behind the camera


@pytest.mark.parametrize("n", [3, 500])  # per-point Newton / the interpolated table
def test_undistort_matches_opencv(n):
    rng = np.random.default_rng(n)
    px = np.vstack([[[10.0, 10.0], [320.0, 200.0], [630.0, 350.0]],
                    rng.uniform((0, 0), (CAM.width - 1.01, CAM.height - 1.01), (n - 3, 2))])
    ours = CAM.pixel_to_normalized(px)
    ref = cv2.undistortPoints(px.reshape(-1, 1, 2), CAM.K, np.array(CAM.dist),
                              criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100,
                                        1e-12)).reshape(-1, 2)
    np.testing.assert_allclose(ours, ref, atol=1e-7)
    np.testing.assert_allclose(CAM.normalized_to_pixel(ours), px, atol=1e-4)


@pytest.mark.parametrize("pose", [Pose(0, 0, 1.0), Pose(1.0, -2.0, 3.0, 0.1, -0.15, 2.0),
                                  Pose(-0.5, 0.4, 0.3, -0.2, 0.2, -1.0)])
def test_round_trip_pixel_ground(pose):
    px = np.array([[5.0, 7.0], [320.0, 180.0], [600.0, 300.0]])
    ground = CAM.pixel_to_ground(px, pose, plane_z=0.0)
    back, front = CAM.ground_to_pixel(ground, pose)
    assert front.all()
    np.testing.assert_allclose(back, px, atol=1e-6)


def test_frames_image_top_is_forward_and_right_is_right():
    pose = Pose(0, 0, 2.0)
    ahead, _ = CAM.ground_to_pixel([[0.5, 0.0]], pose)
    right, _ = CAM.ground_to_pixel([[0.0, -0.5]], pose)
    assert ahead[0, 1] < CAM.cy and abs(ahead[0, 0] - CAM.cx) < 1.0
    assert right[0, 0] > CAM.cx


def test_eq4_exact_at_level_attitude_without_distortion():
    cam = AR_DRONE1_BOTTOM
    pose = Pose(0.4, -0.3, 1.5, 0.0, 0.0, 0.7)
    for u, v in ((10.0, 20.0), (88.0, 72.0), (170.0, 130.0)):
        np.testing.assert_allclose(eq4(u, v, pose, cam), cam.pixel_to_ground([[u, v]], pose)[0],
                                   atol=1e-12)


def test_eq4_small_angle_error_is_second_order():
    cam = AR_DRONE1_BOTTOM
    errs = []
    for a in (0.02, 0.04):
        pose = Pose(0, 0, 2.0, a, -a, 0.3)
        exact = cam.pixel_to_ground([[cam.cx, cam.cy]], pose)[0]
        errs.append(np.linalg.norm(eq4(cam.cx, cam.cy, pose, cam) - exact))
    # At the image centre eq. (4) errs only by tan vs sin: O(a^3); doubling a multiplies the
    # error by ~8.
    assert errs[1] / errs[0] == pytest.approx(8.0, rel=0.1)


def test_rotations_are_proper():
    R = rotation_world_body(0.1, 0.2, 0.3)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R_BC) == pytest.approx(1.0)


def test_ray_above_the_plane_is_an_error():
    with pytest.raises(ValueError, match="does not reach"):
        CAM.pixel_to_ground([[320, 180]], Pose(0, 0, 1.0, 0, math.radians(100), 0))


def test_ardrone1_fov_is_the_thesis_64_degrees_diagonal():
    c = AR_DRONE1_BOTTOM
    diag = 2 * math.degrees(math.atan(math.hypot(c.cx, c.cy) / c.fx))
    assert diag == pytest.approx(64.0)
