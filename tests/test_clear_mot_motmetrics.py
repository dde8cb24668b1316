"""CLEAR MOT counts of the posetrack protocol equal motmetrics' on random scenes.

motmetrics is fed, per joint and frame, the gated distances (NaN = no pairing), which is the
definition of DESIGN.md §4; its MATCH/SWITCH events then give the same counts as ours.
"""

from __future__ import annotations

import motmetrics
import numpy as np
import pytest
from posetrack_builders import HEAD_SIZE, person, sequence, write

from evaluator.evaluate import evaluate
from evaluator.formats import load_collection
from evaluator.joints import JOINT_INDEX, JOINT_NAMES, POSETRACK18_KEYPOINTS


def random_scene(rng: np.random.Generator, frames: int, crowded: bool = False):
    n_tracks = int(rng.integers(2, 6))
    # Crowded: people closer than a head size and duplicate detections, so the assignment has
    # stars (one object, several hypotheses and vice versa) and general conflicts.
    centres = rng.uniform(50, 600 if not crowded else 90, size=(n_tracks, 2))
    velocity = rng.normal(0, 6, size=(n_tracks, 2))
    pred_id = np.arange(n_tracks) + 100
    gt_frames, pred_frames = [], []
    for f in range(frames):
        pos = centres + f * velocity
        gt_frames.append([person(t, *pos[t]) for t in range(n_tracks) if rng.random() < 0.9])
        if rng.random() < 0.2:  # identity swap between two predicted tracks
            a, b = rng.choice(n_tracks, 2, replace=False)
            pred_id[[a, b]] = pred_id[[b, a]]
        people = []
        for t in range(n_tracks):
            if rng.random() < 0.85:
                ann = person(int(pred_id[t]), *pos[t])
                kp = np.array(ann["keypoints"], float).reshape(-1, 3)
                present = kp[:, 2] > 0
                kp[present, :2] += rng.normal(0, 9, size=(present.sum(), 2))
                ann["keypoints"] = kp.reshape(-1).tolist()
                people.append(ann)
        if rng.random() < 0.5:
            people.append(person(900 + f, *rng.uniform(50, 600, 2)))
        if crowded:
            for k, ann in enumerate(list(people)):
                if rng.random() < 0.5:
                    dup = dict(ann, track_id=2000 + 10 * f + k)
                    kp = np.array(ann["keypoints"], float).reshape(-1, 3)
                    present = kp[:, 2] > 0
                    kp[present, :2] += rng.normal(0, 6, size=(present.sum(), 2))
                    dup["keypoints"] = kp.reshape(-1).tolist()
                    people.append(dup)
        pred_frames.append(people)
    return gt_frames, pred_frames


def motmetrics_counts(gt_frames, pred_frames):
    names = ["num_objects", "num_misses", "num_false_positives", "num_switches", "num_detections"]
    totals = {n: np.zeros(len(JOINT_NAMES)) for n in names}
    mh = motmetrics.metrics.create()
    for j, joint in enumerate(JOINT_NAMES):
        k = POSETRACK18_KEYPOINTS.index(joint)
        acc = motmetrics.MOTAccumulator(auto_id=True)
        for gts, preds in zip(gt_frames, pred_frames):
            g = [(a["track_id"], a["keypoints"][3 * k : 3 * k + 2]) for a in gts if a["keypoints"][3 * k + 2] > 0]
            p = [(a["track_id"], a["keypoints"][3 * k : 3 * k + 2]) for a in preds if a["keypoints"][3 * k + 2] > 0]
            dist = np.full((len(g), len(p)), np.nan)
            for a, (_, gxy) in enumerate(g):
                for b, (_, pxy) in enumerate(p):
                    d = np.hypot(gxy[0] - pxy[0], gxy[1] - pxy[1]) / HEAD_SIZE
                    if d <= 0.5:
                        dist[a, b] = d
            acc.update([x[0] for x in g], [x[0] for x in p], dist)
        summary = mh.compute(acc, metrics=names, return_dataframe=False)
        for n in names:
            totals[n][j] = summary[n]
    return totals


@pytest.mark.parametrize("crowded", [False, True])
@pytest.mark.parametrize("seed", range(8))
def test_counts_equal_motmetrics_on_random_scene(tmp_path, seed, crowded):
    rng = np.random.default_rng(seed)
    gt_frames, pred_frames = random_scene(rng, frames=12, crowded=crowded)
    write(tmp_path / "gt", {"000001_mpii_test": sequence(gt_frames)})
    write(tmp_path / "pred", {"000001_mpii_test": sequence(pred_frames)})
    gt, _ = load_collection(tmp_path / "gt", "gt")
    pred, _ = load_collection(tmp_path / "pred", "pred")
    counts = evaluate(gt, pred, tasks="pose-tracking")["pose_tracking"]["counts"]
    expected = motmetrics_counts(gt_frames, pred_frames)
    for joint in JOINT_NAMES:
        j = JOINT_INDEX[joint]
        got = counts[joint]
        assert got["objects"] == expected["num_objects"][j], joint
        assert got["misses"] == expected["num_misses"][j], joint
        assert got["false_positives"] == expected["num_false_positives"][j], joint
        assert got["switches"] == expected["num_switches"][j], joint
        assert got["matches"] == expected["num_detections"][j], joint


def test_random_scenes_exercise_switches_misses_and_false_positives(tmp_path):
    rng = np.random.default_rng(0)
    totals = {"switches": 0, "misses": 0, "false_positives": 0}
    for _ in range(4):
        gt_frames, pred_frames = random_scene(rng, frames=12)
        expected = motmetrics_counts(gt_frames, pred_frames)
        totals["switches"] += expected["num_switches"].sum()
        totals["misses"] += expected["num_misses"].sum()
        totals["false_positives"] += expected["num_false_positives"].sum()
    assert all(v > 0 for v in totals.values()), totals
