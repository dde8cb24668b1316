"""Total mAP of bootstrap resamples of sequences (see :mod:`.bootstrap` for the method).

AP needs the ranked detections of a resample, not only sums. Detections are ranked once (per
joint, descending score, ties grouped); with weights, the cumulative TP and FP counts at each rank
are weighted sums, so a resample's AP is AP = sum_k TP_k * max_{k' >= k} p_k' / N_gt over bins k
of the ranked list, p_k = cumTP_k / cumAll_k, with TP_k, FP_k = W @ (per-sequence bin counts).

* Exact bins (``resolution=None``): "units" -- the FP-only tie groups before a group with a TP,
  that group, and the TP-only groups after it. All TPs of a unit share one interpolated precision
  (precision only rises after the unit's first TP group), so units give exactly the tie-group AP
  with far fewer bins than detections (about 1 in 5 at val scale); still n x units work.
* Binned (default, ``resolution=128`` bins per joint): equal rank steps, each bin end moved
  forward to the next precision peak of the full-data curve (a TP group followed by an FP), tie
  groups never split; inside a bin the envelope is taken as the mean of the bin's and the previous
  bin's (trapezoid rule). Binned AP misses the envelope's fine structure and sits slightly low, by
  an amount that is nearly the same for every resample (standard deviation ~0.005 AP points at
  val scale) but larger for resamples than for the full data, so the first ``calibration`` (8)
  resamples are also computed exactly and every binned value is shifted by their mean
  exact-minus-binned difference. At val scale the calibrated bounds agree with the exact ones to
  ~0.005 AP points, below the Monte-Carlo error of 1,000 resamples (~0.01).
"""

from __future__ import annotations

from collections.abc import Sequence as Seq

import numpy as np

from ..joints import NUM_JOINTS
from .average_precision import joint_totals
from .inputs import DetectionInput
from .resampling import DEFAULT_LEVEL, DEFAULT_RESAMPLES, percentile_interval, resample_weights

DEFAULT_AP_RESOLUTION = 128
DEFAULT_CALIBRATION = 8  # exact resamples that calibrate the binned mAP
_CHUNK_ELEMENTS = 1_000_000  # resamples x bins per chunk: bounds memory to a few tens of MB


