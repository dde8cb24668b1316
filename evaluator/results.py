"""From merged per-sequence statistics to the result document (values in percent, NaN as None).

    finalize(merge_stats(parts), per_sequence=..., bootstrap=1000, seed=0) -> dict

Every block is computed from the statistics alone, so a chunked or distributed evaluation gives
the single-process document.
"""

from __future__ import annotations

from collections.abc import Sequence as Seq
from typing import TypeVar

import numpy as np

from . import __version__
from .joints import JOINT_NAMES
from .metrics.average_precision import average_precision, joint_totals, nanmean_total
from .metrics.clear_mot import MotCounts, mot_metrics, mota
from .metrics.hota import hota_result
from .metrics.hota_pt21 import pt21_hota_result, pt21_sequence_row
from .metrics.idf1 import idf1_result
from .metrics.inputs import DetectionInput
from .metrics.oks_stats import oks_summary
from .metrics.pckh import PckhCounts, pckh_total, pckh_values
from .metrics.trajectories import FIELDS as TRAJECTORY_FIELDS
from .metrics.trajectories import TrajectoryCounts
from .protocols import get_protocol
from .stats import DEFAULT_BOOTSTRAP, THRESHOLDS, SequenceRecord, SequenceStats, merge_records, sequence_rows

T = TypeVar("T")


def _required(value: T | None, name: str) -> T:
    """A record field that the tasks and options evaluated guarantee (a bug otherwise)."""
    if value is None:
        raise ValueError(f"sequence statistics lack {name!r}, which this result needs")
    return value


def _num(v) -> float | None:
    v = float(v)
    return None if np.isnan(v) else v


def _json_values(values: np.ndarray, total: float | None = None) -> dict[str, float | None]:
    out = {name: _num(v) for name, v in zip(JOINT_NAMES, values)}
    out["total"] = _num(nanmean_total(np.asarray(values, dtype=np.float64)) if total is None else total)
    return out


def _nan_to_none(table: dict) -> dict:
    return {k: (_nan_to_none(v) if isinstance(v, dict) else (None if isinstance(v, float) and np.isnan(v) else v)) for k, v in table.items()}


def _pose_estimation(detections: DetectionInput, pckh: PckhCounts | None, ties: str) -> dict:
    ap = average_precision(detections, ties=ties)
    out = {
        "ap": _json_values(ap.ap),
        "precision": _json_values(ap.precision),
        "recall": _json_values(ap.recall),
        "num_gt": {n: int(v) for n, v in zip(JOINT_NAMES, ap.num_gt)},
    }
    if pckh is not None:
        out["pckh"] = _json_values(pckh_values(pckh), pckh_total(pckh))
    return out


def _counts_table(counts: MotCounts, fields=("objects", "matches", "misses", "false_positives", "switches")) -> dict:
    table = {name: {f: int(round(getattr(counts, f)[0, j])) for f in fields} for j, name in enumerate(JOINT_NAMES)}
    table["total"] = {f: int(round(getattr(counts, f)[0].sum())) for f in fields}
    return table


def _mota_sweep(per_thr: MotCounts) -> dict:
    """``per_thr``: counts (T, 15) summed over sequences, one row per person-score threshold."""
    motas = []
    rows = []
    for t in range(THRESHOLDS.size):
        row = MotCounts(*(getattr(per_thr, f)[t : t + 1] for f in MotCounts.FIELDS))
        motas.append(nanmean_total(mot_metrics(row)["mota"]))
        rows.append({f: int(round(getattr(row, f)[0].sum())) for f in MotCounts.FIELDS if f != "distance_sum"})
    motas_arr = np.array(motas)
    defined = ~np.isnan(motas_arr)
    best = int(np.nanargmax(motas_arr)) if defined.any() else 0
    return {
        "thresholds": [float(t) for t in THRESHOLDS],
        "mota": [_num(v) for v in motas_arr],
        "best_threshold": float(THRESHOLDS[best]) if defined.any() else None,
        "best_mota": _num(motas_arr[best]) if defined.any() else None,
        "mean_mota": _num(motas_arr[defined].mean()) if defined.any() else None,
        "counts": rows,
    }


def _trajectories(trajectories: TrajectoryCounts) -> dict:
    counts = trajectories.counts  # (5, 15)
    table = {name: {f: int(counts[i, j]) for i, f in enumerate(TRAJECTORY_FIELDS)} for j, name in enumerate(JOINT_NAMES)}
    table["total"] = {f: int(counts[i].sum()) for i, f in enumerate(TRAJECTORY_FIELDS)}
    return table


def _pose_tracking(merged: SequenceRecord, counts: MotCounts, full: bool) -> dict:
    counts = counts.total()
    out = {key: _json_values(values) for key, values in mot_metrics(counts).items()}
    out["counts"] = _counts_table(counts)
    if full and merged.hota is not None:
        out["trajectories"] = _trajectories(_required(merged.trajectories, "trajectories"))
        out["mota_vs_threshold"] = _mota_sweep(_required(merged.mota_sweep, "mota_sweep"))
        out["hota"] = _nan_to_none(hota_result(merged.hota))
        out["idf1"] = _nan_to_none(idf1_result(_required(merged.idf1, "idf1")))
    return out


