"""Baseline outputs as :class:`evaluator.model.Sequence` predictions, written as PoseTrack 2018 files."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evaluator.formats import write_sequence
from evaluator.joints import NUM_JOINTS
from evaluator.model import ABSENT, VISIBLE, Sequence


def prediction_sequence(
    evidence,
    split: str,
    person_frame: np.ndarray,
    track_ids: np.ndarray,
    keypoints: np.ndarray,
    joint_scores: np.ndarray,
    person_scores: np.ndarray,
) -> Sequence:
    """A prediction Sequence over every frame of the evidence (persons sorted by frame, stable).

    Image ids come from the evidence (identical to the GT's), so the evaluator aligns frames by id;
    file names follow PoseTrack's ``images/<split>/<sequence>/<frame:06d>.jpg``.
    """
    n = int(np.asarray(track_ids).shape[0])
    person_frame = np.asarray(person_frame, dtype=np.intp).reshape(n)
    keypoints = np.asarray(keypoints, dtype=np.float64).reshape(n, NUM_JOINTS, 2)
    joint_scores = np.asarray(joint_scores, dtype=np.float64).reshape(n, NUM_JOINTS)
    order = np.argsort(person_frame, kind="stable")
    keypoints = keypoints[order]
    present = np.isfinite(keypoints).all(axis=2)
    keypoints = np.where(present[:, :, None], keypoints, np.nan)
    num_frames = int(evidence.image_ids.shape[0])
    image_ids = np.asarray(evidence.image_ids, dtype=np.int64)
    return Sequence(
        name=evidence.sequence,
        source=f"baseline prediction for {evidence.sequence}",
        image_ids=image_ids,
        frame_ids=image_ids.copy(),
        file_names=tuple(f"images/{split}/{evidence.sequence}/{f:06d}.jpg" for f in range(num_frames)),
        is_labeled=np.ones(num_frames, dtype=bool),
        ignore_regions=tuple(() for _ in range(num_frames)),
        person_frame=person_frame[order],
        track_ids=np.asarray(track_ids, dtype=np.int64)[order],
        keypoints=keypoints,
        visibility=np.where(present, VISIBLE, ABSENT).astype(np.int8),
        joint_scores=np.where(present, joint_scores[order], np.nan),
        person_scores=np.asarray(person_scores, dtype=np.float64)[order],
        head_boxes=np.full((n, 4), np.nan),
        boxes=np.full((n, 4), np.nan),
        vid_id=evidence.sequence.split("_")[0],
    )


def write_prediction(seq: Sequence, out_dir: Path) -> Path:
    """``out_dir/<name>.json`` (a sequence without persons gets an empty annotation list)."""
    path = Path(out_dir) / f"{seq.name}.json"
    write_sequence(seq, path, format="posetrack18")
    return path
