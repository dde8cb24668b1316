"""Lifting library: pose normalisation, 120 virtual cameras, 2D normalisation, kd-tree retrieval."""

import numpy as np

from baselines.lift3d.library import build_library, camera_rotation, normalise_2d, normalise_poses, virtual_cameras
from baselines.lift3d.motions import synthetic_library_poses, synthetic_points, to_skeleton
from evaluator.joints import JOINT_INDEX


def _yaw(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_120_cameras_are_rotations_on_the_15_degree_grid():
    cams = virtual_cameras()
    assert cams.shape == (120, 3, 3)
    np.testing.assert_allclose(cams @ np.swapaxes(cams, 1, 2), np.broadcast_to(np.eye(3), (120, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(cams), 1.0)
    # Optical axes: elevations 0..60 deg above the horizon (looking down means z_y <= 0).
    elevations = np.degrees(np.arcsin(-cams[:, 2, 1]))
    np.testing.assert_allclose(np.unique(np.round(elevations, 9)), [0, 15, 30, 45, 60])


def test_frontal_camera_sees_the_right_side_on_the_image_left_and_the_head_up():
    points = synthetic_points("walk", 5, seed=1)
    pose = normalise_poses(to_skeleton(points, "posetrack15"), "posetrack15")[0]
    image = pose @ camera_rotation(0.0, 0.0).T
    assert image[JOINT_INDEX["right_shoulder"], 0] < image[JOINT_INDEX["left_shoulder"], 0]
    assert image[JOINT_INDEX["head_top"], 1] < image[JOINT_INDEX["right_ankle"], 1]  # image y points down


def test_normalisation_removes_root_position_and_heading():
    pose = to_skeleton(synthetic_points("box", 3, seed=2), "h36m17")
    moved = pose @ _yaw(1.1).T + np.array([500.0, 0.0, -2000.0])
    np.testing.assert_allclose(normalise_poses(moved, "h36m17"), normalise_poses(pose, "h36m17"), atol=1e-9)
    np.testing.assert_allclose(normalise_poses(pose, "h36m17")[:, 0], 0.0, atol=1e-12)


def test_normalised_2d_spans_y_from_minus_1_to_1():
    pts = np.array([[[10.0, 100.0], [30.0, 300.0], [20.0, 150.0]]])
    out = normalise_2d(pts)
    np.testing.assert_allclose(out[0], [[-0.1, -1.0], [0.1, 1.0], [0.0, -0.5]])


def test_an_exact_library_projection_retrieves_its_own_entry_first():
    poses, _ = synthetic_library_poses("posetrack15", motions_per_kind=1, num_frames=20)
    lib = build_library(poses, "posetrack15")
    assert lib.size == 120 * 120
    entry = 37 * 120 + 55
    pose, cam = divmod(entry, 120)
    view = lib.poses[pose] @ lib.cameras[cam].T
    # Any scale and image offset: the 2D normalisation removes them.
    query = view[None, :, :2] * 0.37 + np.array([400.0, 250.0])
    found = lib.query(query, k=5, eps=0.0)
    assert found[0, 0] == entry
    np.testing.assert_allclose(lib.view_aligned(found[:, :1])[0, 0], view, atol=1e-9)
