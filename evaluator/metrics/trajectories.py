"""Per-joint trajectory measures of the thesis's pose-tracking table: MT, ML, FM.

A GT joint trajectory is one (joint, GT track id) over the frames where the joint is annotated;
it is *tracked* in a frame when CLEAR MOT matched it there. With r = tracked frames / frames:
mostly tracked (MT) when r >= 0.8, mostly lost (ML) when r < 0.2, partially tracked otherwise.
A fragmentation (FM) is a return to tracked after an interruption within the trajectory's
tracked span (motmetrics' ``num_fragmentations``). Counts add up over sequences.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..joints import NUM_JOINTS
from .inputs import TrackingInput
from .mergeable import Additive

MOSTLY_TRACKED, MOSTLY_LOST = 0.8, 0.2
FIELDS = ("trajectories", "mostly_tracked", "partially_tracked", "mostly_lost", "fragmentations")


@dataclass(frozen=True, eq=False)
class TrajectoryCounts(Additive):
    """(5, 15) int64 counts, rows in ``FIELDS`` order; sequences merge by addition."""

    counts: np.ndarray


def trajectory_counts(inp: TrackingInput, matched: np.ndarray) -> np.ndarray:
    """(5, 15): trajectories, mostly tracked, partially tracked, mostly lost, fragmentations.

    With r = tracked frames / frames of a GT joint trajectory: MT when r >= 0.8, ML when r < 0.2.

    >>> import numpy as np
    >>> from evaluator.metrics.inputs import TrackingInput
    >>> a = np.array  # one GT track (id 7) of joint 0 in two frames, predicted as id 1 then id 2
    >>> inp = TrackingInput(num_frames=2, gt_joint=a([0, 0]), gt_frame=a([0, 1]), gt_id=a([7, 7]),
    ...     gt_occluded=a([False, False]), pred_joint=a([0, 0]), pred_frame=a([0, 1]), pred_id=a([1, 2]),
    ...     pred_score=a([0.9, 0.4]), pair_gt=a([0, 1]), pair_pred=a([0, 1]), pair_dist=a([0.1, 0.2]))
    >>> trajectory_counts(inp, np.array([True, True]))[:, 0]  # tracked in both frames: MT
    array([1, 1, 0, 0, 0])
    """
    out = np.zeros((len(FIELDS), NUM_JOINTS), dtype=np.int64)
    if inp.gt_joint.size == 0:
        return out
    _, dense_id = np.unique(inp.gt_id, return_inverse=True)
    key = inp.gt_joint.astype(np.int64) * (dense_id.max() + 1) + dense_id.reshape(-1)
    order = np.lexsort((inp.gt_frame, key))
    key, flags = key[order], matched[order].astype(np.int64)
    traj, start, length = np.unique(key, return_index=True, return_counts=True)
    tracked = np.add.reduceat(flags, start)
    joint = (traj // (dense_id.max() + 1)).astype(np.intp)
    ratio = tracked / length
    mt = ratio >= MOSTLY_TRACKED
    ml = ratio < MOSTLY_LOST
    # Resumptions: tracked again after an untracked entry that follows a tracked one.
    pos = np.arange(key.size)
    traj_of = np.searchsorted(traj, key)
    hit = flags == 1
    first_tracked = np.full(traj.size, key.size)
    np.minimum.at(first_tracked, traj_of[hit], pos[hit])
    same = np.append(False, key[1:] == key[:-1])
    previous_untracked = np.append(True, flags[:-1] == 0)
    resume = hit & same & previous_untracked & (pos > first_tracked[traj_of])
    out[0] = np.bincount(joint, minlength=NUM_JOINTS)
    out[1] = np.bincount(joint[mt], minlength=NUM_JOINTS)
    out[2] = np.bincount(joint[~mt & ~ml], minlength=NUM_JOINTS)
    out[3] = np.bincount(joint[ml], minlength=NUM_JOINTS)
    out[4] = np.bincount(joint[traj_of[resume]], minlength=NUM_JOINTS)
    return out
