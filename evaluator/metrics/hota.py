"""Keypoint HOTA per joint (Luiten et al. 2021, TrackEval's procedure, PoseTrack21's combination).

Similarity of a gated (GT, prediction) pair of the same frame and joint, d the normalised distance:

    S = max(0, 1 - d / 0.5)            (0 for every non-gated pair)

Per sequence and joint, with TrackEval's two passes:

1. Soft alignment. In each frame, sim_iou = S / (sum of S over the GT entry's pairs + sum of S over
   the prediction entry's pairs - S). Over the sequence, for GT id g and predicted id h,
   pmc[g, h] = sum of sim_iou, and the global alignment score is
   A[g, h] = pmc[g, h] / (n_g + n_h - pmc[g, h]), n_g / n_h the id's number of entries.
2. Matching. In each frame one assignment maximises sum A * S (Hungarian). For each
   alpha in {0.05, 0.10, ..., 0.95} a matched pair with S >= alpha - eps is a true positive;
   the rest of the frame's GT entries are FN and of its predictions FP. mc_alpha[g, h] counts the
   frames where (g, h) is such a TP.

The frame's optimum splits over the connected components of its gated pairs (pairs with S > 0):
a pair sharing no entry with another pair is always matched; a component of at most 2 GT x 2
prediction entries takes the better of its two diagonals; only larger components go to
``linear_sum_assignment``. This equals TrackEval's per-frame Hungarian on the full matrix except,
possibly, which of several exactly equal optimal assignments is taken.

Per joint and alpha, the mergeable statistics (summed over sequences) are

    TP, FN, FP,
    AssA_sum = sum_{g,h} mc^2 / max(1, n_g + n_h - mc)    (= AssA * TP of the sequence)
    AssRe_sum = sum mc^2 / max(1, n_g), AssPr_sum = sum mc^2 / max(1, n_h)
    LocA_sum = sum of S over the TPs                    (= LocA * TP of the sequence)

and the result (``hota_result``) is

    DetA = TP / max(1, TP + FN + FP),  DetRe = TP / max(1, TP + FN),  DetPr = TP / max(1, TP + FP)
    AssA = AssA_sum / max(1, TP),      LocA = max(1e-10, LocA_sum) / max(1e-10, TP)
    HOTA_alpha = sqrt(DetA * AssA),    HOTA = mean over the 19 alphas (same for DetA, AssA, LocA)

which is TrackEval's ``combine_sequences`` (counts summed, AssA/LocA weighted by TP). The Total
column combines the 15 joints the same way (counts pooled over joints, AssA and LocA TP-weighted).

Empty-frame fix: the PoseTrack21 kit (``hota_pose.py``) adds the whole sequence's GT joint count to
FN for every frame without predictions (and the sequence's predicted joint count to FP for every
frame without GT). Here such a frame adds its own counts: over a sequence FN = #GT entries - TP and
FP = #prediction entries - TP, exactly.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..joints import JOINT_NAMES, NUM_JOINTS
from .assignment import linear_sum_assignment  # SciPy imported on first use
from .inputs import TrackingInput
from .mergeable import Additive

GATE = 0.5
# TrackEval's alpha grid, kept bit-identical (np.arange gives e.g. 0.15000000000000002).
ALPHAS = np.arange(0.05, 0.99, 0.05)
NUM_ALPHAS = ALPHAS.size
_EPS = np.finfo(float).eps
_FIELDS = ("tp", "fn", "fp", "assa_sum", "assre_sum", "asspr_sum", "loca_sum")


@dataclass(frozen=True, eq=False)
class HotaStats(Additive):
    """Per (joint, alpha) HOTA statistics, each (15, 19); sequences merge by addition."""

    tp: np.ndarray
    fn: np.ndarray
    fp: np.ndarray
    assa_sum: np.ndarray
    assre_sum: np.ndarray
    asspr_sum: np.ndarray
    loca_sum: np.ndarray

    def __add__(self, other: HotaStats) -> HotaStats:
        return HotaStats(*(getattr(self, f) + getattr(other, f) for f in _FIELDS))

    def to_array(self) -> np.ndarray:
        """(7, 15, 19) float64 in the order tp, fn, fp, assa_sum, assre_sum, asspr_sum, loca_sum."""
        return np.stack([getattr(self, f).astype(np.float64) for f in _FIELDS])

    @classmethod
    def from_array(cls, values: np.ndarray) -> HotaStats:
        return cls(*(np.array(values[i], dtype=np.float64) for i in range(len(_FIELDS))))

    @classmethod
    def zeros(cls) -> HotaStats:
        return cls.from_array(np.zeros((len(_FIELDS), NUM_JOINTS, NUM_ALPHAS)))


def merge_hota_stats(stats: Iterable[HotaStats]) -> HotaStats:
    total = HotaStats.zeros()
    for item in stats:
        total = total + item
    return total


def similarity(dist: np.ndarray) -> np.ndarray:
    """S = max(0, 1 - d / 0.5)."""
    return np.maximum(0.0, 1.0 - np.asarray(dist, dtype=np.float64) / GATE)


def _id_rank(track_id: np.ndarray) -> tuple[np.ndarray, int]:
    """Dense rank of each entry's track id and the number of distinct ids (at least 1)."""
    _, rank = np.unique(track_id, return_inverse=True)
    return rank.reshape(-1), int(rank.max()) + 1 if rank.size else 1


