"""Evaluation pipeline: per-sequence mergeable statistics -> merged -> final result dict.

    stats = [sequence_stats(gt[n], pred.get(n), protocol=..., tasks=...) for n in gt]
    result = finalize(merge_stats(stats))          # == evaluate(gt, pred, ...)

The statistics are typed (``evaluator.stats``: a :class:`SequenceRecord` per sequence, one field
per metric); they serialise to bytes, so a server can map sequences over workers and reduce the
merged statistics; the reduction gives the same numbers as one process.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from collections.abc import Sequence as Seq

import numpy as np

from .joints import NUM_JOINTS
from .matching import (
    THRESHOLD,
    assign_persons,
    detection_input,
    frame_pairs,
    restrict,
    tracking_input,
)
from .metrics.clear_mot import MotCounts, clear_mot
from .metrics.clear_mot_sweep import clear_mot_sweep
from .metrics.hota import hota_stats
from .metrics.hota_pt21 import pt21_hota_stats
from .metrics.idf1 import idf1_stats
from .metrics.oks_stats import oks_sequence_stats
from .metrics.pckh import pckh_counts
from .metrics.trajectories import TrajectoryCounts, trajectory_counts
from .model import Collection, Sequence
from .prepare import prepare
from .prepare_pt21 import kit_frames
from .protocols import Protocol, get_protocol
from .results import finalize
from .stats import (  # noqa: F401  (re-exported: the pipeline's public names)
    DEFAULT_BOOTSTRAP,
    STANDARD_GATE,
    THRESHOLDS,
    SequenceRecord,
    SequenceStats,
    merge_stats,
)

TASKS = ("pose-estimation", "pose-tracking")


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
    A PoseTrack21 GT (``Sequence.format``) also gets the PoseTrack21 kit's HOTA when tracking.
    """
    proto = get_protocol(protocol)
    tasks = normalise_tasks(tasks)
    if not threshold > 0:
        raise ValueError(f"threshold must be positive, not {threshold!r}")
    records: list[dict] = []  # SequenceRecord fields of each sequence
    tracking_inputs = []
    for gt, pred in pairs:
        ep = prepare(gt, pred, proto)
        fp = frame_pairs(ep)
        occlusion = bool(gt.has_occlusion_flags)
        rec: dict = {"occlusion": occlusion}
        if "pose-estimation" in tasks:
            matched = assign_persons(ep, fp, threshold)
            rec["detections"] = detection_input(ep, fp, matched, threshold=threshold)
            if extended:
                rec["pckh"] = pckh_counts(ep, fp, matched, threshold)
                rec["oks"] = oks_sequence_stats(gt, pred)
            if occlusion:
                rec["detections_occlusion"] = detection_input(ep, fp, matched, occlusion_aware=True, threshold=threshold)
                if extended:
                    rec["pckh_occlusion"] = pckh_counts(ep, fp, matched, threshold, occlusion_aware=True)
        if "pose-tracking" in tasks and gt.format == "posetrack21":
            # PoseTrack21's own tracking numbers, by its kit's rules (any protocol, even --basic).
            rec["posetrack21_hota"] = pt21_hota_stats(kit_frames(gt, pred))
        if "pose-tracking" in tasks:
            tracking_inputs.append(
                tracking_input(ep, fp, dummy_entries=proto.dummy_entries, gate=max(threshold, STANDARD_GATE))
            )
        records.append(rec)
    if tracking_inputs:
        _tracking_records(records, tracking_inputs, threshold, extended)
    stats = SequenceStats(
        proto.name, tasks, tuple(gt.name for gt, _ in pairs), tuple(SequenceRecord(**rec) for rec in records), float(threshold)
    )
    return merge_stats([stats])


def _row(counts: MotCounts, s: int) -> MotCounts:
    return MotCounts(*(getattr(counts, f)[s : s + 1] for f in MotCounts.FIELDS))


def _tracking_records(records: list[dict], tracking_inputs, threshold: float, extended: bool) -> None:
    mot_inputs = [restrict(t, threshold) for t in tracking_inputs]
    counts, matched_entries = clear_mot(mot_inputs)
    for s, rec in enumerate(records):
        rec["mot"] = _row(counts, s)
    if extended:
        _extended_tracking_records(records, tracking_inputs, mot_inputs, matched_entries)
    occluded = [s for s, rec in enumerate(records) if rec["occlusion"]]
    if occluded:
        occ = _occlusion_counts(counts, mot_inputs, matched_entries)
        for s in occluded:
            records[s]["mot_occlusion"] = _row(occ, s)


def _extended_tracking_records(records: list[dict], tracking_inputs, mot_inputs, matched_entries) -> None:
    # MOTA at every person-score threshold: one lockstep pass over all sequences and thresholds.
    sweep = clear_mot_sweep(mot_inputs, THRESHOLDS)
    for s, rec in enumerate(records):
        rec["trajectories"] = TrajectoryCounts(trajectory_counts(mot_inputs[s], matched_entries[s]))
        rec["mota_sweep"] = MotCounts(*(getattr(sweep, f)[s] for f in MotCounts.FIELDS))
        standard = restrict(tracking_inputs[s], STANDARD_GATE)
        rec["hota"] = hota_stats(standard)
        rec["idf1"] = idf1_stats(standard)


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
    return finalize(merge_stats(parts), per_sequence=per_sequence, bootstrap=bootstrap, seed=seed)
