"""Hand-built metric inputs for the metric tests.

``tracking_input`` turns a per-frame description (track id -> (15, 2) joint positions, NaN where the
person lacks the joint) into a :class:`TrackingInput` with every gated pair (d <= 0.5), the way the
matching stage hands it to the metrics. ``random_tracking_input`` draws random scenes for the
comparisons with motmetrics and the slow reference implementations.
"""

from __future__ import annotations

from collections.abc import Mapping
from collections.abc import Sequence as Seq

import numpy as np

from evaluator.joints import NUM_JOINTS
from evaluator.metrics.inputs import DetectionInput, TrackingInput

GATE = 0.5
Frame = tuple[Mapping[int, np.ndarray], Mapping[int, np.ndarray]]  # (GT tracks, predicted tracks)


def pose(x: float, y: float = 0.0, joints: Seq[int] | None = None) -> np.ndarray:
    """(15, 2) pose with every joint (or only ``joints``) at (x, y); the others absent (NaN)."""
    points = np.full((NUM_JOINTS, 2), np.nan)
    chosen = range(NUM_JOINTS) if joints is None else joints
    for j in chosen:
        points[j] = (x, y)
    return points


def tracking_input(
    frames: Seq[Frame],
    head_size: float = 1.0,
    pred_scores: Mapping[int, float] | None = None,
    gt_occluded: Mapping[int, Seq[int]] | None = None,
) -> TrackingInput:
    """TrackingInput of one sequence; distances d = ||gt - pred|| / head_size, gated at 0.5."""
    gt_rows: list[tuple[int, int, int, float, float, bool]] = []
    pred_rows: list[tuple[int, int, int, float, float, float]] = []
    for f, (gts, preds) in enumerate(frames):
        for track, points in gts.items():
            occluded = set((gt_occluded or {}).get(track, ()))
            for j in range(NUM_JOINTS):
                if not np.isnan(points[j]).any():
                    gt_rows.append((j, f, track, points[j, 0], points[j, 1], j in occluded))
        for track, points in preds.items():
            for j in range(NUM_JOINTS):
                if not np.isnan(points[j]).any():
                    score = (pred_scores or {}).get(track, 1.0)
                    pred_rows.append((j, f, track, points[j, 0], points[j, 1], score))
    g = np.array(gt_rows, dtype=np.float64).reshape(-1, 6)
    p = np.array(pred_rows, dtype=np.float64).reshape(-1, 6)
    return _with_pairs(
        num_frames=len(frames),
        gt_joint=g[:, 0].astype(np.intp),
        gt_frame=g[:, 1].astype(np.intp),
        gt_id=g[:, 2].astype(np.int64),
        gt_xy=g[:, 3:5],
        gt_occluded=g[:, 5].astype(bool),
        pred_joint=p[:, 0].astype(np.intp),
        pred_frame=p[:, 1].astype(np.intp),
        pred_id=p[:, 2].astype(np.int64),
        pred_xy=p[:, 3:5],
        pred_score=p[:, 5],
        head_size=head_size,
    )


def _with_pairs(*, gt_xy, pred_xy, head_size, **arrays) -> TrackingInput:
    same = (arrays["gt_joint"][:, None] == arrays["pred_joint"][None, :]) & (
        arrays["gt_frame"][:, None] == arrays["pred_frame"][None, :]
    )
    dist = np.linalg.norm(gt_xy[:, None, :] - pred_xy[None, :, :], axis=2) / head_size
    pair_gt, pair_pred = np.nonzero(same & (dist <= GATE))
    return TrackingInput(
        pair_gt=pair_gt.astype(np.intp),
        pair_pred=pair_pred.astype(np.intp),
        pair_dist=dist[pair_gt, pair_pred].astype(np.float64),
        **arrays,
    )


