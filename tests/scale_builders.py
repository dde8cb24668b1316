"""Many small PoseTrack sequences, fast: PoseTrack-val's shape (labeled frames among unlabeled
ones, several tracked people, noisy predictions with misses, false tracks and identity switches)
at a fraction of its frames, so that a 1,700-sequence set (10x val) is written in seconds."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evaluator.formats import write_sequence
from evaluator.joints import NUM_JOINTS
from evaluator.model import Sequence

TEMPLATE = np.array(
    [(-10, 120), (-10, 80), (-10, 40), (10, 40), (10, 80), (10, 120), (-40, 40), (-30, 15), (-20, -10),
     (20, -10), (30, 15), (40, 40), (0, -15), (0, -30), (0, -50)], dtype=float,
)


def _sequence(rng, name: str, vid: int, frames: int, labeled: np.ndarray, people: int, motion, *, pred: bool) -> Sequence:
    centres, velocity, scale = motion
    image_ids = 10_000_000_000 + vid * 10_000 + np.arange(frames)
    frame = np.repeat(np.arange(frames), people)
    track = np.tile(np.arange(people), frames)
    position = centres[track] + frame[:, None] * velocity[track]
    keypoints = position[:, None, :] + TEMPLATE[None] * scale[track][:, None, None]
    head = np.column_stack([position[:, 0] - 20 * scale[track], position[:, 1] - 65 * scale[track],
                            position[:, 0] + 20 * scale[track], position[:, 1] - 35 * scale[track]])
    if pred:
        keypoints = keypoints + rng.normal(0, 5, keypoints.shape) * scale[track][:, None, None]
        keep = rng.random(frame.size) < 0.9  # missed people
        track = np.where(rng.random(frame.size) < 0.05, track + 100, track)  # identity switches
        scores = rng.uniform(0.05, 1.0, (frame.size, NUM_JOINTS))
    else:
        keep = labeled[frame]
        scores = np.full((frame.size, NUM_JOINTS), np.nan)
    n = int(keep.sum())
    return Sequence(
        name=name, source="scale", image_ids=image_ids, frame_ids=image_ids,
        file_names=tuple(f"images/val/{name}/{f:06d}.jpg" for f in range(frames)),
        is_labeled=labeled, ignore_regions=tuple(() for _ in range(frames)),
        person_frame=frame[keep], track_ids=track[keep].astype(np.int64), keypoints=keypoints[keep],
        visibility=np.ones((n, NUM_JOINTS), np.int8), joint_scores=scores[keep], person_scores=np.full(n, np.nan),
        head_boxes=np.full((n, 4), np.nan) if pred else head[keep], boxes=np.full((n, 4), np.nan),
    )


def write_scaled_set(root: Path, sequences: int, *, frames: int = 6, labeled: int = 3, seed: int = 0) -> tuple[Path, Path]:
    """``root/gt`` and ``root/pred`` with ``sequences`` PoseTrack 2018 files each (seeded)."""
    rng = np.random.default_rng(seed)
    gt_dir, pred_dir = root / "gt", root / "pred"
    is_labeled = np.zeros(frames, bool)
    is_labeled[np.linspace(0, frames - 1, labeled).astype(int)] = True
    for vid in range(1, sequences + 1):
        people = int(rng.integers(2, 5))
        motion = (rng.uniform(100, 1100, (people, 2)), rng.normal(0, 3, (people, 2)), rng.uniform(0.6, 1.6, people))
        name = f"{vid:06d}_mpii_test"
        write_sequence(_sequence(rng, name, vid, frames, is_labeled, people, motion, pred=False), gt_dir / f"{name}.json")
        write_sequence(_sequence(rng, name, vid, frames, is_labeled, people, motion, pred=True), pred_dir / f"{name}.json")
    return gt_dir, pred_dir
