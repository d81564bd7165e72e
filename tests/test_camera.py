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


def test_undistort_matches_opencv():
    px = np.array([[10.0, 10.0], [320.0, 200.0], [630.0, 350.0]])
    ours = CAM.pixel_to_normalized(px)
    ref = cv2.undistortPoints(px.reshape(-1, 1, 2), CAM.K, np.array(CAM.dist),
                              criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100,
                                        1e-12)).reshape(-1, 2)
    np.testing.assert_allclose(ours, ref, atol=1e-7)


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
