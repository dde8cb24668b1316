"""Lifting end to end on the synthetic motion library, and the lift3d command."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from baselines.cli import cli
from baselines.lift3d.heldout import random_views
from baselines.lift3d.library import build_library
from baselines.lift3d.lifter import LiftConfig, lift
from baselines.lift3d.motions import synthetic_library_poses
from evaluator.pose3d.evaluate import body_errors
from evaluator.pose3d.formats import read_body3d
from evaluator.pose3d.metrics import joint_errors, similarity_procrustes
from evaluator.pose3d.skeletons import SKELETONS
from tests.conftest import data_path

SK = "posetrack15"


@pytest.fixture(scope="module")
def scene():
    poses, ids = synthetic_library_poses(SK, motions_per_kind=2, num_frames=40, seed=3)
    test = poses[ids % 2 == 0][::8]
    views = random_views(test, SK, np.random.default_rng(0))
    return poses, ids, views


def test_lifting_a_library_motion_is_far_better_than_the_mean_pose(scene):
    poses, _, views = scene
    lib = build_library(poses, SK)
    result = lift(lib, views.points_2d, views.intrinsics, LiftConfig(k=64))
    errors = body_errors(views.poses_cam, result.poses_3d, SKELETONS[SK].root_weights)
    mean_pose = np.broadcast_to(lib.poses.mean(axis=0), views.poses_cam.shape)
    mean_pa = joint_errors(views.poses_cam, similarity_procrustes(mean_pose, views.poses_cam)).mean()
    assert errors.procrustes.mean() < 0.5 * mean_pa
    assert errors.procrustes.mean() < 40.0
    # Depth comes from the 2D size: the absolute error stays within 10 % of the distance.
    assert np.median(np.abs(result.poses_3d[..., 2].mean(1) - views.poses_cam[..., 2].mean(1)) / views.poses_cam[..., 2].mean(1)) < 0.1


def test_excluding_the_test_motions_from_the_library_costs_accuracy(scene):
    poses, ids, views = scene
    incl = lift(build_library(poses, SK), views.points_2d, views.intrinsics, LiftConfig(k=64))
    excl = lift(build_library(poses[ids % 2 == 1], SK), views.points_2d, views.intrinsics, LiftConfig(k=64))
    w = SKELETONS[SK].root_weights
    assert body_errors(views.poses_cam, incl.poses_3d, w).procrustes.mean() < body_errors(views.poses_cam, excl.poses_3d, w).procrustes.mean()


def _input_file(path, views, with_2d=True):
    people = [{"track_id": 1, **({"joints_2d": p.tolist()} if with_2d else {})} for p in views.points_2d[:3]]
    fx, fy, cx, cy = views.intrinsics[0]
    doc = {"skeleton": SK, "camera": {"fx": fx, "fy": fy, "cx": cx, "cy": cy},
           "frames": [{"frame_id": i, "people": [p]} for i, p in enumerate(people)]}
    path.write_text(json.dumps(doc))


def test_lift3d_command_writes_3d_joints_for_every_person(tmp_path, scene):
    _, _, views = scene
    _input_file(tmp_path / "in.json", views)
    res = CliRunner().invoke(cli, ["lift3d", str(tmp_path / "in.json"), str(tmp_path / "out.json"), "--k", "32",
                                 "--motions-per-kind", "1"])
    assert res.exit_code == 0, res.output
    seqs, report = read_body3d(tmp_path / "out.json", require=("joints_3d", "joints_2d"))
    assert report.ok
    [seq] = seqs.values()
    assert seq.joints_3d.shape == (3, 15, 3) and (seq.joints_3d[..., 2] > 1000).all()
    np.testing.assert_allclose(seq.joints_2d, views.points_2d[:3], atol=1e-5)


def test_lift3d_command_exits_2_without_2d_joints(tmp_path, scene):
    _, _, views = scene
    _input_file(tmp_path / "in.json", views, with_2d=False)
    res = CliRunner().invoke(cli, ["lift3d", str(tmp_path / "in.json"), str(tmp_path / "out.json")])
    assert res.exit_code == 2
    assert "frames[0].people[0].joints_2d" in res.output


def test_body_split_gt_projects_to_its_2d_and_evidence_has_no_3d(tmp_path):
    from baselines.lift3d.heldout import write_body_split

    gt_dir, ev_dir = write_body_split(tmp_path, num_sequences=2, frames_per_sequence=5)
    gt, report = read_body3d(gt_dir, require=("joints_3d", "joints_2d"))
    ev, ev_report = read_body3d(ev_dir, require=("joints_2d",))
    assert report.ok and ev_report.ok and sorted(gt) == sorted(ev)
    for name, seq in gt.items():
        fx, fy, cx, cy = seq.camera
        uv = np.array([fx, fy]) * seq.joints_3d[..., :2] / seq.joints_3d[..., 2:] + np.array([cx, cy])
        np.testing.assert_allclose(uv, seq.joints_2d, atol=1e-5)
        assert np.isnan(ev[name].joints_3d).all()
        assert 0 < np.abs(ev[name].joints_2d - seq.joints_2d).mean() < 10  # 5 px noise


def test_lift3d_command_with_the_cmu_library(tmp_path):
    from baselines.lift3d.motions import load_bvh_poses

    bvh = data_path("cmu_mocap", "01_01.bvh")
    poses = load_bvh_poses(bvh, SK, step=40)
    views = random_views(poses[::10], SK, np.random.default_rng(2))
    _input_file(tmp_path / "in.json", views)
    res = CliRunner().invoke(cli, ["lift3d", str(tmp_path / "in.json"), str(tmp_path / "out.json"), "--library", str(bvh),
                                   "--step", "8", "--k", "64"])
    assert res.exit_code == 0, res.output
    assert "41280 entries" in res.output  # 2751 frames after the T-pose at step 8: 344 poses x 120 cameras
    [seq] = read_body3d(tmp_path / "out.json")[0].values()
    pa = joint_errors(views.poses_cam[:3], similarity_procrustes(seq.joints_3d, views.poses_cam[:3]))
    assert pa.mean() < 60.0  # library poses seen again: PA-MPJPE well under a body part's length
