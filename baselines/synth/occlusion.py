"""Occlusion from depth order: which joints are hidden by a body part nearer to the camera.

Every person is a set of image-space capsules (limb segments with a radius proportional to the
person's head size ``s`` in pixels, see :data:`SEGMENTS`). Joint ``q`` of person ``i`` is
occluded when, for some capsule ``(a, b, r)`` of a person ``k`` (``k == i`` included, except the
segments of ``q``'s own body part):

    dist(q, [a, b]) < r   and   z_seg(t*) < z_q - margin,

where ``t*`` is the closest point's parameter on the segment and ``z_seg(t*)`` is the camera
depth interpolated between the segment ends. The nose is also occluded when it is behind the
head's centre line (the person looks away). Only persons whose boxes overlap are compared.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evaluator.joints import JOINT_INDEX, NUM_JOINTS

J = JOINT_INDEX
DEPTH_MARGIN = 0.15  # m; parts closer in depth than this do not hide each other (side by side)
NOSE_MARGIN = 0.05  # m behind the head axis -> looking away

# Body parts (a joint is never hidden by a segment of its own part, except by the torso column).
PART_OF_JOINT = np.array(
    [
        0, 0, 4, 4, 1, 1,  # right ankle, knee | hips (torso) | left knee, ankle
        2, 2, 4, 4, 3, 3,  # right wrist, elbow | shoulders (torso) | left elbow, wrist
        5, 5, 5,  # head_bottom, nose, head_top
    ],
    dtype=np.intp,
)
TORSO_COLUMN = -1  # marker for the mid-hip -> mid-shoulder segment

# (joint a, joint b, radius / head size, part). Joint -1 pairs are the torso column endpoints.
SEGMENTS: tuple[tuple[int, int, float, int], ...] = (
    (J["right_ankle"], J["right_knee"], 0.25, 0),
    (J["right_knee"], J["right_hip"], 0.33, 0),
    (J["left_hip"], J["left_knee"], 0.33, 1),
    (J["left_knee"], J["left_ankle"], 0.25, 1),
    (J["right_wrist"], J["right_elbow"], 0.20, 2),
    (J["right_elbow"], J["right_shoulder"], 0.25, 2),
    (J["left_shoulder"], J["left_elbow"], 0.25, 3),
    (J["left_elbow"], J["left_wrist"], 0.20, 3),
    (J["right_hip"], J["left_hip"], 0.40, 4),
    (J["right_shoulder"], J["left_shoulder"], 0.40, 4),
    (TORSO_COLUMN, TORSO_COLUMN, 0.45, TORSO_COLUMN),
    (J["head_bottom"], J["head_top"], 0.45, 5),
)
NUM_SEGMENTS = len(SEGMENTS)


def _may_hide() -> np.ndarray:
    """(15, S) bool: segment s of the same person may hide joint j."""
    allowed = np.ones((NUM_JOINTS, NUM_SEGMENTS), dtype=bool)
    for s, (a, b, _, part) in enumerate(SEGMENTS):
        for j in range(NUM_JOINTS):
            if j in (a, b) or (part != TORSO_COLUMN and PART_OF_JOINT[j] == part):
                allowed[j, s] = False
    return allowed


SELF_MAY_HIDE = _may_hide()


@dataclass(frozen=True, eq=False)
class Capsules:
    start: np.ndarray  # (F, P, S, 2) px
    end: np.ndarray  # (F, P, S, 2) px
    start_depth: np.ndarray  # (F, P, S) m
    end_depth: np.ndarray  # (F, P, S) m
    radius: np.ndarray  # (F, P, S) px


def body_capsules(joints: np.ndarray, joint_depth: np.ndarray, head_size: np.ndarray) -> Capsules:
    """Capsules of every person: joints (F, P, 15, 2), depths (F, P, 15), head sizes (F, P) px."""
    idx_a = np.array([max(a, 0) for a, _, _, _ in SEGMENTS])
    idx_b = np.array([max(b, 0) for _, b, _, _ in SEGMENTS])
    start, end = joints[:, :, idx_a], joints[:, :, idx_b]
    za, zb = joint_depth[:, :, idx_a], joint_depth[:, :, idx_b]
    radius = head_size[:, :, None] * np.array([r for _, _, r, _ in SEGMENTS])
    column = NUM_SEGMENTS - 2
    hips = joints[:, :, [J["right_hip"], J["left_hip"]]]
    shoulders = joints[:, :, [J["right_shoulder"], J["left_shoulder"]]]
    start = start.copy()
    end = end.copy()
    start[:, :, column] = hips.mean(2)
    end[:, :, column] = shoulders.mean(2)
    za = za.copy()
    zb = zb.copy()
    za[:, :, column] = joint_depth[:, :, [J["right_hip"], J["left_hip"]]].mean(2)
    zb[:, :, column] = joint_depth[:, :, [J["right_shoulder"], J["left_shoulder"]]].mean(2)
    # The torso is as wide as the projected shoulders (frontal) or as deep as the chest (profile).
    width = np.linalg.norm(shoulders[:, :, 0] - shoulders[:, :, 1], axis=-1)
    radius[:, :, column] = np.maximum(radius[:, :, column], 0.5 * width)
    return Capsules(start, end, za, zb, radius)


def _hidden_by(points, point_depth, caps_start, caps_end, za, zb, radius):
    """Capsule test, broadcasting: points (..., 2) and depths (...) against capsules (..., S, ...).

    Returns (..., S) bool: inside the capsule and behind it by more than DEPTH_MARGIN.
    """
    ax, ay = caps_start[..., 0], caps_start[..., 1]
    abx, aby = caps_end[..., 0] - ax, caps_end[..., 1] - ay
    apx, apy = points[..., 0, None] - ax, points[..., 1, None] - ay
    t = np.clip((apx * abx + apy * aby) / np.maximum(abx * abx + aby * aby, 1e-9), 0.0, 1.0)
    dx, dy = apx - t * abx, apy - t * aby
    z_seg = za + t * (zb - za)
    with np.errstate(invalid="ignore"):
        return (dx * dx + dy * dy < radius * radius) & (z_seg < point_depth[..., None] - DEPTH_MARGIN)


def occlusion_flags(
    joints: np.ndarray,
    joint_depth: np.ndarray,
    head_size: np.ndarray,
    present: np.ndarray,
    independent: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Occlusion of every joint of every present person.

    ``independent`` (P, P) bool marks pairs of different people not to test against each other
    (crowd members among themselves: never annotated, and they would dominate the cost).
    Returns ``occluded`` (F, P, 15) bool and ``occluder`` (F, P, 15) intp: the index of the
    nearest person (possibly the joint's own person) with a capsule hiding it, -1 when visible.
    """
    F, P = present.shape
    caps = body_capsules(joints, joint_depth, head_size)
    occluded = np.zeros((F, P, NUM_JOINTS), dtype=bool)
    occluder = np.full((F, P, NUM_JOINTS), -1, dtype=np.intp)

    finite = np.isfinite(joints)
    lo = np.where(finite, joints, np.inf).min(axis=2) - head_size[..., None]
    hi = np.where(finite, joints, -np.inf).max(axis=2) + head_size[..., None]
    ok = present & np.isfinite(lo).all(-1) & np.isfinite(hi).all(-1)
    overlap = (
        (lo[:, :, None, 0] < hi[:, None, :, 0])
        & (lo[:, None, :, 0] < hi[:, :, None, 0])
        & (lo[:, :, None, 1] < hi[:, None, :, 1])
        & (lo[:, None, :, 1] < hi[:, :, None, 1])
        & ok[:, :, None]
        & ok[:, None, :]
    )
    if independent is not None:
        overlap &= ~independent[None]
    overlap &= ~np.eye(P, dtype=bool)[None]  # self-occlusion is tested below, all joints at once

    # Other people: only joints inside the occluder's padded box can be hidden by it.
    f, i, k = np.nonzero(overlap)
    pts = joints[f, i]  # (n, 15, 2)
    with np.errstate(invalid="ignore"):
        inside = ((pts >= lo[f, k][:, None]) & (pts <= hi[f, k][:, None])).all(-1)
    n_idx, j_idx = np.nonzero(inside)
    fn, inn, kn = f[n_idx], i[n_idx], k[n_idx]
    hidden = _hidden_by(
        joints[fn, inn, j_idx], joint_depth[fn, inn, j_idx], caps.start[fn, kn], caps.end[fn, kn],
        caps.start_depth[fn, kn], caps.end_depth[fn, kn], caps.radius[fn, kn],
    ).any(-1)
    # Own body: every joint against every capsule of the same person, minus its own part.
    fs, ps = np.nonzero(ok)
    own = _hidden_by(
        joints[fs, ps], joint_depth[fs, ps], caps.start[fs, ps][:, None], caps.end[fs, ps][:, None],
        caps.start_depth[fs, ps][:, None], caps.end_depth[fs, ps][:, None], caps.radius[fs, ps][:, None],
    )
    own_n, own_j = np.nonzero((own & SELF_MAY_HIDE[None]).any(-1))
    fn = np.concatenate([fn[hidden], fs[own_n]])
    inn = np.concatenate([inn[hidden], ps[own_n]])
    kn = np.concatenate([kn[hidden], ps[own_n]])
    jn = np.concatenate([j_idx[hidden], own_j])
    if fn.size:
        # Per joint keep the nearest occluder: sort hidden (joint, occluder) entries by depth.
        torso = [J["right_hip"], J["left_hip"], J["right_shoulder"], J["left_shoulder"]]
        k_depth = joint_depth[fn, kn][:, torso].mean(-1)
        flat = (fn * P + inn) * NUM_JOINTS + jn
        order = np.lexsort((kn, k_depth, flat))
        flat, first = np.unique(flat[order], return_index=True)
        occluded.reshape(-1)[flat] = True
        occluder.reshape(-1)[flat] = kn[order][first]

    # Looking away: the nose is behind the head's axis.
    nose, hb, ht = J["nose"], J["head_bottom"], J["head_top"]
    axis_depth = 0.5 * (joint_depth[:, :, hb] + joint_depth[:, :, ht])
    with np.errstate(invalid="ignore"):
        away = present & (joint_depth[:, :, nose] > axis_depth + NOSE_MARGIN)
    newly = away & ~occluded[:, :, nose]
    occluded[:, :, nose] |= away
    occluder[:, :, nose] = np.where(newly, np.arange(P)[None, :], occluder[:, :, nose])
    return occluded, occluder
