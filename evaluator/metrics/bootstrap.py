"""Bootstrap confidence intervals over sequences for the headline numbers.

A resample draws S sequences with replacement from the S evaluated sequences (seeded, numpy's
PCG64), i.e. gives sequence s a multiplicity w_s (sum_s w_s = S). Every metric here is a function
of statistics that add over sequences, so a resample's statistics are the weighted sums
sum_s w_s x_s, computed for all resamples at once as one matrix product W @ X (W: n x S). The 95 %
interval is the percentile interval: the 2.5 % and 97.5 % quantiles of the n resampled values
(numpy's linear interpolation), resamples where the metric is undefined (NaN) left out. The same
seed gives the same W for every metric, so the intervals of one evaluation are paired.

Statistics per metric (Total values, the ones headline tables show):

* MOTA: per joint 100 (1 - (misses + FP + switches) / objects), Total = nan-mean over joints.
* IDF1: pooled over joints, 100 * 2 IDTP / (2 IDTP + IDFP + IDFN).
* HOTA: TP, FN, FP, AssA and LocA sums pooled over joints (``hota.hota_values``), mean over alphas.
* Total mAP: per joint the VOC all-points AP of the weighted detections under the protocol's
  tie rule (``Protocol.ap_ties``), Total = nan-mean over joints.

Total mAP, which needs the ranked detections of a resample and not only sums, is computed in
:mod:`.bootstrap_map`; the resampling itself is :mod:`.resampling`.
"""

from __future__ import annotations

from collections.abc import Sequence as Seq

import numpy as np

from .average_precision import joint_totals
from .bootstrap_map import DEFAULT_AP_RESOLUTION, DEFAULT_CALIBRATION, map_ci, weighted_total_map  # noqa: F401
from .clear_mot import mota
from .hota import HotaStats, hota_values
from .idf1 import IdStats, idf1_values
from .inputs import DetectionInput
from .resampling import (  # noqa: F401  (re-exported: the resampling primitives)
    DEFAULT_LEVEL,
    DEFAULT_RESAMPLES,
    bootstrap_ci,
    percentile_interval,
    resample_weights,
)


def mota_total(counts: np.ndarray) -> np.ndarray:
    """Total MOTA (percent) from (..., 4, 15) summed objects, misses, false positives, switches."""
    objects, misses, false_positives, switches = (counts[..., i, :] for i in range(4))
    return joint_totals(mota(objects, misses, false_positives, switches))


def mota_ci(objects, misses, false_positives, switches, n: int = DEFAULT_RESAMPLES, seed: int = 0,
            level: float = DEFAULT_LEVEL) -> tuple[float, float]:
    """Interval of Total MOTA (``mota`` per joint, nan-mean over joints) from (S, 15)
    per-sequence, per-joint counts.

    >>> import numpy as np
    >>> objects = np.full((3, 15), 10.0); misses = np.array([[1.0], [3.0], [5.0]]) * np.ones(15)
    >>> zero = np.zeros((3, 15))
    >>> low, high = mota_ci(objects, misses, zero, zero, n=200, seed=0)
    >>> 50.0 <= low <= 70.0 <= high <= 90.0  # MOTA 70 of the three sequences together
    True
    """
    stats = np.stack([np.asarray(a, dtype=np.float64) for a in (objects, misses, false_positives, switches)], axis=1)
    return bootstrap_ci(stats, mota_total, n, seed, level)


def idf1_total(counts: np.ndarray) -> np.ndarray:
    """Total IDF1 (percent) from (..., 3, 15) summed IDTP, IDFP, IDFN (pooled over joints)."""
    idtp, idfp, idfn = (counts[..., i, :].sum(axis=-1) for i in range(3))
    return idf1_values(idtp, idfp, idfn)["idf1"]


def idf1_ci(
    stats: Seq[IdStats], n: int = DEFAULT_RESAMPLES, seed: int = 0, level: float = DEFAULT_LEVEL
) -> tuple[float, float]:
    """Interval of Total IDF1, 100 * 2 sum IDTP / sum (2 IDTP + IDFP + IDFN) pooled over joints,
    from per-sequence ``IdStats``.

    >>> import numpy as np
    >>> from evaluator.metrics.idf1 import IdStats
    >>> ids = [IdStats(np.full(15, k), np.full(15, 10 - k), np.full(15, 10 - k)) for k in (4, 6, 8)]
    >>> low, high = idf1_ci(ids, n=100, seed=0)
    >>> 40.0 <= low <= 60.0 <= high <= 80.0  # IDF1 60 of the three together
    True
    """
    if not stats:
        return float("nan"), float("nan")
    return bootstrap_ci(np.stack([s.to_array() for s in stats]), idf1_total, n, seed, level)


