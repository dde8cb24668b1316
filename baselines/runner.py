"""Run a reference baseline on a split of the synthetic benchmark and write its predictions.

Every baseline reads only ``DIR/<split>/evidence`` (and the pairwise models trained on the train
split's evidence and GT); val/test GT is never read. Output: one PoseTrack 2018 file per sequence
with per-keypoint ``scores``, a person ``score`` and a ``track_id``.

* ``argmax``: per person box (score >= 0.5, NMS), the best candidate of each joint type; raw
  detector scores; every detection its own track id (no tracking).
* ``ljpa``: per person box, L-JPA (:mod:`baselines.ljpa`); every detection its own track id.
* ``bbox-ljpa``: boxes tracked over time (:mod:`baselines.bbox_tracking`), L-JPA per tracked box,
  the box track's id.
* ``stgraph``: spatio-temporal graph partitioning (:mod:`baselines.stgraph`).

Person score of the box-based methods: box score x mean joint confidence.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import orjson

from evaluator.joints import NUM_JOINTS

from .bbox_tracking import frame_boxes, track_boxes
from .evidence import evidence_path, read_evidence
from .ljpa import TAU, argmax_pose, associate_box, select_in_box
from .multicut import DEFAULT_SOLVER
from .pairwise import PairwiseModels, train_from_benchmark
from .predictions import prediction_sequence, write_prediction
from .stgraph import stgraph_sequence

BASELINE_NAMES = ("argmax", "ljpa", "bbox-ljpa", "stgraph")
SPLITS = ("train", "val", "test")


def split_sequences(benchmark_dir: Path, split: str) -> list[str]:
    """Sequence names of a split, from ``DIR/benchmark.json``."""
    path = Path(benchmark_dir) / "benchmark.json"
    try:
        meta = orjson.loads(path.read_bytes())
    except (OSError, orjson.JSONDecodeError) as exc:
        raise ValueError(f"{path}: found {exc}; expected the benchmark.json written by 'posetrack-baselines synth'") from exc
    splits = meta.get("splits") if isinstance(meta, dict) else None
    if not isinstance(splits, dict) or not isinstance(splits.get(split), list):
        raise ValueError(f"{path}: splits.{split}: found {type(splits).__name__ if splits is None else 'no such list'}; "
                         f"expected a list of sequence names")
    return sorted(str(n) for n in splits[split])


class _Rows:
    """Accumulates person rows of one sequence."""

    def __init__(self) -> None:
        self.frame, self.track, self.kps, self.scores, self.person = [], [], [], [], []

    def add(self, frame: int, track: int, keypoints, scores, person_score: float) -> None:
        if not np.isfinite(scores).any():
            return  # a person without joints is not a prediction
        self.frame.append(frame)
        self.track.append(track)
        self.kps.append(keypoints)
        self.scores.append(scores)
        self.person.append(person_score)

    def arrays(self):
        n = len(self.frame)
        return (np.array(self.frame, dtype=np.intp), np.array(self.track, dtype=np.int64),
                np.array(self.kps).reshape(n, NUM_JOINTS, 2), np.array(self.scores).reshape(n, NUM_JOINTS),
                np.array(self.person, dtype=np.float64))


def _frame_slices(evidence) -> np.ndarray:
    return np.searchsorted(evidence.cand_frame, np.arange(evidence.image_ids.shape[0] + 1))


def _per_box(evidence, models, use_ljpa: bool) -> _Rows:
    rows = _Rows()
    starts = _frame_slices(evidence)
    next_track = 0
    for f, boxes in enumerate(frame_boxes(evidence)):
        lo, hi = starts[f], starts[f + 1]
        xy, joint, score = evidence.cand_xy[lo:hi], evidence.cand_joint[lo:hi], evidence.cand_score[lo:hi]
        for b in boxes:
            box = evidence.box_xyxy[b]
            if use_ljpa:
                pose = associate_box(xy, joint, score, box, models).pose
            else:
                pose = argmax_pose(xy, joint, score, select_in_box(xy, joint, score, box, tau=TAU))
            rows.add(f, next_track, pose.keypoints, pose.scores, float(evidence.box_score[b]) * pose.score)
            next_track += 1
    return rows


def _bbox_ljpa(evidence, models) -> _Rows:
    rows = _Rows()
    starts = _frame_slices(evidence)
    tracks = track_boxes(evidence)
    for frame, track, box, box_score in zip(tracks.frame.tolist(), tracks.track.tolist(), tracks.box_xyxy,
                                            tracks.score.tolist()):
        lo, hi = starts[frame], starts[frame + 1]
        pose = associate_box(evidence.cand_xy[lo:hi], evidence.cand_joint[lo:hi], evidence.cand_score[lo:hi],
                             box, models).pose
        rows.add(frame, track, pose.keypoints, pose.scores, box_score * pose.score)
    return rows


def predict_sequence(name: str, evidence, models: PairwiseModels, split: str, *, solver: str = DEFAULT_SOLVER):
    """One baseline on one sequence's evidence -> prediction :class:`evaluator.model.Sequence`."""
    if name == "argmax":
        arrays = _per_box(evidence, models, use_ljpa=False).arrays()
    elif name == "ljpa":
        arrays = _per_box(evidence, models, use_ljpa=True).arrays()
    elif name == "bbox-ljpa":
        arrays = _bbox_ljpa(evidence, models).arrays()
    elif name == "stgraph":
        persons = stgraph_sequence(evidence, models, solver=solver)
        arrays = (persons.frame, persons.track, persons.keypoints, persons.scores, persons.person_score)
    else:
        raise ValueError(f"baseline: found {name!r}; expected one of {BASELINE_NAMES}")
    frame, track, kps, scores, person = arrays
    return prediction_sequence(evidence, split, frame, track, kps, scores, person)


def run_baseline(
    name: str,
    benchmark_dir: Path,
    split: str,
    out_dir: Path,
    *,
    progress: bool = False,
    models: PairwiseModels | None = None,
    solver: str = DEFAULT_SOLVER,
) -> Path:
    """Write ``out_dir/<sequence>.json`` for every sequence of the split; returns ``out_dir``.

    ``models`` defaults to training on the benchmark's train split (deterministic).
    """
    if name not in BASELINE_NAMES:
        raise ValueError(f"baseline: found {name!r}; expected one of {BASELINE_NAMES}")
    if split not in SPLITS:
        raise ValueError(f"split: found {split!r}; expected one of {SPLITS}")
    benchmark_dir, out_dir = Path(benchmark_dir), Path(out_dir)
    names = split_sequences(benchmark_dir, split)
    if models is None:
        models = train_from_benchmark(benchmark_dir, progress=progress)
    out_dir.mkdir(parents=True, exist_ok=True)
    iterator = names
    if progress:
        from tqdm import tqdm

        iterator = tqdm(names, desc=f"{name} on {split}", unit="seq")
    for seq_name in iterator:
        evidence = read_evidence(evidence_path(benchmark_dir, split, seq_name))
        write_prediction(predict_sequence(name, evidence, models, split, solver=solver), out_dir)
    return out_dir
