"""Box tracking and spatio-temporal graph partitioning on hand-built evidence."""

from __future__ import annotations

import numpy as np
import pytest
from test_baselines_ljpa import TEMPLATE, template_models

from baselines.bbox_tracking import iou_matrix, nms, track_boxes
from baselines.evidence import Evidence
from baselines.stgraph import (
    TEMPORAL_JOINTS,
    build_graph,
    build_window,
    filter_partitions,
    partition,
    stgraph_sequence,
)
from evaluator.joints import NUM_JOINTS


def _evidence(num_frames, persons, *, boxes=None, clutter=0, seed=0):
    """Evidence of people moving linearly: ``persons`` = [(x0, y0, vx, height), ...].

    Every joint is detected with score 0.9; temporal correspondences link same-type candidates of
    one person 1..3 frames apart with cue 0.9 and of different persons with cue 0.05.
    """
    rng = np.random.default_rng(seed)
    frame, joint, xy, score, owner = [], [], [], [], []
    for f in range(num_frames):
        for p, (x0, y0, vx, h) in enumerate(persons):
            frame += [f] * NUM_JOINTS
            joint += list(range(NUM_JOINTS))
            xy.append(np.array([x0 + vx * f, y0]) + TEMPLATE * h)
            score += [0.9] * NUM_JOINTS
            owner += [p] * NUM_JOINTS
        for _ in range(clutter):
            frame.append(f)
            joint.append(int(rng.integers(NUM_JOINTS)))
            xy.append(rng.uniform([0, 0], [1200, 700], (1, 2)))
            score.append(0.3)
            owner.append(-1)
    frame = np.array(frame, dtype=np.intp)
    joint = np.array(joint, dtype=np.int8)
    xy = np.vstack(xy) if xy else np.zeros((0, 2))
    owner = np.array(owner)
    ca, cb, cv = [], [], []
    for a in range(frame.size):
        for b in range(a + 1, frame.size):
            gap = frame[b] - frame[a]
            if 1 <= gap <= 3 and joint[a] == joint[b] and owner[a] >= 0 and owner[b] >= 0:
                ca.append(a)
                cb.append(b)
                cv.append(0.9 if owner[a] == owner[b] else 0.05)
    if boxes is None:
        bf, bx, bs = [], [], []
        for f in range(num_frames):
            for x0, y0, vx, h in persons:
                bf.append(f)
                bx.append([x0 + vx * f - 0.3 * h, y0 - 0.55 * h, x0 + vx * f + 0.3 * h, y0 + 0.55 * h])
                bs.append(0.9)
        boxes = (np.array(bf, dtype=np.intp), np.array(bx, dtype=np.float64), np.array(bs))
    return Evidence(
        sequence="000001_synth_test", image_size=(1280, 720),
        image_ids=10000000000 + 10000 + np.arange(num_frames, dtype=np.int64),
        cand_frame=frame, cand_joint=joint, cand_xy=xy, cand_score=np.array(score, dtype=np.float64),
        box_frame=boxes[0], box_xyxy=boxes[1], box_score=boxes[2],
        corr_a=np.array(ca, dtype=np.intp), corr_b=np.array(cb, dtype=np.intp), corr_value=np.array(cv),
    )


def test_iou_of_half_overlapping_boxes_is_one_third():
    assert iou_matrix(np.array([[0, 0, 2, 1]]), np.array([[1, 0, 3, 1]]))[0, 0] == pytest.approx(1 / 3)


def test_nms_keeps_the_best_of_overlapping_boxes():
    boxes = np.array([[0, 0, 10, 10], [1, 0, 11, 10], [50, 50, 60, 60]], dtype=float)
    assert nms(boxes, np.array([0.6, 0.9, 0.5])).tolist() == [1, 2]


def _box_evidence(rows):
    frame = np.array([r[0] for r in rows], dtype=np.intp)
    return _evidence(max(frame) + 1, [], boxes=(frame, np.array([r[1] for r in rows], float),
                                                 np.array([r[2] for r in rows], float)))


