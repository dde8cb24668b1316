"""In-memory records: one :class:`Sequence` per video, flat numpy arrays over all its persons.

File formats live in ``evaluator.formats``; metrics only ever see these arrays.
Joint axes use the internal order of ``evaluator.joints`` (15 joints).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .joints import NUM_JOINTS

# Visibility codes on the joint axis.
ABSENT, OCCLUDED, VISIBLE = 0, 1, 2


@dataclass(frozen=True, eq=False)
class Sequence:
    """A video's annotations (GT) or predictions.

    Frames (F of them) are in file order; persons (N) are sorted by frame, keeping file order
    within a frame. Absent joints have NaN coordinates and visibility ``ABSENT``.
    """

    name: str  # sequence name, the file stem, e.g. "000100_mpii_test"
    source: str  # where it came from, for messages
    image_ids: np.ndarray  # (F,) int64
    frame_ids: np.ndarray  # (F,) int64, PoseTrack 2018 frame_id (== image id when absent)
    file_names: tuple[str, ...]  # (F,)
    is_labeled: np.ndarray  # (F,) bool
    ignore_regions: tuple[tuple[np.ndarray, ...], ...]  # (F,) of polygons, each (K, 2) float64
    person_frame: np.ndarray  # (N,) intp, index into the frame arrays
    track_ids: np.ndarray  # (N,) int64
    keypoints: np.ndarray  # (N, 15, 2) float64, NaN where absent
    visibility: np.ndarray  # (N, 15) int8, ABSENT / OCCLUDED / VISIBLE
    joint_scores: np.ndarray  # (N, 15) float64, NaN where absent or not given
    person_scores: np.ndarray  # (N,) float64, NaN where the file gives none
    head_boxes: np.ndarray  # (N, 4) float64 x1, y1, x2, y2; NaN where absent
    boxes: np.ndarray  # (N, 4) float64 person box x1, y1, x2, y2; NaN where absent
    vid_id: str | None = None
    format: str = "posetrack18"  # "posetrack18", "posetrack17" or "posetrack21": what the file was
    # Keypoints are NaN only where the file marks them missing ((0, 0, 0) in 2018, no point in
    # 2017); ``visibility`` keeps the file's flag, so each protocol applies its own GT rule.
    has_occlusion_flags: bool = False  # GT distinguishes occluded (1) from visible (2)
    extra: dict[str, Any] = field(default_factory=dict)  # format details kept for round trips

    @property
    def num_frames(self) -> int:
        return int(self.image_ids.shape[0])

    @property
    def num_persons(self) -> int:
        return int(self.track_ids.shape[0])

    def frame_slices(self) -> np.ndarray:
        """(F + 1,) offsets: persons of frame f are ``offsets[f]:offsets[f + 1]``."""
        return np.searchsorted(self.person_frame, np.arange(self.num_frames + 1), side="left")

    @staticmethod
    def empty_persons(n: int = 0) -> dict[str, np.ndarray]:
        """Person arrays of length n filled as 'absent' (helper for builders)."""
        return {
            "person_frame": np.zeros(n, dtype=np.intp),
            "track_ids": np.zeros(n, dtype=np.int64),
            "keypoints": np.full((n, NUM_JOINTS, 2), np.nan),
            "visibility": np.zeros((n, NUM_JOINTS), dtype=np.int8),
            "joint_scores": np.full((n, NUM_JOINTS), np.nan),
            "person_scores": np.full(n, np.nan),
            "head_boxes": np.full((n, 4), np.nan),
            "boxes": np.full((n, 4), np.nan),
        }


# A set of sequences keyed by name, in name order (the order every protocol uses).
Collection = dict[str, Sequence]
