"""BVH reader and forward kinematics: a hand-made clip with known positions, errors, the real CMU clip."""

import numpy as np
import pytest

from baselines.lift3d.bvh import forward_kinematics, read_bvh
from baselines.lift3d.motions import CMU_UNIT_MM, cmu_points, load_bvh_poses
from evaluator.errors import InvalidInput
from tests.conftest import data_path

CHAIN = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT Knee
  {
    OFFSET 0 -10 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 0 -5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
1 2 3 0 0 0 0 0 0
0 0 0 90 0 0 0 0 90
"""


def test_chain_positions_follow_the_channel_order(tmp_path):
    path = tmp_path / "chain.bvh"
    path.write_text(CHAIN)
    motion = read_bvh(path)
    assert motion.names == ("Hips", "Knee", "Knee_end") and motion.parents.tolist() == [-1, 0, 1]
    positions, _ = forward_kinematics(motion)
    np.testing.assert_allclose(positions[0], [[1, 2, 3], [1, -8, 3], [1, -13, 3]])
    # Frame 1: hips turned 90 deg about z (-y -> +x), knee 90 deg about x (-y -> -z in its frame).
    np.testing.assert_allclose(positions[1], [[0, 0, 0], [10, 0, 0], [10, 0, -5]], atol=1e-12)


def test_malformed_channels_name_the_line(tmp_path):
    path = tmp_path / "bad.bvh"
    path.write_text(CHAIN.replace("CHANNELS 3 Zrotation Yrotation Xrotation", "CHANNELS 3 Zrotation Wrotation Xrotation"))
    with pytest.raises(InvalidInput) as info:
        read_bvh(path)
    [problem] = info.value.report.errors
    assert problem.path == "line 9" and "[XYZ]rotation" in problem.expected


def test_short_motion_section_is_reported(tmp_path):
    path = tmp_path / "short.bvh"
    path.write_text(CHAIN.replace("Frames: 2", "Frames: 3"))
    with pytest.raises(InvalidInput) as info:
        read_bvh(path)
    assert "3 rows of 9 numbers" in info.value.report.errors[0].expected


def test_cmu_clip_has_its_documented_size():
    motion = read_bvh(data_path("cmu_mocap", "01_01.bvh"))
    assert motion.num_frames == 2752 and motion.frame_time == pytest.approx(1 / 120, abs=1e-6)
    assert sum(not n.endswith("_end") for n in motion.names) == 31


def test_cmu_forward_kinematics_keeps_bone_lengths_rigid():
    motion = read_bvh(data_path("cmu_mocap", "01_01.bvh"))
    points = cmu_points(motion, slice(0, None, 50))
    thigh = np.linalg.norm(points["left_knee"] - points["left_hip"], axis=1)
    forearm = np.linalg.norm(points["right_wrist"] - points["right_elbow"], axis=1)
    # LeftLeg offset (2.44811, -6.72613, 0) and RightHand offset in CMU units.
    np.testing.assert_allclose(thigh, np.hypot(2.44811, 6.72613) * CMU_UNIT_MM, rtol=1e-9)
    assert np.ptp(forearm) < 1e-9 * forearm.mean()


def test_cmu_poses_on_the_benchmark_skeleton_are_mostly_upright():
    poses = load_bvh_poses(data_path("cmu_mocap", "01_01.bvh"), "posetrack15", step=100)
    assert poses.shape == (28, 15, 3)
    # y is up: the head top is well over a metre above the ankles in a typical frame (the clip
    # also climbs, so not in every one).
    assert np.median(poses[:, 14, 1] - poses[:, [0, 5], 1].min(axis=1)) > 1200
