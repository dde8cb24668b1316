"""Synthetic hand generator: geometry, joint limits, cameras and the 2.5D representation."""

import numpy as np

from baselines.hands.anatomy import MEAN_BONE_LENGTHS
from baselines.hands.reconstruct import bone_lengths
from baselines.hands.synthetic import generate_hands, hand_sequences, project


def test_bone_lengths_are_the_drawn_ones_and_average_to_the_prior():
    h = generate_hands(20000, seed=1)
    np.testing.assert_allclose(bone_lengths(h.keypoints_3d), h.bone_lengths, rtol=1e-12)
    np.testing.assert_allclose(h.bone_lengths.mean(axis=0) / MEAN_BONE_LENGTHS, 1.0, atol=0.01)


def test_hands_are_in_front_of_the_camera_and_roots_inside_the_image():
    h = generate_hands(5000, seed=2, along_ray_fraction=0.5)
    assert h.keypoints_3d[..., 2].min() > 50
    root = h.keypoints_2d[:, 0]
    assert (root[:, 0] >= 119).all() and (root[:, 0] <= 521).all() and (root[:, 1] >= 99).all() and (root[:, 1] <= 381).all()


def test_25d_has_a_unit_normalisation_bone_and_zero_root_depth():
    h = generate_hands(100, seed=3)
    s = np.linalg.norm(h.keypoints_3d[:, 5] - h.keypoints_3d[:, 0], axis=1)
    np.testing.assert_allclose(h.keypoints_25d[:, 0, 2], 0.0)
    np.testing.assert_allclose(h.keypoints_25d[:, 5, 2], (h.keypoints_3d[:, 5, 2] - h.keypoints_3d[:, 0, 2]) / s)
    np.testing.assert_allclose(h.keypoints_25d[..., :2], project(h.keypoints_3d, h.cameras))


def test_along_ray_hands_point_the_normalisation_bone_within_the_angle():
    h = generate_hands(2000, seed=4, along_ray_fraction=1.0, max_ray_angle_deg=2.0)
    bone = h.keypoints_3d[:, 5] - h.keypoints_3d[:, 0]
    ray = h.keypoints_3d[:, 0]
    cos = np.abs(np.sum(bone * ray, 1)) / np.linalg.norm(bone, axis=1) / np.linalg.norm(ray, axis=1)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() <= 2.0 + 1e-9


def test_fingers_flex_towards_the_palm_within_limits():
    h = generate_hands(3000, seed=5, sides=np.full(3000, "right"))
    # Angle between index proximal and middle phalanx = PIP flexion, limited to 110 degrees.
    p = h.keypoints_3d
    u, v = p[:, 6] - p[:, 5], p[:, 7] - p[:, 6]
    angle = np.degrees(np.arccos(np.sum(u * v, 1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)))
    assert angle.max() <= 110 + 1e-6 and angle.min() >= 0


def test_left_hands_mirror_right_hands():
    right = generate_hands(50, seed=6, sides=np.full(50, "right"))
    left = generate_hands(50, seed=6, sides=np.full(50, "left"))
    # Same seed, mirrored local frame: the chirality (sign of a triple product) flips.
    def chirality(p):
        return np.sign(np.einsum("nd,nd->n", np.cross(p[:, 5] - p[:, 0], p[:, 17] - p[:, 0]), p[:, 2] - p[:, 0]))
    assert (chirality(right.keypoints_3d) == -chirality(left.keypoints_3d)).all()


def test_sequences_have_one_camera_per_frame_and_at_most_one_hand_per_side():
    [seq] = hand_sequences(1, 30, seed=8)
    keys = list(zip(seq.frame_ids.tolist(), seq.sides.tolist()))
    assert len(set(keys)) == len(keys)
    np.testing.assert_array_equal(seq.cameras, seq.frame_cameras[seq.frame_ids])


def test_hand_split_is_deterministic_and_evidence_carries_only_noisy_25d(tmp_path):
    from baselines.hands.synthetic import write_hand_split
    from evaluator.pose3d.formats import read_hand3d

    gt_a, ev_a = write_hand_split(tmp_path / "a", num_sequences=2, frames_per_sequence=4, seed=5)
    gt_b, _ = write_hand_split(tmp_path / "b", num_sequences=2, frames_per_sequence=4, seed=5)
    assert [f.read_bytes() for f in sorted(gt_a.iterdir())] == [f.read_bytes() for f in sorted(gt_b.iterdir())]
    gt, _ = read_hand3d(gt_a, require=("keypoints_2d", "keypoints_3d", "keypoints_25d"))
    ev, report = read_hand3d(ev_a, require=("keypoints_25d",))
    assert report.ok
    for name, seq in gt.items():
        assert np.isnan(ev[name].keypoints_3d).all() and np.isnan(ev[name].keypoints_2d).all()
        assert 0 < np.abs(ev[name].keypoints_25d[..., :2] - seq.keypoints_25d[..., :2]).mean() < 6  # 3 px noise
