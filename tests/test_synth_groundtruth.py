"""Synthetic GT: PoseTrack 2018 layout, labeling pattern, truncation, occlusion, track ids."""

from __future__ import annotations

import numpy as np
import orjson
import pytest
from matplotlib.path import Path as PolygonPath

from baselines.synth import generate_benchmark, generate_sequence
from baselines.synth.labeling import MIN_HEAD_SIZE
from evaluator.formats import load_collection
from evaluator.model import ABSENT, OCCLUDED, VISIBLE


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return generate_benchmark("tiny", 0, tmp_path_factory.mktemp("tiny"))


@pytest.fixture(scope="module")
def sequences():
    """Scene + GT of several val and train sequences (the in-memory truth behind the files)."""
    val = [generate_sequence("small", 11, "val", i, vid=100 + i) for i in range(6)]
    train = [generate_sequence("small", 11, "train", i, vid=200 + i) for i in range(3)]
    return val + train


def _scene_person(synthetic):
    """GT person -> scene person column (track ids are unique scene-wide)."""
    column = {int(t): p for p, t in enumerate(synthetic.scene.track_id) if t >= 0}
    return np.array([column[int(t)] for t in synthetic.gt.track_ids], dtype=np.intp)


@pytest.mark.parametrize("split", ["train", "val", "test"])
def test_gt_files_pass_the_evaluators_gt_reader_without_problems(tiny, split):
    collection, report = load_collection(tiny / split / "gt", role="gt")
    assert report.problems == []
    meta = orjson.loads((tiny / "benchmark.json").read_bytes())
    assert sorted(collection) == meta["splits"][split]
    assert all(seq.has_occlusion_flags for seq in collection.values())


@pytest.mark.parametrize("split", ["train", "val", "test"])
def test_posetrack_eval_validate_accepts_the_gt(tiny, split):
    from click.testing import CliRunner

    from evaluator.cli import cli

    run = CliRunner().invoke(cli, ["validate", str(tiny / split / "gt"), "--role", "gt"])
    assert run.exit_code == 0, run.output


def test_benchmark_json_names_size_seed_and_posetrack_like_sequences(tiny):
    meta = orjson.loads((tiny / "benchmark.json").read_bytes())
    assert (meta["size"], meta["seed"], meta["generator_version"]) == ("tiny", 0, "1")
    assert meta["splits"] == {
        "train": ["000001_synth_train", "000002_synth_train"],
        "val": ["000003_synth_val", "000004_synth_val", "000005_synth_val"],
        "test": ["000006_synth_test", "000007_synth_test", "000008_synth_test"],
    }


def test_image_ids_follow_posetrack_2018(tiny):
    doc = orjson.loads((tiny / "val" / "gt" / "000004_synth_val.json").read_bytes())
    first = doc["images"][0]
    assert first["id"] == 10_000_040_000 and first["frame_id"] == 10_000_040_000
    assert first["vid_id"] == "000004"
    assert first["file_name"] == "images/val/000004_synth_val/000000.jpg"
    assert [im["id"] - first["id"] for im in doc["images"]] == list(range(first["nframes"]))
    assert doc["categories"][0]["keypoints"][:3] == ["nose", "head_bottom", "head_top"]


def test_every_annotation_has_head_box_track_id_and_17_keypoints(tiny):
    doc = orjson.loads((tiny / "train" / "gt" / "000001_synth_train.json").read_bytes())
    assert doc["annotations"]
    for ann in doc["annotations"]:
        assert len(ann["keypoints"]) == 51
        assert ann["bbox_head"][2] > 0 and ann["bbox_head"][3] > 0
        assert isinstance(ann["track_id"], int)
        assert ann["keypoints"][3 * 3 : 3 * 5] == [0, 0, 0, 0, 0, 0]  # ears are never labeled


def test_train_labels_30_consecutive_middle_frames(sequences):
    for s in sequences[6:]:
        labeled = np.flatnonzero(s.gt.is_labeled)
        F = s.gt.num_frames
        assert len(labeled) == 30
        assert np.all(np.diff(labeled) == 1)
        assert labeled[0] == (F - 30) // 2


