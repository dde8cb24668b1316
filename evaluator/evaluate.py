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
from dataclasses import dataclass, field
from typing import Callable, Iterable, Iterator, Sequence as Seq

import numpy as np

from . import __version__
from .joints import JOINT_NAMES, NUM_JOINTS
from .matching import assign_persons, detection_input, frame_pairs, tracking_input
from .metrics.average_precision import average_precision, merge_detections, nanmean_total
from .metrics.clear_mot import MotCounts, clear_mot, mot_metrics
from .metrics.inputs import DetectionInput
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

    def to_bytes(self) -> bytes:
        arrays = {f"{i}/{key}": value for i, rec in enumerate(self.records) for key, value in rec.items()}
        meta = {"protocol": self.protocol, "tasks": list(self.tasks), "names": self.names, "version": __version__}
        arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        return buffer.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> "SequenceStats":
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            meta = json.loads(npz["__meta__"].tobytes().decode())
            records: list[dict[str, np.ndarray]] = [{} for _ in meta["names"]]
            for key in npz.files:
                if key == "__meta__":
                    continue
                i, name = key.split("/", 1)
                records[int(i)][name] = npz[key]
        return cls(meta["protocol"], tuple(meta["tasks"]), list(meta["names"]), records)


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


def batch_stats(
    pairs: Seq[tuple[Sequence, Sequence | None]],
    *,
    protocol: str | Protocol = "posetrack",
    tasks: Iterable[str] | str | None = None,
) -> SequenceStats:
    """Statistics of several (GT, prediction) sequence pairs; tracking runs them in lockstep."""
    proto = get_protocol(protocol)
    tasks = normalise_tasks(tasks)
    records: list[dict[str, np.ndarray]] = []
    tracking_inputs = []
    occlusion_inputs = []
    for gt, pred in pairs:
        ep = prepare(gt, pred, proto)
        fp = frame_pairs(ep)
        rec: dict[str, np.ndarray] = {"flags.occlusion": np.array(gt.has_occlusion_flags)}
        if "pose-estimation" in tasks:
            matched = assign_persons(ep, fp)
            rec.update(_detection_arrays("det", detection_input(ep, fp, matched)))
            if gt.has_occlusion_flags:
                rec.update(_detection_arrays("det_occ", detection_input(ep, fp, matched, occlusion_aware=True)))
        if "pose-tracking" in tasks:
            tracking_inputs.append(tracking_input(ep, fp, dummy_entries=proto.dummy_entries))
        records.append(rec)
    if tracking_inputs:
        counts, matched_entries = clear_mot(tracking_inputs)
        for s, rec in enumerate(records):
            rec.update(_mot_arrays("mot", counts, s))
            if rec["flags.occlusion"]:
                occlusion_inputs.append(s)
        if occlusion_inputs:
            occ = _occlusion_counts(counts, tracking_inputs, matched_entries)
            for s in occlusion_inputs:
                records[s].update(_mot_arrays("mot_occ", occ, s))
    stats = SequenceStats(proto.name, tasks, [gt.name for gt, _ in pairs], records)
    return merge_stats([stats])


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
    gt: Sequence, pred: Sequence | None, *, protocol: str | Protocol = "posetrack", tasks=None
) -> SequenceStats:
    return batch_stats([(gt, pred)], protocol=protocol, tasks=tasks)


def merge_stats(parts: Iterable[SequenceStats]) -> SequenceStats:
    parts = list(parts)
    if not parts:
        raise ValueError("merge_stats needs at least one SequenceStats")
    protocol, tasks = parts[0].protocol, parts[0].tasks
    for p in parts[1:]:
        if p.protocol != protocol or p.tasks != tasks:
            raise ValueError("cannot merge statistics of different protocols or tasks")
    items = sorted((n, r) for p in parts for n, r in zip(p.names, p.records) if True)
    names = [n for n, _ in items]
    if len(set(names)) != len(names):
        raise ValueError("a sequence appears in more than one part")
    return SequenceStats(protocol, tasks, names, [r for _, r in items])


