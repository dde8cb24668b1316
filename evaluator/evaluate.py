"""Evaluation pipeline: per-sequence mergeable statistics -> merged -> final result dict.

    stats = [sequence_stats(gt[n], pred.get(n), protocol=..., tasks=...) for n in gt]
    result = finalize(merge_stats(stats))          # == evaluate(gt, pred, ...)

A :class:`SequenceStats` holds, per sequence, plain arrays (scored joint detections, GT counts,
CLEAR MOT counts, ...). They serialise to bytes, so a server can map sequences over workers and
reduce the merged statistics; the reduction gives the same numbers as one process.
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable, Iterable, Iterator
from collections.abc import Sequence as Seq
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import __version__
from .joints import NUM_JOINTS
from .matching import (
    THRESHOLD,
    assign_persons,
    detection_input,
    frame_pairs,
    restrict,
    tracking_input,
)
from .metrics.clear_mot import MotCounts, clear_mot, clear_mot_sweep
from .metrics.hota import hota_stats
from .metrics.idf1 import idf1_stats
from .metrics.inputs import DetectionInput
from .metrics.oks_stats import oks_sequence_stats
from .metrics.pckh import pckh_counts
from .metrics.trajectories import trajectory_counts
from .model import Collection, Sequence
from .prepare import prepare
from .protocols import Protocol, get_protocol

TASKS = ("pose-estimation", "pose-tracking")
MOT_FIELDS = MotCounts.FIELDS


def normalise_tasks(tasks: Iterable[str] | str | None) -> tuple[str, ...]:
    if tasks is None:
        return TASKS
    if isinstance(tasks, str):
        tasks = [t.strip() for t in tasks.split(",") if t.strip()]
    tasks = tuple(dict.fromkeys(tasks))
    unknown = [t for t in tasks if t not in TASKS]
    if unknown or not tasks:
        raise ValueError(f"unknown task(s) {unknown or tasks!r}; expected a subset of {list(TASKS)}")
    return tasks


@dataclass(eq=False)
class SequenceStats:
    """Mergeable statistics of one or more sequences (kept sorted by name)."""

    protocol: str
    tasks: tuple[str, ...]
    names: list[str] = field(default_factory=list)
    records: list[dict[str, np.ndarray]] = field(default_factory=list)
    threshold: float = THRESHOLD

    def to_bytes(self) -> bytes:
        arrays: dict[str, Any] = {f"{i}/{key}": value for i, rec in enumerate(self.records) for key, value in rec.items()}
        meta = {
            "protocol": self.protocol, "tasks": list(self.tasks), "names": self.names, "version": __version__,
            "threshold": self.threshold,
        }
        arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        return buffer.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> SequenceStats:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            meta = json.loads(npz["__meta__"].tobytes().decode())
            records: list[dict[str, np.ndarray]] = [{} for _ in meta["names"]]
            for key in npz.files:
                if key == "__meta__":
                    continue
                i, name = key.split("/", 1)
                records[int(i)][name] = npz[key]
        return cls(meta["protocol"], tuple(meta["tasks"]), list(meta["names"]), records, float(meta["threshold"]))


def _detection_arrays(prefix: str, det: DetectionInput) -> dict[str, np.ndarray]:
    return {
        f"{prefix}.joint": det.joint.astype(np.int8),
        f"{prefix}.score": det.score,
        f"{prefix}.is_tp": det.is_tp,
        f"{prefix}.num_gt": det.num_gt,
    }


def _detection_of(rec: dict[str, np.ndarray], prefix: str) -> DetectionInput:
    return DetectionInput(
        joint=rec[f"{prefix}.joint"].astype(np.intp),
        score=rec[f"{prefix}.score"],
        is_tp=rec[f"{prefix}.is_tp"],
        num_gt=rec[f"{prefix}.num_gt"],
    )


def _mot_arrays(prefix: str, counts: MotCounts, row: int) -> dict[str, np.ndarray]:
    return {f"{prefix}.{f}": getattr(counts, f)[row] for f in MOT_FIELDS}


def _mot_of(records: list[dict[str, np.ndarray]], prefix: str) -> MotCounts:
    return MotCounts(*(np.array([rec[f"{prefix}.{f}"] for rec in records]).reshape(-1, NUM_JOINTS) for f in MOT_FIELDS))


THRESHOLDS = np.round(np.arange(0.0, 0.96, 0.05), 2)  # person-score thresholds of the MOTA sweep
DEFAULT_BOOTSTRAP = 1000  # resamples of the ci95 intervals, for the CLI, the server and the API alike
STANDARD_GATE = 0.5  # HOTA and IDF1 are defined with the 0.5 gate


def batch_stats(
    pairs: Seq[tuple[Sequence, Sequence | None]],
    *,
    protocol: str | Protocol = "posetrack",
    tasks: Iterable[str] | str | None = None,
    threshold: float = THRESHOLD,
    extended: bool = True,
) -> SequenceStats:
    """Statistics of several (GT, prediction) sequence pairs; tracking runs them in lockstep.

    ``threshold`` is the PCKh threshold in head sizes (AP matching, CLEAR MOT gate, PCKh).
    ``extended=False`` keeps only the official metrics (mAP, CLEAR MOT and their occlusion-aware
    variants); otherwise also OKS-AP, PCKh, trajectories, the MOTA sweep, HOTA and IDF1.
    """
    proto = get_protocol(protocol)
    tasks = normalise_tasks(tasks)
    if not threshold > 0:
        raise ValueError(f"threshold must be positive, not {threshold!r}")
    records: list[dict[str, np.ndarray]] = []
    tracking_inputs = []
    for gt, pred in pairs:
        ep = prepare(gt, pred, proto)
        fp = frame_pairs(ep)
        occlusion = gt.has_occlusion_flags
        rec: dict[str, np.ndarray] = {"flags.occlusion": np.array(occlusion)}
        if "pose-estimation" in tasks:
            matched = assign_persons(ep, fp, threshold)
            rec.update(_detection_arrays("det", detection_input(ep, fp, matched, threshold=threshold)))
            if extended:
                rec["pckh"] = pckh_counts(ep, fp, matched, threshold)
                rec.update(oks_sequence_stats(gt, pred))
            if occlusion:
                det_occ = detection_input(ep, fp, matched, occlusion_aware=True, threshold=threshold)
                rec.update(_detection_arrays("det_occ", det_occ))
                if extended:
                    rec["pckh_occ"] = pckh_counts(ep, fp, matched, threshold, occlusion_aware=True)
        if "pose-tracking" in tasks:
            tracking_inputs.append(
                tracking_input(ep, fp, dummy_entries=proto.dummy_entries, gate=max(threshold, STANDARD_GATE))
            )
        records.append(rec)
    if tracking_inputs:
        _tracking_records(records, tracking_inputs, threshold, extended)
    stats = SequenceStats(proto.name, tasks, [gt.name for gt, _ in pairs], records, float(threshold))
    return merge_stats([stats])


def _tracking_records(records, tracking_inputs, threshold: float, extended: bool) -> None:
    mot_inputs = [restrict(t, threshold) for t in tracking_inputs]
    counts, matched_entries = clear_mot(mot_inputs)
    for s, rec in enumerate(records):
        rec.update(_mot_arrays("mot", counts, s))
    if extended:
        _extended_tracking_records(records, tracking_inputs, mot_inputs, matched_entries)
    occluded = [s for s, rec in enumerate(records) if rec["flags.occlusion"]]
    if occluded:
        occ = _occlusion_counts(counts, mot_inputs, matched_entries)
        for s in occluded:
            records[s].update(_mot_arrays("mot_occ", occ, s))


def _extended_tracking_records(records, tracking_inputs, mot_inputs, matched_entries) -> None:
    # MOTA at every person-score threshold: one lockstep pass over all sequences and thresholds.
    sweep = clear_mot_sweep(mot_inputs, THRESHOLDS)
    for s, rec in enumerate(records):
        rec["traj"] = trajectory_counts(mot_inputs[s], matched_entries[s])
        for f in MOT_FIELDS:
            rec[f"thr.{f}"] = getattr(sweep, f)[s]
        standard = restrict(tracking_inputs[s], STANDARD_GATE)
        rec["hota"] = hota_stats(standard).to_array()
        rec["idf1"] = idf1_stats(standard).to_array()



def _occlusion_counts(counts: MotCounts, inputs, matched_entries) -> MotCounts:
    """Occlusion-aware CLEAR MOT: an occluded GT joint left unmatched is no miss (and no object)."""
    free = np.zeros(counts.objects.shape)
    for s, (inp, matched) in enumerate(zip(inputs, matched_entries)):
        unmatched_occ = inp.gt_occluded & ~matched
        free[s] = np.bincount(inp.gt_joint[unmatched_occ], minlength=NUM_JOINTS)
    return MotCounts(
        objects=counts.objects - free,
        matches=counts.matches,
        misses=counts.misses - free,
        false_positives=counts.false_positives,
        switches=counts.switches,
        distance_sum=counts.distance_sum,
    )


def sequence_stats(
    gt: Sequence, pred: Sequence | None, *, protocol: str | Protocol = "posetrack", tasks=None,
    threshold: float = THRESHOLD, extended: bool = True,
) -> SequenceStats:
    return batch_stats([(gt, pred)], protocol=protocol, tasks=tasks, threshold=threshold, extended=extended)


def merge_stats(parts: Iterable[SequenceStats]) -> SequenceStats:
    parts = list(parts)
    if not parts:
        raise ValueError("merge_stats needs at least one SequenceStats")
    protocol, tasks, threshold = parts[0].protocol, parts[0].tasks, parts[0].threshold
    for p in parts[1:]:
        if (p.protocol, p.tasks, p.threshold) != (protocol, tasks, threshold):
            raise ValueError("cannot merge statistics of different protocols, tasks or thresholds")
    items = sorted(((n, r) for p in parts for n, r in zip(p.names, p.records)), key=lambda item: item[0])
    names = [n for n, _ in items]
    if len(set(names)) != len(names):
        raise ValueError("a sequence appears in more than one part")
    return SequenceStats(protocol, tasks, names, [r for _, r in items], threshold)


def evaluate(
    gt: Collection,
    pred: Collection,
    *,
    protocol: str | Protocol = "posetrack",
    tasks: Iterable[str] | str | None = None,
    per_sequence: bool = False,
    progress: Callable[[Iterator], Iterator] | None = None,
    chunk_size: int = 32,
    threshold: float = THRESHOLD,
    bootstrap: int | None = None,
    seed: int = 0,
    extended: bool = True,
) -> dict:
    """Evaluate predictions against GT (both keyed by sequence name); see ``results.finalize``.

    ``bootstrap``: number of resamples for the ``ci95`` intervals (0: none; default
    ``DEFAULT_BOOTSTRAP`` when extended metrics are computed, else 0).
    """
    names = sorted(gt)
    chunks = [names[i : i + chunk_size] for i in range(0, len(names), chunk_size)]
    iterator: Iterable = chunks
    if progress is not None:
        iterator = progress(iter(chunks))
    parts = [
        batch_stats([(gt[n], pred.get(n)) for n in chunk], protocol=protocol, tasks=tasks, threshold=threshold,
                    extended=extended)
        for chunk in iterator
    ]
    if not parts:
        parts = [SequenceStats(get_protocol(protocol).name, normalise_tasks(tasks), threshold=float(threshold))]
    from .results import finalize

    return finalize(merge_stats(parts), per_sequence=per_sequence, bootstrap=bootstrap, seed=seed)


def finalize(stats: SequenceStats, *, per_sequence: bool = False, bootstrap: int | None = None, seed: int = 0) -> dict:
    """The result document of merged statistics (defined in ``evaluator.results``)."""
    from .results import finalize as _finalize

    return _finalize(stats, per_sequence=per_sequence, bootstrap=bootstrap, seed=seed)