def hota_total(counts: np.ndarray) -> np.ndarray:
    """Total HOTA (percent) from (..., 7, 19) statistics already pooled over joints; NaN where
    there is nothing to score (no TP, FN or FP), as ``hota_result`` reports it."""
    values = hota_values(np.moveaxis(counts, -2, 0))["hota"]
    empty = counts[..., :3, :].sum(axis=(-2, -1)) == 0
    return np.where(empty, np.nan, 100.0 * values.mean(axis=-1))


def hota_ci(
    stats: Seq[HotaStats], n: int = DEFAULT_RESAMPLES, seed: int = 0, level: float = DEFAULT_LEVEL
) -> tuple[float, float]:
    """Interval of Total HOTA (mean over alphas of sqrt(DetA AssA), counts pooled over joints
    first) from per-sequence ``HotaStats``.

    >>> import numpy as np
    >>> from evaluator.metrics.hota import HotaStats
    >>> empty = HotaStats(*(np.zeros((15, 19)) for _ in range(7)))
    >>> hota_ci([empty, empty])  # nothing to score anywhere
    (nan, nan)
    """
    if not stats:
        return float("nan"), float("nan")
    pooled = np.stack([s.to_array().sum(axis=1) for s in stats])  # (S, 7, 19)
    if pooled[:, :3].sum() == 0:  # no GT and no prediction anywhere: nothing to score
        return float("nan"), float("nan")
    return bootstrap_ci(pooled, hota_total, n, seed, level)


def headline_cis(
    *,
    detections: Seq[DetectionInput] | None = None,
    mot_counts: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
    hota: Seq[HotaStats] | None = None,
    idf1: Seq[IdStats] | None = None,
    n: int = DEFAULT_RESAMPLES,
    seed: int = 0,
    level: float = DEFAULT_LEVEL,
    ap_ties: str = "grouped",
) -> dict[str, list[float]]:
    """``ci95``-style dict of [low, high] for the headline numbers that were given.

    ``mot_counts`` are the (S, 15) objects, misses, false positives and switches; all inputs list
    the same sequences in the same order, so every interval uses the same resamples. ``ap_ties``
    is the protocol's AP rule, so that every interval follows the rules of its point value.

    >>> import numpy as np
    >>> from evaluator.metrics.idf1 import IdStats
    >>> ids = [IdStats(np.full(15, k), np.full(15, 10 - k), np.full(15, 10 - k)) for k in (4, 6, 8)]
    >>> cis = headline_cis(idf1=ids, n=100, seed=0)
    >>> list(cis), 40.0 <= cis["idf1"][0] <= 60.0 <= cis["idf1"][1] <= 80.0
    (['idf1'], True)
    """
    out: dict[str, list[float]] = {}
    if detections is not None:
        out["total_map"] = list(map_ci(detections, n, seed, level, ties=ap_ties))
    if mot_counts is not None:
        out["mota"] = list(mota_ci(*mot_counts, n=n, seed=seed, level=level))
    if hota is not None:
        out["hota"] = list(hota_ci(hota, n, seed, level))
    if idf1 is not None:
        out["idf1"] = list(idf1_ci(idf1, n, seed, level))
    return out


def headline_values(
    weights: np.ndarray,
    *,
    detections: Seq[DetectionInput] | None = None,
    mot_counts: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
    hota: Seq[HotaStats] | None = None,
    idf1: Seq[IdStats] | None = None,
    ap_ties: str = "grouped",
) -> dict[str, np.ndarray]:
    """The statistic behind each ``headline_cis`` interval for every row of (n, S) ``weights``
    (mAP exact): with all weights 1 each equals the reported Total of the unweighted evaluation.

    >>> import numpy as np
    >>> objects = np.full((2, 15), 10.0); misses = np.stack([np.full(15, 2.0), np.full(15, 6.0)])
    >>> zero = np.zeros((2, 15))
    >>> headline_values(np.array([[1.0, 1.0], [2.0, 0.0]]), mot_counts=(objects, misses, zero, zero))["mota"]
    array([60., 80.])
    """
    weights = np.atleast_2d(np.asarray(weights, dtype=np.float64))

    def summed(per_sequence: np.ndarray) -> np.ndarray:
        flat = per_sequence.reshape(per_sequence.shape[0], -1)
        return (weights @ flat).reshape((weights.shape[0],) + per_sequence.shape[1:])

    out: dict[str, np.ndarray] = {}
    if detections is not None:
        out["total_map"] = weighted_total_map(detections, weights, None, ap_ties)
    if mot_counts is not None:
        out["mota"] = mota_total(summed(np.stack([np.asarray(a, dtype=np.float64) for a in mot_counts], axis=1)))
    if hota is not None:
        out["hota"] = hota_total(summed(np.stack([s.to_array().sum(axis=1) for s in hota])))
    if idf1 is not None:
        out["idf1"] = idf1_total(summed(np.stack([s.to_array() for s in idf1]).astype(np.float64)))
    return out