def random_tracking_input(
    rng: np.random.Generator,
    num_frames: int = 8,
    num_gt_tracks: int = 4,
    num_pred_tracks: int = 5,
    presence: float = 0.8,
    spread: float = 1.5,
    joints: int = NUM_JOINTS,
) -> TrackingInput:
    """Random scene: tracks on a small field so that gated pairs conflict often.

    GT joints jitter around per-track positions; predictions are noisy copies of GT tracks under
    shuffled ids plus clutter, each entry present with probability ``presence``.
    """
    gt_ids = rng.choice(1000, size=num_gt_tracks, replace=False)
    pred_ids = rng.choice(1000, size=num_pred_tracks, replace=False)
    centres = rng.uniform(0, spread, size=(num_gt_tracks, 2))
    source = rng.integers(0, num_gt_tracks, size=num_pred_tracks)
    frames = []
    for _ in range(num_frames):
        gts, preds = {}, {}
        for t in range(num_gt_tracks):
            points = centres[t] + rng.normal(0, 0.05, size=(NUM_JOINTS, 2))
            points[rng.random(NUM_JOINTS) > presence] = np.nan
            points[joints:] = np.nan
            gts[int(gt_ids[t])] = points
        for t in range(num_pred_tracks):
            base = centres[source[t]] if rng.random() < 0.8 else rng.uniform(0, spread, size=2)
            points = base + rng.normal(0, 0.25, size=(NUM_JOINTS, 2))
            points[rng.random(NUM_JOINTS) > presence] = np.nan
            points[joints:] = np.nan
            preds[int(pred_ids[t])] = points
        frames.append((gts, preds))
    # Sometimes two predicted tracks swap identities for one frame (an ID switch and its return).
    if num_pred_tracks >= 2 and rng.random() < 0.5:
        f = int(rng.integers(0, num_frames))
        a, b = rng.choice(pred_ids, size=2, replace=False)
        gts, preds = frames[f]
        preds[int(a)], preds[int(b)] = preds[int(b)], preds[int(a)]
    return tracking_input(frames)


def relabel(inp: TrackingInput, gt_map: Mapping[int, int], pred_map: Mapping[int, int]) -> TrackingInput:
    """Same input with track ids renamed (a permutation must change no score)."""
    return TrackingInput(
        num_frames=inp.num_frames,
        gt_joint=inp.gt_joint,
        gt_frame=inp.gt_frame,
        gt_id=np.array([gt_map[int(i)] for i in inp.gt_id], dtype=np.int64),
        gt_occluded=inp.gt_occluded,
        pred_joint=inp.pred_joint,
        pred_frame=inp.pred_frame,
        pred_id=np.array([pred_map[int(i)] for i in inp.pred_id], dtype=np.int64),
        pred_score=inp.pred_score,
        pair_gt=inp.pair_gt,
        pair_pred=inp.pair_pred,
        pair_dist=inp.pair_dist,
    )


def detection_input(joint: Seq[int], score: Seq[float], is_tp: Seq[bool], num_gt: Seq[int]) -> DetectionInput:
    """DetectionInput from plain lists (num_gt has 15 entries)."""
    return DetectionInput(
        joint=np.asarray(joint, dtype=np.intp),
        score=np.asarray(score, dtype=np.float64),
        is_tp=np.asarray(is_tp, dtype=bool),
        num_gt=np.asarray(num_gt, dtype=np.int64),
    )


def perfect_copy(rng: np.random.Generator, num_frames: int = 5, num_tracks: int = 4, spread: float = 2.0) -> TrackingInput:
    """Random GT scene (tracks that drift, vanish and return) predicted exactly, under other ids."""
    centres = rng.uniform(0, spread, size=(num_tracks, 2))
    pred_ids = rng.permutation(num_tracks) + 50
    frames = []
    for _ in range(num_frames):
        gts, preds = {}, {}
        for t in range(num_tracks):
            centres[t] += rng.normal(0, 0.1, size=2)
            if rng.random() < 0.2:
                continue  # the track is absent in this frame
            points = centres[t] + rng.normal(0, 0.3, size=(NUM_JOINTS, 2))
            points[rng.random(NUM_JOINTS) < 0.2] = np.nan
            gts[t + 1] = points
            preds[int(pred_ids[t])] = points.copy()
        frames.append((gts, preds))
    return tracking_input(frames)