def _rank_within(component: np.ndarray, entry: np.ndarray) -> np.ndarray:
    """Rank of each (component, entry) among the distinct entries of its component, by entry index."""
    keys = component.astype(np.int64) * (int(entry.max()) + 1) + entry
    unique_keys, inverse = np.unique(keys, return_inverse=True)
    comp_of_key = unique_keys // (int(entry.max()) + 1)
    first = np.searchsorted(comp_of_key, comp_of_key, side="left")
    return (np.arange(unique_keys.size) - first)[inverse.reshape(-1)]


def _components(gt: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """Connected-component label (0..C-1) of each pair of the bipartite graph of entries.

    Min-label propagation: every pair takes the smallest label reachable through its GT entry and
    its prediction entry; it converges in (component diameter) rounds, a few for real frames.
    """
    label = np.arange(gt.size)
    while True:
        by_gt = np.full(int(gt.max()) + 1, gt.size)
        np.minimum.at(by_gt, gt, label)
        by_pred = np.full(int(pred.max()) + 1, gt.size)
        np.minimum.at(by_pred, pred, label)
        new = np.minimum(by_gt[gt], by_pred[pred])
        if np.array_equal(new, label):
            break
        label = new
    return np.unique(label, return_inverse=True)[1].reshape(-1)


def _match(inp: TrackingInput, gt: np.ndarray, pred: np.ndarray, score: np.ndarray) -> np.ndarray:
    """Mask of the pairs in the per-frame assignment maximising sum A * S (all scores > 0).

    The per-frame optimum splits over the connected components of the frame's pair graph, so a pair
    without conflict is matched outright; components with at most two GT and two prediction entries
    take the better of their two diagonals; larger ones go to ``linear_sum_assignment``. Only among
    several optimal assignments (exactly equal sums) can the choice differ from TrackEval's solver.
    """
    gt_uses = np.bincount(gt, minlength=inp.gt_joint.size)[gt]
    pred_uses = np.bincount(pred, minlength=inp.pred_joint.size)[pred]
    conflicted = np.flatnonzero((gt_uses > 1) | (pred_uses > 1))
    matched = np.ones(gt.size, dtype=bool)
    if conflicted.size == 0:
        return matched
    matched[conflicted] = False
    c_gt, c_pred, c_score = gt[conflicted], pred[conflicted], score[conflicted]
    component = _components(c_gt, c_pred)
    row = _rank_within(component, c_gt)
    col = _rank_within(component, c_pred)
    num_components = int(component.max()) + 1
    rows = np.zeros(num_components, dtype=np.intp)
    cols = np.zeros(num_components, dtype=np.intp)
    np.maximum.at(rows, component, row + 1)
    np.maximum.at(cols, component, col + 1)
    small = (rows[component] <= 2) & (cols[component] <= 2)
    # Small components: the optimum is one of the two diagonals (missing pairs score 0).
    table = np.zeros((num_components, 2, 2))
    table[component[small], row[small], col[small]] = c_score[small]
    main = table[:, 0, 0] + table[:, 1, 1]
    anti = table[:, 0, 1] + table[:, 1, 0]
    on_main = row == col
    take_main = main[component[small]] >= anti[component[small]]
    matched[conflicted[small]] = np.where(take_main, on_main[small], ~on_main[small])
    large = np.flatnonzero(~small)
    if large.size:
        order = large[np.argsort(component[large], kind="stable")]
        bounds = np.flatnonzero(np.diff(component[order])) + 1
        for pairs in np.split(order, bounds):
            k = component[pairs[0]]
            scores = np.zeros((rows[k], cols[k]))
            scores[row[pairs], col[pairs]] = c_score[pairs]
            pair_at = np.full(scores.shape, -1, dtype=np.intp)
            pair_at[row[pairs], col[pairs]] = pairs
            r, c = linear_sum_assignment(-scores)
            chosen = pair_at[r, c]
            matched[conflicted[chosen[chosen >= 0]]] = True
    return matched


def hota_stats(inp: TrackingInput) -> HotaStats:
    """HOTA statistics of one sequence for the 15 joints and 19 alphas (see the module docstring):
    per (joint, alpha) TP, FN, FP and the AssA, AssRe, AssPr, LocA sums.

    >>> import numpy as np
    >>> from evaluator.metrics.inputs import TrackingInput
    >>> a = np.array  # one GT track (id 7) of joint 0 in two frames, predicted as id 1 then id 2
    >>> inp = TrackingInput(num_frames=2, gt_joint=a([0, 0]), gt_frame=a([0, 1]), gt_id=a([7, 7]),
    ...     gt_occluded=a([False, False]), pred_joint=a([0, 0]), pred_frame=a([0, 1]), pred_id=a([1, 2]),
    ...     pred_score=a([0.9, 0.4]), pair_gt=a([0, 1]), pair_pred=a([0, 1]), pair_dist=a([0.1, 0.2]))
    >>> stats = hota_stats(inp)
    >>> # S = 1 - d / 0.5 is 0.8 and 0.6: TP at 16 and 12 of the 19 alphas, FN = FP = 38 - 28
    >>> int(stats.tp[0].sum()), int(stats.fn[0].sum()), int(stats.fp[0].sum())
    (28, 10, 10)
    """
    num_gt = np.bincount(inp.gt_joint, minlength=NUM_JOINTS).astype(np.float64)
    num_pred = np.bincount(inp.pred_joint, minlength=NUM_JOINTS).astype(np.float64)
    shape = (NUM_JOINTS, NUM_ALPHAS)
    sims = similarity(inp.pair_dist)
    # Pairs at exactly d = 0.5 have S = 0: they add nothing to any sum and never match.
    keep = sims > 0
    gt, pred, sims = inp.pair_gt[keep], inp.pair_pred[keep], sims[keep]
    if sims.size == 0:
        zeros = np.zeros(shape)
        tp = np.zeros(shape)
        return HotaStats(tp, num_gt[:, None] - tp, num_pred[:, None] - tp, zeros, zeros, zeros, zeros)

    # Pass 1: soft alignment of ids.
    gt_sim_sum = np.bincount(gt, weights=sims, minlength=inp.gt_joint.size)
    pred_sim_sum = np.bincount(pred, weights=sims, minlength=inp.pred_joint.size)
    denom = gt_sim_sum[gt] + pred_sim_sum[pred] - sims
    sim_iou = np.where(denom > _EPS, sims / np.where(denom > _EPS, denom, 1.0), 0.0)
    gt_rank, num_gt_ids = _id_rank(inp.gt_id)
    pred_rank, num_pred_ids = _id_rank(inp.pred_id)
    # (joint, id) keys index dense tables; (joint, GT id, predicted id) keys are compacted.
    gt_key = inp.gt_joint.astype(np.int64) * num_gt_ids + gt_rank
    pred_key = inp.pred_joint.astype(np.int64) * num_pred_ids + pred_rank
    gt_key_count = np.bincount(gt_key, minlength=NUM_JOINTS * num_gt_ids).astype(np.float64)
    pred_key_count = np.bincount(pred_key, minlength=NUM_JOINTS * num_pred_ids).astype(np.float64)
    id_pair, id_pair_index = np.unique(gt_key[gt] * num_pred_ids + pred_rank[pred], return_inverse=True)
    id_pair_index = id_pair_index.reshape(-1)
    potential = np.bincount(id_pair_index, weights=sim_iou, minlength=id_pair.size)
    id_pair_gk = id_pair // num_pred_ids
    id_pair_joint = (id_pair_gk // num_gt_ids).astype(np.intp)
    id_pair_pk = id_pair_joint * num_pred_ids + id_pair % num_pred_ids
    union = gt_key_count[id_pair_gk] + pred_key_count[id_pair_pk] - potential
    alignment = potential / union
    score = alignment[id_pair_index] * sims

    # Pass 2: per-frame assignment, then counts per alpha.
    matched = _match(inp, gt, pred, score)
    m_sim = sims[matched]
    m_joint = inp.gt_joint[gt[matched]].astype(np.intp)
    m_id_pair = id_pair_index[matched]
    # Number of alphas each match passes (S >= alpha - eps), as TrackEval tests it.
    passes = np.searchsorted(ALPHAS - _EPS, m_sim, side="right")

    def per_alpha(index: np.ndarray, size: int, weights: np.ndarray | None = None) -> np.ndarray:
        hist = np.bincount(index * (NUM_ALPHAS + 1) + passes, weights=weights, minlength=size * (NUM_ALPHAS + 1))
        hist = hist.reshape(size, NUM_ALPHAS + 1)
        # Column a counts matches with passes > a: reverse cumulative sum, shifted by one.
        return np.cumsum(hist[:, ::-1], axis=1)[:, ::-1][:, 1:].astype(np.float64)

    tp = per_alpha(m_joint, NUM_JOINTS)
    loca_sum = per_alpha(m_joint, NUM_JOINTS, m_sim)
    matches = per_alpha(m_id_pair, id_pair.size)  # (id pairs, alphas): mc_alpha[g, h]
    gk_count = gt_key_count[id_pair_gk][:, None]
    pk_count = pred_key_count[id_pair_pk][:, None]
    squared = matches * matches

    def per_joint(values: np.ndarray) -> np.ndarray:
        # id pairs are sorted by joint: sum each joint's contiguous rows.
        bounds = np.searchsorted(id_pair_joint, np.arange(NUM_JOINTS + 1))
        cumulative = np.concatenate([np.zeros((1, NUM_ALPHAS)), np.cumsum(values, axis=0)])
        return cumulative[bounds[1:]] - cumulative[bounds[:-1]]

    assa_sum = per_joint(squared / np.maximum(1.0, gk_count + pk_count - matches))
    assre_sum = per_joint(squared / np.maximum(1.0, gk_count))
    asspr_sum = per_joint(squared / np.maximum(1.0, pk_count))
    return HotaStats(
        tp=tp,
        fn=num_gt[:, None] - tp,
        fp=num_pred[:, None] - tp,
        assa_sum=assa_sum,
        assre_sum=assre_sum,
        asspr_sum=asspr_sum,
        loca_sum=loca_sum,
    )


def hota_values(counts: np.ndarray) -> dict[str, np.ndarray]:
    """HOTA, DetA, DetRe, DetPr, AssA, AssRe, AssPr, LocA per alpha from stacked stats (7, ..., 19).

    Fractions in [0, 1]; the leading axes beyond the first are kept (e.g. joints, resamples).
    DetA = TP / max(1, TP + FN + FP), AssA = AssA_sum / max(1, TP), HOTA = sqrt(DetA AssA).

    >>> import numpy as np  # one alpha: 3 TP, 1 FN, 0 FP, AssA_sum 1.5 (AssA 0.5)
    >>> counts = np.array([3.0, 1.0, 0.0, 1.5, 1.5, 1.5, 2.7]).reshape(7, 1)
    >>> values = hota_values(counts)
    >>> float(values["deta"][0]), float(values["assa"][0]), round(float(values["hota"][0]), 6)
    (0.75, 0.5, 0.612372)
    """
    tp, fn, fp, assa_sum, assre_sum, asspr_sum, loca_sum = counts
    det_a = tp / np.maximum(1.0, tp + fn + fp)
    ass_a = assa_sum / np.maximum(1.0, tp)
    return {
        "hota": np.sqrt(det_a * ass_a),
        "deta": det_a,
        "detre": tp / np.maximum(1.0, tp + fn),
        "detpr": tp / np.maximum(1.0, tp + fp),
        "assa": ass_a,
        "assre": assre_sum / np.maximum(1.0, tp),
        "asspr": asspr_sum / np.maximum(1.0, tp),
        "loca": np.maximum(1e-10, loca_sum) / np.maximum(1e-10, tp),
    }


def hota_result(stats: HotaStats) -> dict[str, Any]:
    """Per-joint and Total HOTA, DetA, DetRe, DetPr, AssA, AssRe, AssPr, LocA in percent.

    Each value is the mean over the 19 alphas; ``per_alpha`` gives the Total curves and the pooled
    TP / FN / FP counts at each alpha. Total pools
    the counts of the 15 joints (TP, FN, FP summed; AssA, AssRe, AssPr and LocA TP-weighted, i.e.
    their sums added), as the PoseTrack21 kit combines sequences. A joint with neither GT nor
    predictions is NaN (JSON null); Total ignores it (it has no counts).

    >>> import numpy as np
    >>> from evaluator.metrics.inputs import TrackingInput
    >>> a = np.array  # one GT track (id 7) of joint 0 in two frames, predicted as id 1 then id 2
    >>> inp = TrackingInput(num_frames=2, gt_joint=a([0, 0]), gt_frame=a([0, 1]), gt_id=a([7, 7]),
    ...     gt_occluded=a([False, False]), pred_joint=a([0, 0]), pred_frame=a([0, 1]), pred_id=a([1, 2]),
    ...     pred_score=a([0.9, 0.4]), pair_gt=a([0, 1]), pair_pred=a([0, 1]), pair_dist=a([0.1, 0.2]))
    >>> result = hota_result(hota_stats(inp))
    >>> round(result["hota"]["total"], 4), round(result["deta"]["total"], 4), round(result["assa"]["total"], 4)
    (53.2541, 70.1754, 42.1053)
    """
    counts = stats.to_array()  # (7, 15, 19)
    per_joint = hota_values(counts)
    totals = hota_values(counts.sum(axis=1))
    empty = (counts[0] + counts[1] + counts[2]).sum(axis=1) == 0  # (15,) nothing to score
    result: dict[str, Any] = {}
    for name, values in per_joint.items():
        means = 100.0 * values.mean(axis=1)
        means[empty] = np.nan
        table = {joint: float(means[j]) for j, joint in enumerate(JOINT_NAMES)}
        total_empty = bool(empty.all())
        table["total"] = float("nan") if total_empty else float(100.0 * totals[name].mean())
        result[name] = table
    result["per_alpha"] = {
        "alphas": [float(a) for a in ALPHAS],
        **{name: [float(100.0 * v) for v in totals[name]] for name in ("hota", "deta", "assa", "loca")},
        **{name: [round(v) for v in getattr(stats, name).sum(axis=0)] for name in ("tp", "fn", "fp")},
    }
    return result