class _RankedDetections:
    """All sequences' detections ranked once: per joint by descending score, ties grouped."""

    def __init__(self, detections: Seq[DetectionInput], ties: str = "grouped"):
        if ties not in ("grouped", "argsort"):
            raise ValueError(f"ties must be 'grouped' or 'argsort', not {ties!r}")
        self.ties = ties
        self.num_sequences = len(detections)
        self.num_gt = (
            np.stack([d.num_gt for d in detections]).astype(np.float64) if detections else np.zeros((0, NUM_JOINTS))
        )
        self.num_detections = (
            np.stack([np.bincount(d.joint, minlength=NUM_JOINTS) for d in detections]).astype(np.float64)
            if detections else np.zeros((0, NUM_JOINTS))
        )
        sizes = [d.joint.size for d in detections]
        joint = np.concatenate([d.joint for d in detections]) if detections else np.zeros(0, np.intp)
        score = np.concatenate([d.score for d in detections]) if detections else np.zeros(0)
        is_tp = np.concatenate([d.is_tp for d in detections]) if detections else np.zeros(0, bool)
        seq = np.repeat(np.arange(self.num_sequences), sizes)
        order = self._rank_order(joint, score, ties)
        self.joint, self.score, self.is_tp, self.seq = joint[order], score[order], is_tp[order], seq[order]
        new_group = np.ones(self.joint.size, dtype=bool)
        if ties == "grouped":
            new_group[1:] = (self.joint[1:] != self.joint[:-1]) | (self.score[1:] != self.score[:-1])
        # "argsort": every detection is its own step, in the order poseval ranks the full data.
        self.group = np.cumsum(new_group) - 1  # tie-group index of each detection
        self.joint_bounds = np.searchsorted(self.joint, np.arange(NUM_JOINTS + 1))
        num_groups = int(self.group[-1]) + 1 if self.group.size else 0
        self.group_tp = np.bincount(self.group, weights=self.is_tp, minlength=num_groups) > 0
        self.group_fp = np.bincount(self.group, weights=~self.is_tp, minlength=num_groups) > 0
        self._bins: dict = {}

    @staticmethod
    def _rank_order(joint: np.ndarray, score: np.ndarray, ties: str) -> np.ndarray:
        """Detections by joint, then by descending score.

        "grouped": the order inside a tie group never matters (a group is one threshold step), so
        the score sort need not be stable; the joint key (small integers) is sorted stably.
        "argsort": poseval's order, which decides its ties: per joint, the detections in
        concatenation (sequence) order, ``argsort()[::-1]`` of their scores, exactly as
        ``average_precision(ties="argsort")`` ranks the merged detections.
        """
        if ties == "grouped":
            order = np.argsort(-score)
            return order[np.argsort(joint[order].astype(np.int16), kind="stable")]
        by_joint = np.argsort(joint, kind="stable")
        bounds = np.searchsorted(joint[by_joint], np.arange(NUM_JOINTS + 1))
        parts = [by_joint[lo:hi][np.array(score[by_joint[lo:hi]]).argsort()[::-1]] for lo, hi in zip(bounds[:-1], bounds[1:])]
        return np.concatenate(parts).astype(np.intp)

    def units(self) -> tuple[np.ndarray, int]:
        """Exact compression of the ranked list into units: local unit of each detection, width.

        A unit is: the FP-only tie groups before it, one group with a TP, and the TP-only groups
        that follow it. Precision only rises inside a unit after its first TP group, and FP-only
        groups only lower it, so every TP of a unit has the same interpolated precision, the
        envelope at the unit's end: AP computed over units equals AP over tie groups.
        """
        if "units" in self._bins:
            return self._bins["units"]
        if not self.group.size:
            return np.zeros(0, dtype=np.int64), 1
        has_tp, has_fp = self.group_tp, self.group_fp
        group_joint = np.zeros(has_tp.size, dtype=np.intp)
        group_joint[self.group] = self.joint
        first_in_joint = np.ones(has_tp.size, dtype=bool)
        first_in_joint[1:] = group_joint[1:] != group_joint[:-1]
        prev_fp_only = np.zeros(has_tp.size, dtype=bool)
        prev_fp_only[1:] = has_fp[:-1] & ~has_tp[:-1]
        starts = has_tp & (has_fp | first_in_joint | prev_fp_only)
        # Starts counted within the joint up to and including each group.
        running = np.cumsum(starts)
        joint_first_group = np.searchsorted(group_joint, np.arange(NUM_JOINTS))
        before_joint = np.where(joint_first_group > 0, running[np.maximum(joint_first_group - 1, 0)], 0)
        count: np.ndarray = running - before_joint[group_joint]
        # TP groups belong to the latest start; FP-only groups to the next one (or a trailing bin).
        unit = np.where(has_tp, count - 1, count)
        self._bins["units"] = (unit[self.group].astype(np.int64), int(unit.max()) + 1)
        return self._bins["units"]

    def rank_bins(self, resolution: int) -> np.ndarray:
        """Local bin of each detection: ``resolution`` equal rank steps per joint, each bin end moved
        forward to the next precision peak of the full-data curve (a tie group with a TP followed
        by one with an FP, or the joint's end); tie groups are never split."""
        k = self.joint.size
        local = np.zeros(k, dtype=np.int64)
        if not k:
            return local
        last_of_group = np.append(self.group[1:] != self.group[:-1], True)
        next_has_fp = np.append(self.group_fp[1:], True)
        joint_end = np.zeros(k, dtype=bool)
        joint_end[self.joint_bounds[1:][np.diff(self.joint_bounds) > 0] - 1] = True
        is_cut = (last_of_group & self.group_tp[self.group] & next_has_fp[self.group]) | joint_end
        for j in range(NUM_JOINTS):
            lo, hi = self.joint_bounds[j], self.joint_bounds[j + 1]
            if hi == lo:
                continue
            cuts = np.flatnonzero(is_cut[lo:hi])  # ranks that may end a bin; the last one always can
            targets = (np.arange(1, resolution + 1) * (hi - lo)) // resolution - 1
            ends = np.unique(cuts[np.minimum(np.searchsorted(cuts, targets), cuts.size - 1)])
            local[lo:hi] = np.searchsorted(ends, np.arange(hi - lo), side="left")
        return local

    def counts(self, resolution: int | None):
        """TP and FP counts per (sequence, joint * width + bin) and the width; cached.

        Exact units give sparse matrices; rank bins give dense float32 *cumulative* counts (summed
        over the joint's bins up to each bin), so one matrix product yields cumulative sums.
        """
        if resolution in self._bins:
            return self._bins[resolution]
        from scipy import sparse

        local, width = self.units() if resolution is None else (self.rank_bins(resolution), int(resolution))
        column = self.joint.astype(np.int64) * width + local
        shape = (self.num_sequences, NUM_JOINTS * width)
        out = []
        for mask in (self.is_tp, ~self.is_tp):
            if resolution is None:
                values = np.ones(int(mask.sum()))
                out.append(sparse.coo_matrix((values, (self.seq[mask], column[mask])), shape=shape).tocsr())
            else:
                flat = np.bincount(self.seq[mask] * shape[1] + column[mask], minlength=shape[0] * shape[1])
                cumulative = np.cumsum(flat.reshape(shape[0], NUM_JOINTS, width), axis=2)
                out.append(cumulative.reshape(shape).astype(np.float32))
        if resolution is not None:
            out[1] += out[0]  # cumulative TP + FP = all detections so far
        self._bins[resolution] = (out[0], out[1], width)
        return self._bins[resolution]


