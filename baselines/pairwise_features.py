"""Features of the pairwise models (:mod:`baselines.pairwise`): unary, spatial offsets (quadratic
and tree inputs), temporal, and the candidates' person scale."""

from __future__ import annotations

import numpy as np

from . import fpmath

SPATIAL_DIM = 9
TEMPORAL_DIM = 10
UNARY_DIM = 2


def _logit(p: np.ndarray) -> np.ndarray:
    p = np.clip(p, 1e-6, 1 - 1e-6)
    return fpmath.log(p) - fpmath.log1p(-p)


def unary_features(score: np.ndarray) -> np.ndarray:
    score = np.asarray(score, dtype=np.float64)
    return np.stack([_logit(score), score], axis=-1)


def spatial_offsets(
    joint_a: np.ndarray, xy_a: np.ndarray, joint_b: np.ndarray, xy_b: np.ndarray, scale: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(low type, high type, (P, 2) offset from the low type's candidate to the high one's / scale)."""
    joint_a = np.asarray(joint_a, dtype=np.intp)
    joint_b = np.asarray(joint_b, dtype=np.intp)
    swap = joint_a > joint_b
    lo = np.where(swap, joint_b, joint_a)
    hi = np.where(swap, joint_a, joint_b)
    sign = np.where(swap, -1.0, 1.0)
    d = (np.asarray(xy_b, dtype=np.float64) - np.asarray(xy_a, dtype=np.float64)) * (
        sign / np.asarray(scale, dtype=np.float64)
    )[:, None]
    return lo, hi, d


def quadratic_features(lo: np.ndarray, hi: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(P, 9) ``(dx, dy, r, dx/r, dy/r, dx^2, dy^2, dx dy, r^2)``; same type ``(r, r^2, |dx|, |dy|, 0...)``."""
    dx, dy = d[:, 0], d[:, 1]
    r = np.hypot(dx, dy)
    safe = np.maximum(r, 1e-9)
    feats = np.stack([dx, dy, r, dx / safe, dy / safe, dx * dx, dy * dy, dx * dy, r * r], axis=1)
    same = lo == hi
    feats[same] = 0.0
    feats[same, :4] = np.stack([r, r * r, np.abs(dx), np.abs(dy)], axis=1)[same]
    return feats


def tree_features(lo: np.ndarray, hi: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(P, 5) ``(lo, hi, dx, dy, r)``, with ``|dx|, |dy|`` for same-type pairs."""
    same = lo == hi
    dx = np.where(same, np.abs(d[:, 0]), d[:, 0])
    dy = np.where(same, np.abs(d[:, 1]), d[:, 1])
    return np.column_stack([lo, hi, dx, dy, np.hypot(dx, dy)])


def temporal_features(
    corr: np.ndarray, gap: np.ndarray, xy_a: np.ndarray, xy_b: np.ndarray, score_a: np.ndarray,
    score_b: np.ndarray, scale: np.ndarray,
) -> np.ndarray:
    m = np.asarray(corr, dtype=np.float64)
    r = np.hypot(*((np.asarray(xy_b) - np.asarray(xy_a)) / np.asarray(scale)[:, None]).T)
    gap = np.asarray(gap)
    return np.stack(
        [m, m * m, r, r * r, np.minimum(score_a, score_b), score_a * score_b, m * r,
         (gap == 1).astype(float), (gap == 2).astype(float), (gap == 3).astype(float)],
        axis=1,
    )


def candidate_scales(evidence) -> np.ndarray:
    """Person-height proxy per candidate (px), from the simulated person boxes only.

    The height of the highest-scoring box containing the candidate; else the median box height of
    its frame; else of the sequence; else a third of the image height.
    """
    c = evidence.cand_xy.shape[0]
    fallback = evidence.image_size[1] / 3.0
    if evidence.box_xyxy.shape[0] == 0:
        return np.full(c, fallback)
    heights = evidence.box_xyxy[:, 3] - evidence.box_xyxy[:, 1]
    seq_median = float(np.median(heights))
    num_frames = int(evidence.image_ids.shape[0])
    frame_median = np.full(num_frames, seq_median)
    order = np.argsort(evidence.box_frame, kind="stable")
    bf = evidence.box_frame[order]
    starts = np.searchsorted(bf, np.arange(num_frames + 1))
    scale = np.empty(c)
    cand_starts = np.searchsorted(evidence.cand_frame, np.arange(num_frames + 1))
    for f in range(num_frames):
        boxes = order[starts[f] : starts[f + 1]]
        lo, hi = cand_starts[f], cand_starts[f + 1]
        if hi == lo:
            continue
        if boxes.size == 0:
            scale[lo:hi] = seq_median
            continue
        frame_median[f] = np.median(heights[boxes])
        xy = evidence.cand_xy[lo:hi]
        b = evidence.box_xyxy[boxes]
        inside = (
            (xy[:, None, 0] >= b[None, :, 0]) & (xy[:, None, 0] <= b[None, :, 2])
            & (xy[:, None, 1] >= b[None, :, 1]) & (xy[:, None, 1] <= b[None, :, 3])
        )
        ranked = np.where(inside, evidence.box_score[boxes][None, :], -np.inf)
        best = np.argmax(ranked, axis=1)
        has = inside.any(axis=1)
        scale[lo:hi] = np.where(has, heights[boxes][best], frame_median[f])
    return np.maximum(scale, 1.0) if seq_median > 0 else np.full(c, fallback)
