"""Pairwise models: training labels, scale proxy, offsets, the tabulated spatial model."""

from __future__ import annotations

import numpy as np
import pytest
from test_baselines_tracking import _evidence

from baselines.pairwise import (
    GRID_HALF_WIDTH,
    GRID_STEP,
    SpatialGrid,
    candidate_scales,
    match_candidates,
    spatial_offsets,
)
from evaluator.joints import NUM_JOINTS
from evaluator.model import Sequence


def _gt(evidence, keypoints_by_frame, labeled):
    """GT with one person (track 7) per frame; head box 50 px diagonal -> head size 30 px."""
    n = len(keypoints_by_frame)
    persons = Sequence.empty_persons(n)
    persons["person_frame"] = np.arange(n, dtype=np.intp)
    persons["track_ids"] = np.full(n, 7, dtype=np.int64)
    persons["keypoints"] = np.array(keypoints_by_frame, dtype=np.float64)
    persons["visibility"] = np.full((n, NUM_JOINTS), 2, dtype=np.int8)
    persons["head_boxes"] = np.tile([0.0, 0.0, 30.0, 40.0], (n, 1))
    f = evidence.image_ids.shape[0]
    return Sequence(
        name=evidence.sequence, source="test", image_ids=evidence.image_ids, frame_ids=evidence.image_ids,
        file_names=tuple(f"{i}.jpg" for i in range(f)), is_labeled=np.array(labeled),
        ignore_regions=tuple(() for _ in range(f)), **persons,
    )


def test_candidates_match_the_gt_joint_within_half_a_head():
    evidence = _evidence(2, [(300, 400, 0, 200)])
    kps = evidence.cand_xy[:NUM_JOINTS].copy()
    shifted = kps.copy()
    shifted[0] += [14.0, 0.0]  # 14 px < 0.5 * 30 px: still a match
    shifted[1] += [16.0, 0.0]  # 16 px > 15 px: no match
    labels = match_candidates(evidence, _gt(evidence, [shifted, kps], [True, False]))
    assert labels[0] == 7 and labels[1] == -1
    assert (labels[2:NUM_JOINTS] == 7).all()
    assert (labels[NUM_JOINTS:] == -1).all()  # frame 1 is not labeled


def test_scale_is_the_height_of_the_best_containing_box():
    evidence = _evidence(1, [(300, 400, 0, 200)], boxes=(
        np.array([0, 0], dtype=np.intp),
        np.array([[0.0, 0.0, 1000.0, 1000.0], [200.0, 280.0, 400.0, 520.0]]),
        np.array([0.5, 0.9]),
    ))
    assert candidate_scales(evidence).tolist() == [240.0] * NUM_JOINTS


def test_scale_falls_back_to_the_frame_median_box_height():
    evidence = _evidence(1, [(300, 400, 0, 200)], boxes=(
        np.array([0, 0], dtype=np.intp), np.array([[900.0, 0.0, 950.0, 100.0], [900.0, 0.0, 950.0, 300.0]]),
        np.array([0.9, 0.9]),
    ))
    assert candidate_scales(evidence).tolist() == [200.0] * NUM_JOINTS


def test_offsets_point_from_the_lower_joint_type_to_the_higher():
    lo, hi, d = spatial_offsets(np.array([5, 2]), np.array([[0.0, 0.0], [0.0, 0.0]]), np.array([2, 5]),
                                np.array([[10.0, 20.0], [10.0, 20.0]]), np.array([10.0, 10.0]))
    assert lo.tolist() == [2, 2] and hi.tolist() == [5, 5]
    assert d.tolist() == [[-1.0, -2.0], [1.0, 2.0]]


def _grid_with(value_at):
    g = int(round(2 * GRID_HALF_WIDTH / GRID_STEP)) + 1
    axis = -GRID_HALF_WIDTH + GRID_STEP * np.arange(g)
    table = np.zeros((NUM_JOINTS, NUM_JOINTS, g, g))
    table[:] = value_at(axis[None, :], axis[:, None])
    return SpatialGrid(table)


def test_grid_lookup_is_bilinear_between_nodes():
    grid = _grid_with(lambda x, y: 0.5 + 0.1 * x + 0.2 * y)  # linear: interpolation is exact
    d = np.array([[0.0, 0.0], [0.33, -0.71], [-1.2, 1.05]])
    p = grid.probability(np.array([0, 1, 3]), np.array([4, 9, 12]), d)
    assert p == pytest.approx(0.5 + 0.1 * d[:, 0] + 0.2 * d[:, 1])


def test_grid_lookup_clamps_beyond_the_border_and_mirrors_same_type_offsets():
    grid = _grid_with(lambda x, y: 0.5 + 0.1 * x + 0.2 * y)
    far = grid.probability(np.array([0]), np.array([4]), np.array([[9.0, 0.0]]))
    assert far == pytest.approx([0.5 + 0.1 * GRID_HALF_WIDTH])
    same = grid.probability(np.array([3]), np.array([3]), np.array([[-0.5, -0.5]]))
    assert same == pytest.approx([0.5 + 0.1 * 0.5 + 0.2 * 0.5])