# ----------------------------------------------------------------------------- results


def _json_values(values: np.ndarray) -> dict[str, float | None]:
    out = {name: _num(v) for name, v in zip(JOINT_NAMES, values)}
    out["total"] = _num(nanmean_total(np.asarray(values, dtype=np.float64)))
    return out


def _num(v: float) -> float | None:
    v = float(v)
    return None if np.isnan(v) else v


def _pose_estimation(records: list[dict[str, np.ndarray]], prefix: str, ties: str) -> dict:
    ap = average_precision(merge_detections([_detection_of(r, prefix) for r in records]), ties=ties)
    return {
        "ap": _json_values(ap.ap),
        "precision": _json_values(ap.precision),
        "recall": _json_values(ap.recall),
        "num_gt": {n: int(v) for n, v in zip(JOINT_NAMES, ap.num_gt)},
    }


def _pose_tracking(records: list[dict[str, np.ndarray]], prefix: str) -> dict:
    counts = _mot_of(records, prefix).total()
    metrics = mot_metrics(counts)
    out = {key: _json_values(values) for key, values in metrics.items()}
    out["counts"] = {
        name: {f: int(round(getattr(counts, f)[0, j])) for f in MOT_FIELDS if f != "distance_sum"}
        for j, name in enumerate(JOINT_NAMES)
    }
    totals = {f: int(round(getattr(counts, f)[0].sum())) for f in MOT_FIELDS if f != "distance_sum"}
    out["counts"]["total"] = totals
    return out


def _results(stats: SequenceStats, records: list[dict[str, np.ndarray]]) -> dict:
    proto = get_protocol(stats.protocol)
    out: dict = {}
    if "pose-estimation" in stats.tasks:
        out["pose_estimation"] = _pose_estimation(records, "det", proto.ap_ties)
        occluded = [r for r in records if r["flags.occlusion"]]
        if occluded and len(occluded) == len(records):
            out["pose_estimation_occlusion"] = _pose_estimation(records, "det_occ", proto.ap_ties)
    if "pose-tracking" in stats.tasks:
        out["pose_tracking"] = _pose_tracking(records, "mot")
        if records and all(r["flags.occlusion"] for r in records):
            out["pose_tracking_occlusion"] = _pose_tracking(records, "mot_occ")
    return out


def finalize(stats: SequenceStats, *, per_sequence: bool = False) -> dict:
    """The result document (values in percent, NaN as None)."""
    result = {
        "protocol": stats.protocol,
        "evaluator_version": __version__,
        "tasks": list(stats.tasks),
        "num_sequences": len(stats.names),
    }
    result.update(_results(stats, stats.records))
    if per_sequence:
        result["per_sequence"] = {name: _results(stats, [rec]) for name, rec in zip(stats.names, stats.records)}
    return result


def evaluate(
    gt: Collection,
    pred: Collection,
    *,
    protocol: str | Protocol = "posetrack",
    tasks: Iterable[str] | str | None = None,
    per_sequence: bool = False,
    progress: Callable[[Iterator], Iterator] | None = None,
    chunk_size: int = 32,
) -> dict:
    """Evaluate predictions against GT (both keyed by sequence name); see ``finalize``."""
    names = sorted(gt)
    chunks = [names[i : i + chunk_size] for i in range(0, len(names), chunk_size)]
    iterator: Iterable = chunks
    if progress is not None:
        iterator = progress(iter(chunks))
    parts = [
        batch_stats([(gt[n], pred.get(n)) for n in chunk], protocol=protocol, tasks=tasks) for chunk in iterator
    ]
    if not parts:
        parts = [SequenceStats(get_protocol(protocol).name, normalise_tasks(tasks))]
    return finalize(merge_stats(parts), per_sequence=per_sequence)