def _blocks(stats: SequenceStats, records: Seq[SequenceRecord]) -> dict:
    """The metric blocks of the records' sequences together."""
    proto = get_protocol(stats.protocol)
    merged = merge_records(records)
    out: dict = {}
    if "pose-estimation" in stats.tasks:
        detections = merged.detections if merged.detections is not None else DetectionInput.merge([])
        out["pose_estimation"] = _pose_estimation(detections, merged.pckh, proto.ap_ties)
        if merged.occlusion:
            out["pose_estimation_occlusion"] = _pose_estimation(
                _required(merged.detections_occlusion, "detections_occlusion"), merged.pckh_occlusion, proto.ap_ties)
        if merged.oks is not None:
            out["oks_ap"] = oks_summary(merged.oks)
    if "pose-tracking" in stats.tasks:
        zero = np.zeros((0, len(JOINT_NAMES)))
        counts = merged.mot if merged.mot is not None else MotCounts(*(zero for _ in MotCounts.FIELDS))
        out["pose_tracking"] = _pose_tracking(merged, counts, full=True)
        if merged.occlusion:
            out["pose_tracking_occlusion"] = _pose_tracking(merged, _required(merged.mot_occlusion, "mot_occlusion"), full=False)
        if merged.posetrack21_hota is not None:
            out["posetrack21_hota"] = pt21_hota_result(merged.posetrack21_hota)
    return out


def sequence_headlines(stats: SequenceStats) -> dict[str, np.ndarray]:
    """Per-sequence Total mAP and Total MOTA (NaN where undefined), in sequence order."""
    proto = get_protocol(stats.protocol)
    out = {}
    if "pose-estimation" in stats.tasks:
        out["map"] = np.array([
            nanmean_total(average_precision(_required(r.detections, "detections"), ties=proto.ap_ties).ap)
            for r in stats.records
        ])
    if "pose-tracking" in stats.tasks:
        counts = sequence_rows(stats.records, "mot")
        out["mota"] = joint_totals(mota(counts.objects, counts.misses, counts.false_positives, counts.switches))
    return out


def _analysis(stats: SequenceStats) -> dict:
    """Difficulty ranking (hardest first, by Total MOTA, else mAP) and mAP–MOTA correlation."""
    heads = sequence_headlines(stats)
    key = "mota" if "mota" in heads else "map"
    values = heads[key]
    order = np.argsort(np.where(np.isnan(values), np.inf, values), kind="stable")
    ranking = [
        {"sequence": stats.names[i], **{k: _num(v[i]) for k, v in heads.items()}} for i in order
    ]
    out: dict = {"ranked_by": key, "difficulty_ranking": ranking}
    if "map" in heads and "mota" in heads:
        ok = ~np.isnan(heads["map"]) & ~np.isnan(heads["mota"])
        corr: dict[str, float | int | None] = {"pearson": None, "spearman": None, "num_sequences": int(ok.sum())}
        if ok.sum() >= 3 and np.std(heads["map"][ok]) > 0 and np.std(heads["mota"][ok]) > 0:
            from scipy.stats import pearsonr, spearmanr

            corr["pearson"] = _num(pearsonr(heads["map"][ok], heads["mota"][ok])[0])
            corr["spearman"] = _num(spearmanr(heads["map"][ok], heads["mota"][ok])[0])
        out["map_mota_correlation"] = corr
    return out


def bootstrap_inputs(stats: SequenceStats) -> dict:
    """The per-sequence statistics every ``ci95`` interval resamples, and the protocol's AP rule."""
    kwargs: dict = {"ap_ties": get_protocol(stats.protocol).ap_ties}
    if "pose-estimation" in stats.tasks:
        kwargs["detections"] = [r.detections for r in stats.records]
    if "pose-tracking" in stats.tasks:
        counts = sequence_rows(stats.records, "mot")
        kwargs["mot_counts"] = (counts.objects, counts.misses, counts.false_positives, counts.switches)
        if stats.records[0].hota is not None:
            kwargs["hota"] = [r.hota for r in stats.records]
            kwargs["idf1"] = [r.idf1 for r in stats.records]
    return kwargs


def _confidence_intervals(stats: SequenceStats, resamples: int, seed: int) -> dict:
    from .metrics.bootstrap import headline_cis

    intervals = headline_cis(n=resamples, seed=seed, **bootstrap_inputs(stats))
    return {
        "level": 0.95, "resamples": resamples, "seed": seed, "over": "sequences",
        **{k: [_num(v) for v in pair] for k, pair in intervals.items()},
    }


def finalize(stats: SequenceStats, *, per_sequence: bool = False, bootstrap: int | None = None, seed: int = 0) -> dict:
    """The result document of merged statistics.

    ``bootstrap=None``: ``DEFAULT_BOOTSTRAP`` resamples when the statistics hold the extended
    metrics (the default evaluation), none for a ``--basic`` evaluation.
    """
    extended = stats.extended
    if bootstrap is None:
        bootstrap = DEFAULT_BOOTSTRAP if extended else 0
    result = {
        "protocol": stats.protocol,
        "evaluator_version": __version__,
        "tasks": list(stats.tasks),
        "threshold": stats.threshold,
        "num_sequences": len(stats.names),
    }
    result.update(_blocks(stats, stats.records))
    if "posetrack21_hota" in result:  # the kit's per-sequence table
        result["posetrack21_hota_sequences"] = {
            name: pt21_sequence_row(rec.posetrack21_hota) for name, rec in zip(stats.names, stats.records)
            if rec.posetrack21_hota is not None
        }
    if bootstrap and stats.records:
        result["ci95"] = _confidence_intervals(stats, bootstrap, seed)
    if extended:
        result["analysis"] = _analysis(stats)
    if per_sequence:
        result["per_sequence"] = {name: _blocks(stats, [rec]) for name, rec in zip(stats.names, stats.records)}
    return result