def test_tracks_follow_two_walkers_and_bridge_a_missed_box():
    rows = []
    for f in range(10):
        rows.append((f, [100 + 10 * f, 100, 160 + 10 * f, 260], 0.9))
        if f != 4:  # the second walker's box is missed once
            rows.append((f, [600 - 10 * f, 100, 660 - 10 * f, 260], 0.8))
    tracks = track_boxes(_box_evidence(rows))
    assert sorted(set(tracks.track.tolist())) == [0, 1]
    second = tracks.track == 1
    assert tracks.frame[second].tolist() == list(range(10))
    assert tracks.interpolated[second].tolist() == [f == 4 for f in range(10)]
    assert tracks.box_xyxy[second & (tracks.frame == 4)][0].tolist() == [560.0, 100.0, 620.0, 260.0]


def test_tracks_shorter_than_seven_frames_are_dropped():
    rows = [(f, [100, 100, 160, 260], 0.9) for f in range(10)]
    rows += [(f, [900, 100, 960, 260], 0.9) for f in range(6)]  # a 6-frame false positive
    tracks = track_boxes(_box_evidence(rows))
    assert set(tracks.track.tolist()) == {0}
    assert tracks.frame.tolist() == list(range(10))


def test_low_score_boxes_are_ignored():
    rows = [(f, [100, 100, 160, 260], 0.3) for f in range(10)]
    assert track_boxes(_box_evidence(rows)).frame.size == 0


def test_window_holds_fixed_nodes_of_the_previous_three_frames():
    evidence = _evidence(40, [(300, 400, 2, 200)])
    models = template_models()
    graph = build_graph(evidence, models)
    labels = np.full(graph.num_nodes, -1, dtype=np.int64)
    labels[graph.frame < 31] = 0
    win = build_window(graph, models, labels, 31)
    fixed_frames = graph.frame[win.nodes[win.fixed_labels >= 0]]
    assert sorted(set(fixed_frames.tolist())) == [28, 29, 30]
    assert sorted(set(graph.frame[win.nodes[win.fixed_labels < 0]].tolist())) == list(range(31, 40))
    # Temporal edges into the window: 4 joint types, from 3 fixed frames to the first 3 new ones (6 pairs).
    assert win.num_temporal == len(TEMPORAL_JOINTS) * 6 + len(TEMPORAL_JOINTS) * (3 * 9 - 6)


def test_two_people_keep_their_track_ids_across_windows():
    evidence = _evidence(45, [(300, 400, 2, 200), (800, 400, -2, 200)], clutter=3)
    persons = stgraph_sequence(evidence, template_models())
    assert sorted(set(persons.track.tolist())) == [0, 1]
    for track in (0, 1):
        frames = persons.frame[persons.track == track]
        assert frames.tolist() == list(range(45))
    # Track 0 is the person on the left in every frame, with all 15 joints.
    left = persons.keypoints[persons.track == 0][:, :, 0].mean(axis=1)
    right = persons.keypoints[persons.track == 1][:, :, 0].mean(axis=1)
    assert np.all(left < right)
    assert np.isfinite(persons.scores).all()


def test_partition_never_puts_two_people_in_one_cluster():
    evidence = _evidence(10, [(300, 400, 0, 200), (700, 400, 0, 200)])
    models = template_models()
    graph = build_graph(evidence, models)
    labels = partition(graph, models, window=5)
    owner = (np.arange(graph.num_nodes) // NUM_JOINTS) % 2
    for lab in np.unique(labels):
        assert np.unique(owner[labels == lab]).size == 1


def test_short_and_sparse_partitions_are_removed():
    evidence = _evidence(10, [(300, 400, 0, 200)])
    graph = build_graph(evidence, template_models())
    labels = np.zeros(graph.num_nodes, dtype=np.int64)
    labels[graph.frame >= 4] = 1  # cluster 0: frames 0-3 (too short); cluster 1: frames 4-9
    labels[(graph.frame >= 4) & (graph.joint >= 5)] = 2  # leaves cluster 1 with 5 nodes per frame
    out = filter_partitions(graph, labels, min_frames=5)
    assert set(out[labels == 0].tolist()) == {-1}
    assert set(out[labels == 1].tolist()) == {-1}
    assert set(out[labels == 2].tolist()) == {2}