def test_val_labels_every_fourth_frame(sequences):
    for s in sequences[:6]:
        labeled = np.flatnonzero(s.gt.is_labeled)
        assert np.all(np.diff(labeled) == 4) and labeled[0] < 4
        assert len(labeled) == len(range(labeled[0], s.gt.num_frames, 4))


def test_annotations_only_in_labeled_frames(sequences):
    for s in sequences:
        assert s.gt.is_labeled[s.gt.person_frame].all()


def test_track_ids_unique_within_every_frame(sequences):
    for s in sequences:
        keys = s.gt.person_frame.astype(np.int64) * 1_000_000 + s.gt.track_ids
        assert np.unique(keys).size == keys.size


def test_shot_cut_starts_new_track_ids(sequences):
    with_cuts = [s for s in sequences if s.scene.shot_of_frame.max() > 0]
    assert with_cuts, "the fixture seeds contain shot cuts"
    for s in with_cuts:
        shot = s.scene.shot_of_frame[s.gt.person_frame]
        ids_by_shot = [set(s.gt.track_ids[shot == k].tolist()) for k in range(shot.max() + 1)]
        for a in range(len(ids_by_shot)):
            for b in range(a + 1, len(ids_by_shot)):
                assert not ids_by_shot[a] & ids_by_shot[b]


def test_joints_outside_the_image_are_unannotated(sequences):
    truncated = 0
    for s in sequences:
        width, height = s.scene.image_size
        people = _scene_person(s)
        xy = s.scene.joints[s.gt.person_frame, people]
        outside = (xy[..., 0] < 0) | (xy[..., 0] >= width) | (xy[..., 1] < 0) | (xy[..., 1] >= height)
        assert np.all(s.gt.visibility[outside] == ABSENT)
        annotated = s.gt.visibility != ABSENT
        kp = s.gt.keypoints[annotated]
        assert np.all((kp >= 0) & (kp < [width, height]))
        truncated += int(outside.sum())
    assert truncated > 0  # people do enter and leave the frame


def test_occluded_joints_have_a_nearer_occluder(sequences):
    """v == 1 exactly where the scene's depth-order test hid the joint, and the occluder is nearer."""
    occluded_total = 0
    for s in sequences:
        people = _scene_person(s)
        f = s.gt.person_frame
        occluder = s.scene.occluder[f, people]  # (N, 15)
        flagged = s.gt.visibility == OCCLUDED
        assert np.all(occluder[flagged] >= 0)
        assert np.all(occluder[s.gt.visibility == VISIBLE] == -1)
        n, j = np.nonzero(flagged & (occluder != people[:, None]))
        joint_depth = s.scene.joint_depth[f[n], people[n], j]
        occluder_nearest = np.nanmin(s.scene.joint_depth[f[n], occluder[n, j]], axis=-1)
        assert np.all(occluder_nearest < joint_depth)
        occluded_total += int(flagged.sum())
    assert occluded_total > 0


def test_annotated_people_are_big_enough_and_crowds_are_ignore_regions(sequences):
    covered = 0
    for s in sequences:
        people = _scene_person(s)
        assert np.all(s.scene.head_size[s.gt.person_frame, people] >= MIN_HEAD_SIZE)
        crowd = np.flatnonzero(s.scene.crowd_group >= 0)
        for f in np.flatnonzero(s.gt.is_labeled):
            inside = s.scene.in_image()[f, crowd]
            if not inside.any():
                continue
            points = s.scene.joints[f, crowd][inside]
            polygons = [PolygonPath(p) for p in s.gt.ignore_regions[f]]
            hit = np.zeros(len(points), bool)
            for poly in polygons:
                hit |= poly.contains_points(points, radius=1e-6) | poly.contains_points(points, radius=-1e-6)
            assert hit.mean() > 0.95
            covered += len(points)
    assert covered > 0


def test_people_enter_and_leave_the_frame(sequences):
    """Some present person is fully outside the image at one time and inside at another."""
    crossings = 0
    for s in sequences:
        seen = s.scene.in_image().any(-1)  # (F, P)
        for p in np.flatnonzero(s.scene.crowd_group < 0):
            frames = np.flatnonzero(s.scene.present[:, p])
            visible = seen[frames, p]
            crossings += int(np.count_nonzero(visible[1:] != visible[:-1]))
    assert crossings > 0
