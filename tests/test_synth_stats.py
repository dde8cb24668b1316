"""Dataset statistics on a hand-built collection with known numbers."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.synth.stats import collection_stats
from evaluator.model import Sequence


def _collection():
    persons = Sequence.empty_persons(3)
    persons["person_frame"] = np.array([0, 0, 2])
    persons["track_ids"] = np.array([5, 6, 5])
    persons["keypoints"][:] = 10.0
    persons["visibility"][:] = 2
    persons["visibility"][0, :3] = 1  # 3 occluded joints
    persons["visibility"][1, :5] = 0  # 5 unannotated joints
    persons["keypoints"][1, :5] = np.nan
    persons["head_boxes"] = np.array([[0, 0, 30, 40], [0, 0, 60, 80], [0, 0, 30, 40]], dtype=float)
    seq = Sequence(
        name="000001_synth_val", source="test", image_ids=np.arange(4), frame_ids=np.arange(4),
        file_names=("a", "b", "c", "d"), is_labeled=np.array([True, False, True, True]),
        ignore_regions=((np.zeros((3, 2)),), (), (), ()), has_occlusion_flags=True, **persons,
    )
    return {seq.name: seq}


def test_counts_people_per_labeled_frame_and_track_lengths():
    stats = collection_stats(_collection())
    assert (stats["sequences"], stats["frames"], stats["labeled_frames"], stats["persons"], stats["tracks"]) == (1, 4, 3, 3, 2)
    assert stats["people_per_frame"]["histogram"] == [1, 1, 1]  # labeled frames hold 2, 1 and 0 people
    assert stats["people_per_frame"]["mean"] == pytest.approx(1.0)
    assert stats["track_length_labeled_frames"]["max"] == 2.0 and stats["track_length_labeled_frames"]["min"] == 1.0


def test_head_sizes_are_0_6_times_the_head_box_diagonal():
    stats = collection_stats(_collection())
    assert stats["head_size_px"]["min"] == pytest.approx(30.0)  # 0.6 * 50
    assert stats["head_size_px"]["max"] == pytest.approx(60.0)  # 0.6 * 100


def test_occlusion_and_truncation_rates():
    stats = collection_stats(_collection())
    assert stats["occlusion_rate"] == pytest.approx(3 / 40)  # occluded among 45 - 5 annotated joints
    assert stats["truncation_rate"] == pytest.approx(5 / 45)
    assert stats["ignore_regions_per_labeled_frame"] == pytest.approx(1 / 3)