def _total_from_joint_sums(sums: np.ndarray, weights: np.ndarray, ranked: _RankedDetections) -> np.ndarray:
    """Total mAP (percent): per joint sums / weighted GT count, nan-mean over the defined joints.

    Defined as ``average_precision`` defines it under the ranking's protocol: "grouped" (posetrack)
    leaves a joint without GT out; "argsort" (poseval) scores a joint without any detection 0,
    with or without GT, and leaves a joint with detections but no GT out.
    """
    gt = weights @ ranked.num_gt  # (n, 15)
    ap = np.full_like(gt, np.nan)
    np.divide(100.0 * sums, gt, out=ap, where=gt > 0)
    if ranked.ties == "argsort":
        ap[(weights @ ranked.num_detections) == 0] = 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        return joint_totals(ap)


def _exact_map(weights: np.ndarray, tp_counts, fp_counts, width: int, ranked: _RankedDetections) -> np.ndarray:
    """Total mAP of each row of weights over exact units (float64).

    With per-unit weighted TP_k, FP_k of a joint: p_k = cumTP_k / cumAll_k (0 while nothing is
    counted), AP = sum_k TP_k * max_{k' >= k} p_k' / N_gt.
    """
    n = weights.shape[0]
    tp = np.asarray((tp_counts.T @ weights.T).T).reshape(n, NUM_JOINTS, width)
    fp = np.asarray((fp_counts.T @ weights.T).T).reshape(n, NUM_JOINTS, width)
    cum_tp = np.cumsum(tp, axis=2)
    cum_all = np.cumsum(fp, axis=2)
    cum_all += cum_tp
    precision = np.zeros_like(cum_tp)
    np.divide(cum_tp, cum_all, out=precision, where=cum_all > 0)
    envelope = np.maximum.accumulate(precision[:, :, ::-1], axis=2)[:, :, ::-1]
    return _total_from_joint_sums(np.einsum("njk,njk->nj", tp, envelope), weights, ranked)


def _binned_map(weights: np.ndarray, cum_tp_counts: np.ndarray, cum_all_counts: np.ndarray, width: int,
                ranked: _RankedDetections) -> np.ndarray:
    """Total mAP of each row of weights over rank bins (float32: counts stay exact integers).

    The same sum as ``_exact_map`` with the envelope inside bin k taken as the mean of the
    envelopes at the ends of bins k - 1 and k (trapezoid rule).
    """
    n = weights.shape[0]
    w32 = weights.astype(np.float32)
    cum_tp = (w32 @ cum_tp_counts).reshape(n, NUM_JOINTS, width)
    cum_all = (w32 @ cum_all_counts).reshape(n, NUM_JOINTS, width)
    np.maximum(cum_all, np.float32(0.5), out=cum_all)  # counts are integers: 0 -> 0.5 keeps p = 0
    precision = np.divide(cum_tp, cum_all, out=cum_all)
    envelope = np.maximum.accumulate(precision[:, :, ::-1], axis=2)[:, :, ::-1]
    trapezoid = envelope.copy()
    trapezoid[:, :, 1:] += envelope[:, :, :-1]
    trapezoid[:, :, 1:] *= np.float32(0.5)
    tp = np.diff(cum_tp, axis=2, prepend=np.float32(0))
    sums = np.einsum("njk,njk->nj", tp, trapezoid, dtype=np.float64)
    return _total_from_joint_sums(sums, weights, ranked)


