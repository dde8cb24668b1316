"""Keypoint IDF1 per joint (Ristani et al. 2016, as computed by motmetrics).

Per joint j, GT trajectories are the GT track ids annotating j and predicted trajectories the
predicted track ids predicting j. A (GT id g, predicted id h) pair is a potential identity match in
every frame where both are present and the pair is gated (normalised distance d <= 0.5), so

    T_j[g, h] = number of frames in which (g, h) is a gated pair.

One global one-to-one assignment between GT ids and predicted ids maximises the matched frames:

    IDTP_j = max over assignments pi of  sum_g T_j[g, pi(g)]
    IDFN_j = (GT entries of joint j)         - IDTP_j
    IDFP_j = (predicted entries of joint j)  - IDTP_j

which is the same optimum as motmetrics' ``id_global_assignment`` (it minimises IDFN + IDFP, and
IDFN + IDFP = #GT + #pred - 2 IDTP). Then

    IDF1 = 2 IDTP / (2 IDTP + IDFP + IDFN),  IDP = IDTP / (IDTP + IDFP),  IDR = IDTP / (IDTP + IDFN).

The assignment is global per sequence: statistics of several sequences merge by adding the counts
(the assignment never spans two sequences, as in motmetrics' per-sequence accumulators).
Assumes at most one GT entry per (frame, joint, GT id) and one prediction entry per
(frame, joint, predicted id), which ``TrackingInput`` guarantees.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..joints import JOINT_NAMES, NUM_JOINTS
from .assignment import linear_sum_assignment  # SciPy imported on first use
from .inputs import TrackingInput
from .mergeable import Additive


@dataclass(frozen=True, eq=False)
class IdStats(Additive):
    """Identity counts per joint; sequences merge by addition."""

    idtp: np.ndarray  # (15,) int64
    idfp: np.ndarray  # (15,) int64
    idfn: np.ndarray  # (15,) int64

    def __add__(self, other: IdStats) -> IdStats:
        return IdStats(self.idtp + other.idtp, self.idfp + other.idfp, self.idfn + other.idfn)

    def to_array(self) -> np.ndarray:
        """(3, 15) int64: rows IDTP, IDFP, IDFN (the layout ``bootstrap`` resamples)."""
        return np.stack([self.idtp, self.idfp, self.idfn])

    @classmethod
    def from_array(cls, counts: np.ndarray) -> IdStats:
        counts = np.asarray(counts, dtype=np.int64)
        return cls(counts[0].copy(), counts[1].copy(), counts[2].copy())

    @classmethod
    def zeros(cls) -> IdStats:
        return cls.from_array(np.zeros((3, NUM_JOINTS), dtype=np.int64))


def merge_id_stats(stats: Iterable[IdStats]) -> IdStats:
    total = IdStats.zeros()
    for item in stats:
        total = total + item
    return total


def _joint_keys(joint: np.ndarray, track_id: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dense index of each entry's (joint, track id) key, keys sorted joint-major; and key joints."""
    _, id_rank = np.unique(track_id, return_inverse=True)
    num_ids = int(id_rank.max()) + 1 if id_rank.size else 1
    combined = joint.astype(np.int64) * num_ids + id_rank
    keys, key_index = np.unique(combined, return_inverse=True)
    return key_index.reshape(-1), (keys // num_ids).astype(np.intp)


def idf1_stats(inp: TrackingInput) -> IdStats:
    """IDTP, IDFP, IDFN per joint of one sequence (global ID assignment per joint, gate d <= 0.5):
    IDTP = max over one-to-one id assignments of the matched frames, IDFN = #GT - IDTP,
    IDFP = #pred - IDTP.

    >>> import numpy as np
    >>> from evaluator.metrics.inputs import TrackingInput
    >>> a = np.array  # one GT track (id 7) of joint 0 in two frames, predicted as id 1 then id 2
    >>> inp = TrackingInput(num_frames=2, gt_joint=a([0, 0]), gt_frame=a([0, 1]), gt_id=a([7, 7]),
    ...     gt_occluded=a([False, False]), pred_joint=a([0, 0]), pred_frame=a([0, 1]), pred_id=a([1, 2]),
    ...     pred_score=a([0.9, 0.4]), pair_gt=a([0, 1]), pair_pred=a([0, 1]), pair_dist=a([0.1, 0.2]))
    >>> stats = idf1_stats(inp)  # GT id 7 keeps one of the two predicted ids for one frame
    >>> int(stats.idtp[0]), int(stats.idfp[0]), int(stats.idfn[0])
    (1, 1, 1)
    """
    num_gt = np.bincount(inp.gt_joint, minlength=NUM_JOINTS).astype(np.int64)
    num_pred = np.bincount(inp.pred_joint, minlength=NUM_JOINTS).astype(np.int64)
    idtp = np.zeros(NUM_JOINTS, dtype=np.int64)
    if inp.pair_gt.size:
        gt_key, gt_key_joint = _joint_keys(inp.gt_joint, inp.gt_id)
        pred_key, pred_key_joint = _joint_keys(inp.pred_joint, inp.pred_id)
        rows = gt_key[inp.pair_gt]
        cols = pred_key[inp.pair_pred]
        num_rows, num_cols = gt_key_joint.size, pred_key_joint.size
        # Co-occurrence counts T[g, h] for all joints at once; pairs never cross joints, so the
        # matrix is block-diagonal and each joint's block is solved on its own.
        together = np.bincount(rows * num_cols + cols, minlength=num_rows * num_cols)
        together = together.reshape(num_rows, num_cols)
        row_bounds = np.searchsorted(gt_key_joint, np.arange(NUM_JOINTS + 1))
        col_bounds = np.searchsorted(pred_key_joint, np.arange(NUM_JOINTS + 1))
        paired_joints = np.unique(inp.gt_joint[inp.pair_gt])
        for j in paired_joints:
            block = together[row_bounds[j] : row_bounds[j + 1], col_bounds[j] : col_bounds[j + 1]]
            r, c = linear_sum_assignment(block, maximize=True)
            idtp[j] = int(block[r, c].sum())
    return IdStats(idtp=idtp, idfp=num_pred - idtp, idfn=num_gt - idtp)


def _ratio(numerator: np.ndarray, denominator: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(denominator > 0, 100.0 * numerator / np.maximum(denominator, 1), np.nan)


def idf1_values(idtp: np.ndarray, idfp: np.ndarray, idfn: np.ndarray) -> dict[str, np.ndarray]:
    """IDF1, IDP, IDR in percent from counts of any shape (NaN where undefined):

        IDF1 = 2 IDTP / (2 IDTP + IDFP + IDFN),  IDP = IDTP / (IDTP + IDFP),  IDR = IDTP / (IDTP + IDFN)

    >>> values = idf1_values(3, 1, 1)
    >>> float(values["idf1"]), float(values["idp"]), float(values["idr"])
    (75.0, 75.0, 75.0)
    """
    idtp, idfp, idfn = (np.asarray(a, dtype=np.float64) for a in (idtp, idfp, idfn))
    return {
        "idf1": _ratio(2 * idtp, 2 * idtp + idfp + idfn),
        "idp": _ratio(idtp, idtp + idfp),
        "idr": _ratio(idtp, idtp + idfn),
    }


def idf1_result(stats: IdStats) -> dict[str, Any]:
    """Per-joint and Total IDF1 / IDP / IDR (percent) and the counts.

    Total pools the counts over the 15 joints before applying the formulas
    (IDF1_total = 2 sum_j IDTP_j / sum_j (2 IDTP_j + IDFP_j + IDFN_j)), i.e. every GT and
    predicted joint entry weighs the same. A joint with neither GT nor predictions is NaN (JSON null).

    >>> import numpy as np
    >>> from evaluator.metrics.inputs import TrackingInput
    >>> a = np.array  # one GT track (id 7) of joint 0 in two frames, predicted as id 1 then id 2
    >>> inp = TrackingInput(num_frames=2, gt_joint=a([0, 0]), gt_frame=a([0, 1]), gt_id=a([7, 7]),
    ...     gt_occluded=a([False, False]), pred_joint=a([0, 0]), pred_frame=a([0, 1]), pred_id=a([1, 2]),
    ...     pred_score=a([0.9, 0.4]), pair_gt=a([0, 1]), pair_pred=a([0, 1]), pair_dist=a([0.1, 0.2]))
    >>> result = idf1_result(idf1_stats(inp))
    >>> result["idf1"]["total"], result["counts"]["idtp"]["total"]
    (50.0, 1)
    """
    per_joint = idf1_values(stats.idtp, stats.idfp, stats.idfn)
    totals = idf1_values(stats.idtp.sum(), stats.idfp.sum(), stats.idfn.sum())
    result: dict[str, Any] = {}
    for name, values in per_joint.items():
        table = {joint: float(values[j]) for j, joint in enumerate(JOINT_NAMES)}
        table["total"] = float(totals[name])
        result[name] = table
    counts = {"idtp": stats.idtp, "idfp": stats.idfp, "idfn": stats.idfn}
    result["counts"] = {
        name: {**{joint: int(v[j]) for j, joint in enumerate(JOINT_NAMES)}, "total": int(v.sum())}
        for name, v in counts.items()
    }
    return result
