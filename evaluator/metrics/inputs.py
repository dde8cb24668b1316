"""Per-sequence metric inputs: what the matching stage hands to every metric.

Built once per (GT sequence, prediction sequence) by ``evaluator.matching``; every metric reads
these arrays and returns statistics that merge across sequences by addition/concatenation.
All 15 joints live in one structure (a ``joint`` column), so metrics vectorise over joints.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..joints import NUM_JOINTS


@dataclass(frozen=True, eq=False)
class DetectionInput:
    """Pose-estimation (AP) input of one sequence: scored predicted joints and GT counts.

    Every predicted joint is one entry with its confidence and whether it was a true positive after
    the per-frame person matching (PCKh). Entries are in file order (frame, person, joint), which
    is the order poseval's tie-breaking depends on; sequences concatenate in name order.
    """

    joint: np.ndarray  # (K,) intp, internal joint index
    score: np.ndarray  # (K,) float64
    is_tp: np.ndarray  # (K,) bool
    num_gt: np.ndarray  # (15,) int64, annotated GT joints per joint type

    @classmethod
    def merge(cls, items: Sequence[DetectionInput]) -> DetectionInput:
        """Concatenate in the given (sequence) order; GT counts add up."""
        if not items:
            return cls(np.zeros(0, np.intp), np.zeros(0), np.zeros(0, bool), np.zeros(NUM_JOINTS, np.int64))
        return cls(
            joint=np.concatenate([d.joint for d in items]),
            score=np.concatenate([d.score for d in items]),
            is_tp=np.concatenate([d.is_tp for d in items]),
            num_gt=np.sum([d.num_gt for d in items], axis=0),
        )

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"joint": self.joint.astype(np.int8), "score": self.score, "is_tp": self.is_tp, "num_gt": self.num_gt}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> DetectionInput:
        return cls(arrays["joint"].astype(np.intp), arrays["score"], arrays["is_tp"], arrays["num_gt"])


@dataclass(frozen=True, eq=False)
class TrackingInput:
    """Pose-tracking input of one sequence over its evaluated frames, all joints together.

    One GT entry per (frame, GT person annotating joint j); one prediction entry per
    (frame, predicted person predicting joint j). ``pair_*`` lists every (GT, prediction) entry
    pair of the same frame and joint whose normalised distance is within the gate (d <= 0.5).
    Frames are the protocol's evaluated frames, renumbered 0..num_frames-1 in time order.
    """

    num_frames: int
    gt_joint: np.ndarray  # (G,) intp
    gt_frame: np.ndarray  # (G,) intp
    gt_id: np.ndarray  # (G,) int64 GT track id
    gt_occluded: np.ndarray  # (G,) bool, GT flags the joint occluded (v == 1)
    pred_joint: np.ndarray  # (H,) intp
    pred_frame: np.ndarray  # (H,) intp
    pred_id: np.ndarray  # (H,) int64 predicted track id
    pred_score: np.ndarray  # (H,) float64 person score (annotation ``score``, else mean joint score)
    pair_gt: np.ndarray  # (M,) intp, index into the gt_* arrays
    pair_pred: np.ndarray  # (M,) intp, index into the pred_* arrays
    pair_dist: np.ndarray  # (M,) float64 normalised distance d = ||gt - pred|| / head_size, <= 0.5
    # poseval protocol only: frames with no GT or no predicted person, which poseval scores as
    # one miss plus one false positive per joint (their real entries are left out above).
    dummy_frames: int = 0
