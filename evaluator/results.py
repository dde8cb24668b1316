"""From merged per-sequence statistics to the result document (values in percent, NaN as None).

    finalize(merge_stats(parts), per_sequence=..., bootstrap=1000, seed=0) -> dict

Every block is computed from the statistics alone, so a chunked or distributed evaluation gives
the single-process document.
"""

from __future__ import annotations

import numpy as np

from . import __version__
from .evaluate import DEFAULT_BOOTSTRAP, MOT_FIELDS, THRESHOLDS, SequenceStats, _detection_of, _mot_of
from .joints import JOINT_NAMES
from .metrics.average_precision import average_precision, merge_detections, nanmean_total
from .metrics.clear_mot import MotCounts, mot_metrics
from .metrics.hota import HotaStats, hota_result
from .metrics.idf1 import IdStats, idf1_result
from .metrics.oks_stats import oks_summary
from .metrics.pckh import pckh_values
from .metrics.trajectories import FIELDS as TRAJECTORY_FIELDS
from .protocols import get_protocol

Records = list[dict[str, np.ndarray]]


def _num(v) -> float | None:
    v = float(v)
    return None if np.isnan(v) else v


def _json_values(values: np.ndarray, total: float | None = None) -> dict[str, float | None]:
    out = {name: _num(v) for name, v in zip(JOINT_NAMES, values)}
    out["total"] = _num(nanmean_total(np.asarray(values, dtype=np.float64)) if total is None else total)
    return out


def _nan_to_none(table: dict) -> dict:
    return {k: (_nan_to_none(v) if isinstance(v, dict) else (None if isinstance(v, float) and np.isnan(v) else v)) for k, v in table.items()}


def _pose_estimation(records: Records, prefix: str, pckh_key: str, ties: str) -> dict:
    ap = average_precision(merge_detections([_detection_of(r, prefix) for r in records]), ties=ties)
    out = {
        "ap": _json_values(ap.ap),
        "precision": _json_values(ap.precision),
        "recall": _json_values(ap.recall),
        "num_gt": {n: int(v) for n, v in zip(JOINT_NAMES, ap.num_gt)},
    }
    if records and pckh_key in records[0]:
        pckh = np.sum([r[pckh_key] for r in records], axis=0)
        pckh_total = 100.0 * pckh[0].sum() / pckh[1].sum() if pckh[1].sum() else float("nan")
        out["pckh"] = _json_values(pckh_values(pckh), pckh_total)
    return out


def _counts_table(counts: MotCounts, fields=("objects", "matches", "misses", "false_positives", "switches")) -> dict:
    table = {name: {f: int(round(getattr(counts, f)[0, j])) for f in fields} for j, name in enumerate(JOINT_NAMES)}
    table["total"] = {f: int(round(getattr(counts, f)[0].sum())) for f in fields}
    return table


def _mota_sweep(records: Records) -> dict:
    per_thr = MotCounts(*(np.sum([r[f"thr.{f}"] for r in records], axis=0) for f in MOT_FIELDS))  # (T, 15)
    motas = []
    rows = []
    for t in range(THRESHOLDS.size):
        row = MotCounts(*(getattr(per_thr, f)[t : t + 1] for f in MOT_FIELDS))
        motas.append(nanmean_total(mot_metrics(row)["mota"]))
        rows.append({f: int(round(getattr(row, f)[0].sum())) for f in MOT_FIELDS if f != "distance_sum"})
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


def _trajectories(records: Records) -> dict:
    counts = np.sum([r["traj"] for r in records], axis=0)  # (5, 15)
    table = {name: {f: int(counts[i, j]) for i, f in enumerate(TRAJECTORY_FIELDS)} for j, name in enumerate(JOINT_NAMES)}
    table["total"] = {f: int(counts[i].sum()) for i, f in enumerate(TRAJECTORY_FIELDS)}
    return table


def _pose_tracking(records: Records, prefix: str, full: bool) -> dict:
    counts = _mot_of(records, prefix).total()
    out = {key: _json_values(values) for key, values in mot_metrics(counts).items()}
    out["counts"] = _counts_table(counts)
    if full and records and "hota" in records[0]:
        out["trajectories"] = _trajectories(records)
        out["mota_vs_threshold"] = _mota_sweep(records)
        hota = HotaStats.from_array(np.sum([r["hota"] for r in records], axis=0))
        out["hota"] = _nan_to_none(hota_result(hota))
        idf1 = IdStats.from_array(np.sum([r["idf1"] for r in records], axis=0))
        out["idf1"] = _nan_to_none(idf1_result(idf1))
    return out


def _blocks(stats: SequenceStats, records: Records) -> dict:
    proto = get_protocol(stats.protocol)
    out: dict = {}
    all_occluded = bool(records) and all(bool(r["flags.occlusion"]) for r in records)
    if "pose-estimation" in stats.tasks:
        out["pose_estimation"] = _pose_estimation(records, "det", "pckh", proto.ap_ties)
        if all_occluded:
            out["pose_estimation_occlusion"] = _pose_estimation(records, "det_occ", "pckh_occ", proto.ap_ties)
        if records and "oks.score" in records[0]:
            out["oks_ap"] = oks_summary(records)
    if "pose-tracking" in stats.tasks:
        out["pose_tracking"] = _pose_tracking(records, "mot", full=True)
        if all_occluded:
            out["pose_tracking_occlusion"] = _pose_tracking(records, "mot_occ", full=False)
    return out


def sequence_headlines(stats: SequenceStats) -> dict[str, np.ndarray]:
    """Per-sequence Total mAP and Total MOTA (NaN where undefined), in sequence order."""
    proto = get_protocol(stats.protocol)
    out = {}
    if "pose-estimation" in stats.tasks:
        out["map"] = np.array([nanmean_total(average_precision(_detection_of(r, "det"), ties=proto.ap_ties).ap) for r in stats.records])
    if "pose-tracking" in stats.tasks:
        counts = _mot_of(stats.records, "mot")
        with np.errstate(invalid="ignore", divide="ignore"):
            objects = np.where(counts.objects > 0, counts.objects, np.nan)
            mota = 100 * (1 - (counts.misses + counts.false_positives + counts.switches) / objects)
        defined = ~np.isnan(mota)
        with np.errstate(invalid="ignore"):
            out["mota"] = np.where(defined.any(axis=1), np.nansum(np.where(defined, mota, 0), axis=1) / np.maximum(defined.sum(axis=1), 1), np.nan)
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
        corr = {"pearson": None, "spearman": None, "num_sequences": int(ok.sum())}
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
        kwargs["detections"] = [_detection_of(r, "det") for r in stats.records]
    if "pose-tracking" in stats.tasks:
        counts = _mot_of(stats.records, "mot")
        kwargs["mot_counts"] = (counts.objects, counts.misses, counts.false_positives, counts.switches)
        if "hota" in stats.records[0]:
            kwargs["hota"] = [HotaStats.from_array(r["hota"]) for r in stats.records]
            kwargs["idf1"] = [IdStats.from_array(r["idf1"]) for r in stats.records]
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
    first = stats.records[0] if stats.records else {}
    extended = "hota" in first or "oks.score" in first  # written by batch_stats(extended=True)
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
    if bootstrap and stats.records:
        result["ci95"] = _confidence_intervals(stats, bootstrap, seed)
    if extended:
        result["analysis"] = _analysis(stats)
    if per_sequence:
        result["per_sequence"] = {name: _blocks(stats, [rec]) for name, rec in zip(stats.names, stats.records)}
    return result
