"""2.5D -> 3D hand reconstruction: the quadratic, both roots, the bone-length prior, the command."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from baselines.cli import cli
from baselines.hands.anatomy import MEAN_BONE_LENGTHS
from baselines.hands.reconstruct import (
    normalised_rays,
    quadratic_coefficients,
    quadratic_roots,
    reconstruct,
)
from baselines.hands.synthetic import generate_hands, write_hand_split
from evaluator.pose3d.formats import read_hand3d


@pytest.fixture(scope="module")
def hands():
    # 1,000 hands, 30 % of them with the normalisation bone within 2 degrees of the viewing ray.
    return generate_hands(1000, seed=7, along_ray_fraction=0.3, max_ray_angle_deg=2.0)


def _true_zeta(h):
    s = np.linalg.norm(h.keypoints_3d[:, 5] - h.keypoints_3d[:, 0], axis=1)
    return h.keypoints_3d[:, 0, 2] / s, s


def test_true_root_depth_solves_the_quadratic_with_the_factor_2_in_b(hands):
    zeta, _ = _true_zeta(hands)
    a, b, c = quadratic_coefficients(normalised_rays(hands.keypoints_25d[..., :2], hands.cameras), hands.keypoints_25d[..., 2])
    scale = np.abs(a * zeta**2) + np.abs(b * zeta) + np.abs(c)
    assert np.max(np.abs(a * zeta**2 + b * zeta + c) / scale) < 1e-9
    # The thesis's printed b (without the 2) does not vanish at the true depth.
    assert np.median(np.abs(a * zeta**2 + b / 2 * zeta + c) / scale) > 1e-3


def test_quadratic_roots_are_both_roots_plus_first():
    a, b, c = np.array([1.0, 2.0, 1e-12]), np.array([-3.0, 4.0, 1.0]), np.array([2.0, -6.0, -1.0])
    roots = quadratic_roots(a, b, c)
    np.testing.assert_allclose(roots[:2], [[2.0, 1.0], [1.0, -3.0]])
    # a -> 0: the finite root stays exact (c / q form), the other runs off to -b / a.
    assert roots[2, 0] == pytest.approx(1 - 1e-12, abs=1e-15)  # 1 - a + O(a^2)
    assert roots[2, 1] == pytest.approx(-1e12, rel=1e-9)


def test_true_bone_lengths_reconstruct_normalised_hand_to_1e_9_and_absolute_to_1e_6_mm(hands):
    _zeta, s = _true_zeta(hands)
    rec = reconstruct(hands.keypoints_25d, hands.cameras, hands.bone_lengths, prior_sigma=1e-15)
    assert np.abs(rec.normalised_3d - hands.keypoints_3d / s[:, None, None]).max() < 1e-9
    assert np.abs(rec.keypoints_3d - hands.keypoints_3d).max() < 1e-6
    # The set really contains hands whose two roots both lie in front of the camera.
    assert rec.ambiguous.sum() > 100


def test_true_bone_lengths_are_exact_even_with_the_bone_on_the_viewing_ray():
    # Within 0.01 deg the normalisation bone's equation carries almost no depth information
    # (exactly on the ray it reads 0 = 0); the other bones fix the depth.
    h = generate_hands(1000, seed=11, along_ray_fraction=1.0, max_ray_angle_deg=0.01)
    _, s = _true_zeta(h)
    rec = reconstruct(h.keypoints_25d, h.cameras, h.bone_lengths, prior_sigma=1e-15)
    assert np.abs(rec.normalised_3d - h.keypoints_3d / s[:, None, None]).max() < 1e-9
    assert np.abs(rec.keypoints_3d - h.keypoints_3d).max() < 1e-6


def test_plus_root_fails_on_along_ray_hands_and_the_prior_repairs_it(hands):
    zeta, _ = _true_zeta(hands)
    plus = reconstruct(hands.keypoints_25d, hands.cameras, hands.bone_lengths, root_choice="plus")
    prior = reconstruct(hands.keypoints_25d, hands.cameras, hands.bone_lengths)
    plus_wrong = np.abs(plus.root_depth - zeta) > 1e-6 * zeta
    assert plus_wrong.sum() > 50
    assert plus_wrong[~hands.along_ray].sum() <= 0.01 * (~hands.along_ray).sum()
    assert not (np.abs(prior.root_depth - zeta) > 1e-6 * zeta).any()


def test_mean_length_prior_picks_the_right_root_for_most_ambiguous_hands(hands):
    zeta, _ = _true_zeta(hands)
    rec = reconstruct(hands.keypoints_25d, hands.cameras)  # built-in means, not the true lengths
    wrong = np.abs(rec.root_depth - zeta) > 1e-6 * zeta
    assert wrong.mean() < 0.02
    assert wrong[rec.ambiguous].mean() < 0.1


def test_mean_prior_scale_error_follows_the_hand_size(hands):
    _, s = _true_zeta(hands)
    rec = reconstruct(hands.keypoints_25d, hands.cameras)
    right = np.abs(rec.normalised_3d[:, 0, 2] - _true_zeta(hands)[0]) < 1e-6
    # Scale from mean lengths is off by about the hand's size factor (uniform 0.85..1.15).
    rel = rec.scale[right] / s[right]
    assert rel.min() > 0.8 and rel.max() < 1.25
    assert np.median(np.abs(rel - 1)) < 0.1


def test_hand25d_command_round_trip_is_exact_with_noise_free_input(tmp_path):
    gt_dir, _ = write_hand_split(tmp_path / "split", num_sequences=2, frames_per_sequence=10, seed=3)
    in_dir = tmp_path / "in"
    in_dir.mkdir()
    for f in gt_dir.iterdir():  # noise-free 2.5D input: GT with only keypoints_25d kept
        doc = json.loads(f.read_text())
        for frame in doc["frames"]:
            for hand in frame["hands"]:
                del hand["keypoints_3d"], hand["keypoints_2d"]
        (in_dir / f.name).write_text(json.dumps(doc))
    res = CliRunner().invoke(cli, ["hand25d", str(in_dir), str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    gt, _ = read_hand3d(gt_dir)
    out, report = read_hand3d(tmp_path / "out")
    assert report.ok
    for name, seq in gt.items():
        # Mean-length prior: the shape is exact up to scale, so the root-relative direction matches.
        rel_gt = seq.keypoints_3d - seq.keypoints_3d[:, :1]
        rel_out = out[name].keypoints_3d - out[name].keypoints_3d[:, :1]
        cos = np.sum(rel_gt * rel_out, -1) / np.linalg.norm(rel_gt, axis=-1).clip(1e-12) / np.linalg.norm(rel_out, axis=-1).clip(1e-12)
        assert np.all(cos[:, 1:] > 1 - 1e-9)


def test_hand25d_command_rejects_a_bad_bone_length_file(tmp_path):
    _gt_dir, ev_dir = write_hand_split(tmp_path / "split", num_sequences=1, frames_per_sequence=2)
    (tmp_path / "bones.json").write_text(json.dumps([30.0] * 19 + [-1.0]))
    res = CliRunner().invoke(cli, ["hand25d", str(ev_dir), str(tmp_path / "out"), "--bone-lengths", str(tmp_path / "bones.json")])
    assert res.exit_code == 2
    assert "[19]" in res.output and "positive" in res.output


def test_hand25d_command_uses_the_given_bone_lengths(tmp_path):
    _gt_dir, ev_dir = write_hand_split(tmp_path / "split", num_sequences=1, frames_per_sequence=5, sigma_2d=0.0, sigma_z=0.0)
    (tmp_path / "bones.json").write_text(json.dumps((2 * MEAN_BONE_LENGTHS).tolist()))
    runner = CliRunner()
    assert runner.invoke(cli, ["hand25d", str(ev_dir), str(tmp_path / "a")]).exit_code == 0
    assert runner.invoke(cli, ["hand25d", str(ev_dir), str(tmp_path / "b"), "--bone-lengths", str(tmp_path / "bones.json")]).exit_code == 0
    a, _ = read_hand3d(tmp_path / "a")
    b, _ = read_hand3d(tmp_path / "b")
    for name in a:
        np.testing.assert_allclose(b[name].keypoints_3d, 2 * a[name].keypoints_3d, rtol=1e-9)
