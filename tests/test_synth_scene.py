"""Skeleton, motion, camera and occlusion models of the synthetic benchmark."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.synth.camera import CameraPath
from baselines.synth.motion import ACTIVITIES, activity_motion
from baselines.synth.occlusion import occlusion_flags
from baselines.synth.skeleton import ANGLE_LIMITS, BodyShape, forward_kinematics
from evaluator.joints import JOINT_INDEX as J


def _standing(T=1):
    zeros = np.zeros(T)
    angles = {f"{s}_{c}": zeros.copy() for s in ("right", "left") for c in
              ("hip_flex", "knee_flex", "shoulder_flex", "shoulder_abd", "elbow_flex", "arm_twist")}
    angles.update(torso_pitch=zeros.copy(), torso_lean=zeros.copy())
    return angles


def test_limb_lengths_stay_constant_through_every_activity():
    shape = BodyShape()
    t = np.arange(100) / 25
    for activity in ACTIVITIES:
        motion = activity_motion(activity, t, np.random.default_rng(0))
        body = forward_kinematics(motion.angles, shape, motion.pelvis_height)
        thigh = np.linalg.norm(body[:, J["left_knee"]] - body[:, J["left_hip"]], axis=-1)
        forearm = np.linalg.norm(body[:, J["right_wrist"]] - body[:, J["right_elbow"]], axis=-1)
        np.testing.assert_allclose(thigh, 0.44, atol=1e-9)
        np.testing.assert_allclose(forearm, 0.27, atol=1e-9)


def test_angles_beyond_the_limits_are_clipped():
    angles = _standing()
    angles["right_knee_flex"] = np.array([400.0])  # impossible; the limit is 150
    limited = _standing()
    limited["right_knee_flex"] = np.array([ANGLE_LIMITS["knee_flex"][1]])
    np.testing.assert_allclose(forward_kinematics(angles, BodyShape()), forward_kinematics(limited, BodyShape()))


def test_standing_person_is_upright_with_feet_on_the_ground():
    body = forward_kinematics(_standing(), BodyShape())[0]
    assert body[J["right_ankle"], 1] == pytest.approx(0.08)
    assert body[J["head_top"], 1] == pytest.approx(0.08 + 0.43 + 0.44 + 0.50 + 0.06 + 0.24)
    assert body[J["right_shoulder"], 0] == pytest.approx(0.19) and body[J["left_shoulder"], 0] == pytest.approx(-0.19)


def test_perspective_halves_the_image_size_at_twice_the_depth():
    cam = CameraPath((1280, 720), 1.6, 0.0, np.full(1, 1000.0), np.zeros(1), np.zeros((1, 2)))
    body = forward_kinematics(_standing(), BodyShape())
    near = body + [0, 0, 5.0]
    far = body + [0, 0, 10.0]
    (uv_near, _), (uv_far, _) = cam.project(near), cam.project(far)
    height_near = uv_near[0, J["right_ankle"], 1] - uv_near[0, J["head_top"], 1]
    height_far = uv_far[0, J["right_ankle"], 1] - uv_far[0, J["head_top"], 1]
    assert height_near == pytest.approx(2 * height_far, rel=1e-9)
    assert height_near == pytest.approx(1000 * (1.75 - 0.08) / 5, rel=1e-9)


def _two_people(depth_a, depth_b, offset_b=0.0):
    """Two identical frontal people at the same image place, depths (m) given per person."""
    # Camera at ground level so that scaling a person about the origin keeps its image place.
    cam = CameraPath((1280, 720), 0.0, 0.0, np.full(1, 1000.0), np.zeros(1), np.zeros((1, 2)))
    body = forward_kinematics(_standing(), BodyShape()) * [-1, 1, -1]  # turned to face the camera
    a = body + [0, 0, depth_a]
    scale = depth_b / depth_a  # the farther person is bigger in the world: same image size
    b = (body * [scale, scale, 1]) + [offset_b, 0, depth_b]
    world = np.stack([a, b], 1)  # (1, 2, 15, 3)
    uv, z = cam.project(world)
    head = 0.24 * 1000 / np.array([[depth_a, depth_b]])
    return occlusion_flags(uv, z, head, np.ones((1, 2), bool))


def test_person_behind_another_is_occluded_and_the_front_one_is_not():
    occluded, occluder = _two_people(4.0, 8.0)
    assert not occluded[0, 0].any()
    assert occluded[0, 1].all()
    assert np.all(occluder[0, 1] == 0)


def test_swapping_depths_swaps_the_occlusion():
    occluded, _ = _two_people(8.0, 4.0)
    assert occluded[0, 0].all() and not occluded[0, 1].any()


def test_people_side_by_side_do_not_occlude_each_other():
    occluded, _ = _two_people(5.0, 5.0, offset_b=2.0)
    assert not occluded.any()


def test_camera_zoom_and_pan_move_static_points():
    cam = CameraPath((1280, 720), 1.6, 0.0, np.array([1000.0, 1200.0]), np.array([0.0, 0.01]), np.zeros((2, 2)))
    uv, _ = cam.project(np.array([[[0.0, 1.6, 10.0]], [[0.0, 1.6, 10.0]]]))
    assert uv[0, 0].tolist() == pytest.approx([640.0, 360.0])
    assert uv[1, 0, 0] == pytest.approx(640 - 1200 * np.tan(0.01), rel=1e-6)
