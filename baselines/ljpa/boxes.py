"""L-JPA in a person box: select its candidates, solve, decode the person; and the argmax-only
baseline."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evaluator.joints import NUM_JOINTS

from .problem import LjpaProblem, cost_from_probability
from .solve import solve_reduced

TAU = 0.2  # candidates below this detector score are suppressed
MAX_PER_JOINT = 5  # at most N candidates per joint type and box


@dataclass(frozen=True, eq=False)
class PersonPose:
    """One decoded person: per joint a position (NaN when absent) and a confidence."""

    keypoints: np.ndarray  # (15, 2) float64, NaN where absent
    scores: np.ndarray  # (15,) float64, NaN where absent

    @property
    def num_joints(self) -> int:
        return int(np.isfinite(self.scores).sum())

    @property
    def score(self) -> float:
        """Person confidence: the mean confidence of its joints (0 when it has none)."""
        finite = self.scores[np.isfinite(self.scores)]
        return float(finite.mean()) if finite.size else 0.0


def merge_by_joint(joint: np.ndarray, xy: np.ndarray, score: np.ndarray) -> PersonPose:
    """Same-type detections of one person merged by confidence-weighted mean.

    ``x_j = sum_d p_d x_d / sum_d p_d`` over kept detections d of type j; the joint's confidence is
    the largest p_d among them.
    """
    weights = np.bincount(joint, weights=score, minlength=NUM_JOINTS)
    sx = np.bincount(joint, weights=score * xy[:, 0], minlength=NUM_JOINTS)
    sy = np.bincount(joint, weights=score * xy[:, 1], minlength=NUM_JOINTS)
    best = np.full(NUM_JOINTS, -np.inf)
    np.maximum.at(best, joint, score)
    present = weights > 0
    keypoints = np.full((NUM_JOINTS, 2), np.nan)
    keypoints[present, 0] = sx[present] / weights[present]
    keypoints[present, 1] = sy[present] / weights[present]
    scores = np.where(present, best, np.nan)
    return PersonPose(keypoints, scores)


def best_by_joint(joint: np.ndarray, xy: np.ndarray, score: np.ndarray) -> PersonPose:
    """Per joint type, the most confident detection (ties: the first)."""
    keypoints = np.full((NUM_JOINTS, 2), np.nan)
    scores = np.full(NUM_JOINTS, np.nan)
    if joint.size == 0:
        return PersonPose(keypoints, scores)
    order = np.lexsort((np.arange(joint.size), -score, joint))
    first = np.r_[True, joint[order][1:] != joint[order][:-1]]
    best = order[first]
    keypoints[joint[best]] = xy[best]
    scores[joint[best]] = score[best]
    return PersonPose(keypoints, scores)


def select_in_box(
    cand_xy: np.ndarray,
    cand_joint: np.ndarray,
    cand_score: np.ndarray,
    box_xyxy: np.ndarray,
    *,
    tau: float = TAU,
    max_per_joint: int = MAX_PER_JOINT,
) -> np.ndarray:
    """Indices of the candidates inside the box, score >= tau, best ``max_per_joint`` per type.

    Ties in score keep the lower index (stable sort), so the selection is deterministic.
    """
    x1, y1, x2, y2 = box_xyxy
    inside = (
        (cand_xy[:, 0] >= x1) & (cand_xy[:, 0] <= x2) & (cand_xy[:, 1] >= y1) & (cand_xy[:, 1] <= y2)
    )
    idx = np.flatnonzero(inside & (cand_score >= tau))
    if idx.size == 0:
        return idx
    # Sort by joint, then score descending; keep the first max_per_joint of each joint.
    order = np.lexsort((-cand_score[idx], cand_joint[idx]))
    idx = idx[order]
    joints = cand_joint[idx]
    first = np.searchsorted(joints, joints, side="left")
    rank = np.arange(idx.size) - first
    return np.sort(idx[rank < max_per_joint])


def argmax_pose(cand_xy: np.ndarray, cand_joint: np.ndarray, cand_score: np.ndarray, selected: np.ndarray) -> PersonPose:
    """Argmax-only baseline: the highest-scoring selected candidate of each joint type."""
    keypoints = np.full((NUM_JOINTS, 2), np.nan)
    scores = np.full(NUM_JOINTS, np.nan)
    if selected.size == 0:
        return PersonPose(keypoints, scores)
    order = selected[np.lexsort((-cand_score[selected], cand_joint[selected]))]
    joints = cand_joint[order]
    first = np.r_[True, joints[1:] != joints[:-1]]
    best = order[first]
    keypoints[cand_joint[best]] = cand_xy[best]
    scores[cand_joint[best]] = cand_score[best]
    return PersonPose(keypoints, scores)


@dataclass(frozen=True, eq=False)
class BoxAssociation:
    """L-JPA result for one box: the decoded person, the candidates considered and those kept."""

    pose: PersonPose
    candidates: np.ndarray  # indices into the frame's candidate arrays
    kept: np.ndarray  # subset of ``candidates``


def box_problem(xy: np.ndarray, joint: np.ndarray, unary_p: np.ndarray, box_xyxy: np.ndarray, models) -> LjpaProblem:
    """Costs of one box's candidates: unary from the calibrated probability, pairs from the
    spatial model with the box height as the scale and the in-box prior; groups: the joint types."""
    n = xy.shape[0]
    i, j = np.triu_indices(n, k=1)
    height = max(float(box_xyxy[3] - box_xyxy[1]), 1.0)
    p = models.box_spatial_probability(joint[i], xy[i], joint[j], xy[j], np.full(i.size, height))
    return LjpaProblem(cost_from_probability(unary_p), i, j, cost_from_probability(p), np.asarray(joint))


def associate_box(
    xy: np.ndarray,
    joint: np.ndarray,
    score: np.ndarray,
    box_xyxy: np.ndarray,
    models,
    *,
    tau: float = TAU,
    max_per_joint: int = MAX_PER_JOINT,
    solver: str = "bnb",
) -> BoxAssociation:
    """L-JPA in one box: select candidates, solve the reduced problem exactly (``solver`` as in
    :func:`solve_reduced`), decode the person.

    Joint positions: the most confident kept detection of each type; confidences: the calibrated
    (in-box) unary probabilities.
    """
    selected = select_in_box(xy, joint, score, box_xyxy, tau=tau, max_per_joint=max_per_joint)
    if selected.size == 0:
        empty = PersonPose(np.full((NUM_JOINTS, 2), np.nan), np.full(NUM_JOINTS, np.nan))
        return BoxAssociation(empty, selected, selected)
    sel_joint = joint[selected].astype(np.intp)
    unary_p = models.box_unary_probability(sel_joint, score[selected])
    problem = box_problem(xy[selected], sel_joint, unary_p, box_xyxy, models)
    keep = solve_reduced(problem, solver=solver)
    kept = selected[keep]
    # The person's joint is its most confident kept detection of that type. (The weighted mean of
    # all kept same-type detections, as stgraph merges, was measured worse on tiny val: mAP 43.7
    # against 49.5, because the detector's duplicates are spread around the joint.)
    pose = best_by_joint(sel_joint[keep], xy[kept], unary_p[keep])
    return BoxAssociation(pose, selected, kept)