def _map_values(ranked: _RankedDetections, weights: np.ndarray, resolution: int | None) -> np.ndarray:
    tp_counts, other_counts, width = ranked.counts(resolution)
    compute = _exact_map if resolution is None else _binned_map
    rows = max(1, _CHUNK_ELEMENTS // (NUM_JOINTS * width))
    values = [
        compute(weights[i : i + rows], tp_counts, other_counts, width, ranked)
        for i in range(0, weights.shape[0], rows)
    ]
    return np.concatenate(values) if values else np.zeros(0)


def weighted_total_map(
    detections: Seq[DetectionInput], weights: np.ndarray, resolution: int | None = None, ties: str = "grouped"
) -> np.ndarray:
    """Total mAP (percent) for each row of (n, S) sequence weights; exact when resolution is None.

    ``ties`` is the protocol's AP rule (``Protocol.ap_ties``); with every weight 1 the value is the
    Total mAP that ``average_precision(merge_detections(detections), ties=ties)`` reports.
    Under "argsort" a sequence of weight w contributes each of its detections w times, the copies
    adjacent in poseval's ranking of the full data. Per joint, over ranked bins k:
    AP = sum_k TP_k max_{k' >= k} p_k' / N_gt, p_k = cumTP_k / cumAll_k (weighted counts).

    >>> import numpy as np
    >>> from evaluator.metrics.inputs import DetectionInput
    >>> num_gt = np.zeros(15, np.int64); num_gt[0] = 1
    >>> seqs = [DetectionInput(np.zeros(1, np.intp), np.array([0.9]), np.array([True]), num_gt),
    ...         DetectionInput(np.zeros(1, np.intp), np.array([0.8]), np.array([False]), num_gt)]
    >>> weighted_total_map(seqs, np.array([[1.0, 1.0], [2.0, 0.0], [0.0, 2.0]]))
    array([ 50., 100.,   0.])
    """
    ranked = _RankedDetections(detections, ties)
    return _map_values(ranked, np.atleast_2d(np.asarray(weights, dtype=np.float64)), resolution)


def map_ci(
    detections: Seq[DetectionInput],
    n: int = DEFAULT_RESAMPLES,
    seed: int = 0,
    level: float = DEFAULT_LEVEL,
    resolution: int | None = DEFAULT_AP_RESOLUTION,
    calibration: int = DEFAULT_CALIBRATION,
    ties: str = "grouped",
) -> tuple[float, float]:
    """Interval of Total mAP from per-sequence ``DetectionInput`` (see the module docstring).

    ``resolution=None`` (or a problem small enough that exact costs no more than binned) computes
    every resample exactly. Otherwise every resample is binned and the values are shifted by the
    mean exact-minus-binned difference over the first ``calibration`` resamples. ``ties``: the
    protocol's AP rule, as for ``weighted_total_map``.

    >>> import numpy as np
    >>> from evaluator.metrics.inputs import DetectionInput
    >>> num_gt = np.zeros(15, np.int64); num_gt[0] = 1
    >>> hit = DetectionInput(np.zeros(1, np.intp), np.array([0.9]), np.array([True]), num_gt)
    >>> map_ci([hit, hit, hit], n=50)  # every resample is perfect
    (100.0, 100.0)
    """
    ranked = _RankedDetections(detections, ties)
    weights = resample_weights(ranked.num_sequences, n, seed)
    _, exact_width = ranked.units()
    if resolution is None or exact_width <= resolution:
        return percentile_interval(_map_values(ranked, weights, None), level)
    values = _map_values(ranked, weights, resolution)
    m = min(max(int(calibration), 0), n)
    if m:
        difference = _map_values(ranked, weights[:m], None) - values[:m]
        difference = difference[np.isfinite(difference)]
        if difference.size:
            values = values + difference.mean()
    return percentile_interval(values, level)
