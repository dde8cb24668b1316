"""Person-box tracking (thesis ch. 5 baseline): boxes linked over frames, then L-JPA per box.

Per frame, boxes with score >= ``min_score`` are kept after non-maximum suppression (IoU > 0.5).
Each active track predicts its box with constant velocity, ``b_hat = b_last + v (f - f_last)``;
tracks and boxes are matched by the Hungarian algorithm on ``1 - IoU(b_hat, b)`` and a match needs
IoU >= ``min_iou``. Unmatched boxes start tracks; a track unseen for more than ``max_gap`` frames
ends. The velocity is smoothed, ``v <- (v + (b - b_last) / gap) / 2``. Tracks with fewer than
``min_length`` boxes are dropped; gaps inside a track are filled by linear interpolation of the
box. No appearance is used (the evidence has none).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

MIN_SCORE = 0.5
MIN_IOU = 0.3
MAX_GAP = 3
MIN_LENGTH = 7
NMS_IOU = 0.5


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a), len(b)) intersection over union of x1, y1, x2, y2 boxes."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    ix = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    iy = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    inter = ix * iy
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def nms(boxes: np.ndarray, scores: np.ndarray, threshold: float = NMS_IOU) -> np.ndarray:
    """Indices kept by greedy non-maximum suppression, highest score first (ties: lower index)."""
    order = np.lexsort((np.arange(scores.size), -scores))
    iou = iou_matrix(boxes, boxes)
    suppressed = np.zeros(scores.size, dtype=bool)
    keep = []
    for i in order:
        if suppressed[i]:
            continue
        keep.append(i)
        suppressed |= iou[i] > threshold
    return np.sort(np.array(keep, dtype=np.intp))


def frame_boxes(evidence, *, min_score: float = MIN_SCORE) -> list[np.ndarray]:
    """Per frame, the evidence box indices kept after the score threshold and NMS."""
    num_frames = int(evidence.image_ids.shape[0])
    order = np.argsort(evidence.box_frame, kind="stable")
    starts = np.searchsorted(evidence.box_frame[order], np.arange(num_frames + 1))
    kept = []
    for f in range(num_frames):
        idx = order[starts[f] : starts[f + 1]]
        idx = idx[evidence.box_score[idx] >= min_score]
        if idx.size:
            idx = idx[nms(evidence.box_xyxy[idx], evidence.box_score[idx])]
        kept.append(idx)
    return kept


@dataclass(frozen=True, eq=False)
class BoxTracks:
    """Tracked boxes, one row per (track, frame); rows sorted by frame, then track."""

    frame: np.ndarray  # (R,) intp
    track: np.ndarray  # (R,) int64, 0.. in order of track start
    box_xyxy: np.ndarray  # (R, 4)
    score: np.ndarray  # (R,) box score (interpolated rows: the mean of the two ends)
    interpolated: np.ndarray  # (R,) bool


def track_boxes(
    evidence,
    *,
    min_score: float = MIN_SCORE,
    min_iou: float = MIN_IOU,
    max_gap: int = MAX_GAP,
    min_length: int = MIN_LENGTH,
) -> BoxTracks:
    """Link boxes over frames (see the module docstring); deterministic."""
    per_frame = frame_boxes(evidence, min_score=min_score)
    tracks: list[dict] = []  # each: frames, boxes (evidence ids), last box, velocity
    active: list[int] = []
    for f, idx in enumerate(per_frame):
        active = [t for t in active if f - tracks[t]["last_frame"] <= max_gap]
        boxes = evidence.box_xyxy[idx]
        matched_boxes = set()
        if active and idx.size:
            predicted = np.array(
                [tracks[t]["last_box"] + tracks[t]["velocity"] * (f - tracks[t]["last_frame"]) for t in active]
            )
            iou = iou_matrix(predicted, boxes)
            rows, cols = linear_sum_assignment(1.0 - iou)
            for r, c in zip(rows, cols):
                if iou[r, c] < min_iou:
                    continue
                t = tracks[active[r]]
                gap = f - t["last_frame"]
                t["velocity"] = 0.5 * (t["velocity"] + (boxes[c] - t["last_box"]) / gap)
                t["last_box"] = boxes[c]
                t["last_frame"] = f
                t["frames"].append(f)
                t["boxes"].append(int(idx[c]))
                matched_boxes.add(c)
        for c in range(idx.size):
            if c in matched_boxes:
                continue
            tracks.append({"frames": [f], "boxes": [int(idx[c])], "last_box": boxes[c], "last_frame": f,
                           "velocity": np.zeros(4)})
            active.append(len(tracks) - 1)

    rows_frame, rows_track, rows_box, rows_score, rows_interp = [], [], [], [], []
    next_id = 0
    for t in tracks:
        if len(t["frames"]) < min_length:
            continue
        frames = np.array(t["frames"])
        ids = np.array(t["boxes"])
        full = np.arange(frames[0], frames[-1] + 1)
        xyxy = np.stack([np.interp(full, frames, evidence.box_xyxy[ids, k]) for k in range(4)], axis=1)
        score = np.interp(full, frames, evidence.box_score[ids])
        rows_frame.append(full)
        rows_track.append(np.full(full.size, next_id))
        rows_box.append(xyxy)
        rows_score.append(score)
        rows_interp.append(~np.isin(full, frames))
        next_id += 1
    if not rows_frame:
        return BoxTracks(np.zeros(0, np.intp), np.zeros(0, np.int64), np.zeros((0, 4)), np.zeros(0),
                         np.zeros(0, bool))
    frame = np.concatenate(rows_frame).astype(np.intp)
    track = np.concatenate(rows_track).astype(np.int64)
    order = np.lexsort((track, frame))
    return BoxTracks(frame[order], track[order], np.concatenate(rows_box)[order],
                     np.concatenate(rows_score)[order], np.concatenate(rows_interp)[order])
