"""CLEAR MOT per joint (MOTA, MOTP, precision, recall) with motmetrics' matching semantics.

Per joint, objects are GT track ids annotating the joint, hypotheses are predicted track ids
predicting it, pairs are gated at d <= 0.5. In every frame: (1) an object keeps the hypothesis
it was last matched to when that pair is still gated (objects in file order claim first);
(2) the rest are assigned for maximum cardinality, then minimum total distance; a match whose
hypothesis differs from the object's last one is a switch. Then, summed over sequences,

    MOTA = 1 - (misses + false positives + switches) / objects
    MOTP = 1 - sum(d over matches and switches) / (matches + switches)      (2017 definition)
    precision = (matches + switches) / (matches + switches + false positives)
    recall = (matches + switches) / objects

All sequences advance frame by frame together, so the Python loop runs once per frame index,
not per sequence, joint or object; only frames with conflicting pairs call an assignment solver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..joints import NUM_JOINTS
from .inputs import TrackingInput


@dataclass(frozen=True)
class MotCounts:
    """Per-sequence, per-joint counts, each (S, 15); ``matches`` includes switches."""

    objects: np.ndarray
    matches: np.ndarray
    misses: np.ndarray
    false_positives: np.ndarray
    switches: np.ndarray
    distance_sum: np.ndarray

    FIELDS = ("objects", "matches", "misses", "false_positives", "switches", "distance_sum")

    def total(self) -> "MotCounts":
        return MotCounts(*(getattr(self, f).sum(axis=0, keepdims=True) for f in self.FIELDS))

    def row(self, s: int) -> "MotCounts":
        return MotCounts(*(getattr(self, f)[s : s + 1] for f in self.FIELDS))

    @staticmethod
    def stack(rows: list["MotCounts"]) -> "MotCounts":
        if not rows:
            return MotCounts(*(np.zeros((0, NUM_JOINTS)) for _ in MotCounts.FIELDS))
        return MotCounts(*(np.concatenate([getattr(r, f) for r in rows]) for f in MotCounts.FIELDS))


def _dense(values: np.ndarray) -> tuple[np.ndarray, int]:
    uniq, inverse = np.unique(values, return_inverse=True)
    return inverse.reshape(-1).astype(np.int64), uniq.size


def _assign(obj: np.ndarray, hyp: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Indices of the pairs chosen by a maximum-cardinality, minimum-distance assignment."""
    rows, r_inv = np.unique(obj, return_inverse=True)
    cols, c_inv = np.unique(hyp, return_inverse=True)
    # Missing edges get a cost so high that any real edge is preferred (maximum cardinality).
    big = 2.0 * min(rows.size, cols.size) * max(float(np.abs(dist).max()), 1.0) + 1.0
    cost = np.full((rows.size, cols.size), big)
    cost[r_inv, c_inv] = dist
    pair_at = np.full((rows.size, cols.size), -1, dtype=np.intp)
    pair_at[r_inv, c_inv] = np.arange(obj.size)
    ri, ci = linear_sum_assignment(cost)
    chosen = pair_at[ri, ci]
    return chosen[chosen >= 0]


def clear_mot(inputs: list[TrackingInput]) -> tuple[MotCounts, list[np.ndarray]]:
    """Counts per sequence and joint, plus per sequence a bool array: GT entry matched."""
    S = len(inputs)
    gt_off = np.cumsum([0] + [t.gt_joint.size for t in inputs])
    pr_off = np.cumsum([0] + [t.pred_joint.size for t in inputs])
    gt_seq = np.repeat(np.arange(S), np.diff(gt_off))
    pr_seq = np.repeat(np.arange(S), np.diff(pr_off))
    cat = lambda name, dtype: (  # noqa: E731
        np.concatenate([getattr(t, name) for t in inputs]).astype(dtype) if S else np.zeros(0, dtype)
    )
    gt_group = gt_seq * NUM_JOINTS + cat("gt_joint", np.int64)
    pr_group = pr_seq * NUM_JOINTS + cat("pred_joint", np.int64)
    gt_id_dense, n_gt_ids = _dense(cat("gt_id", np.int64))
    pr_id_dense, n_pr_ids = _dense(cat("pred_id", np.int64))
    obj_key, n_obj = _dense(gt_group * max(n_gt_ids, 1) + gt_id_dense)
    hyp_key, _ = _dense(pr_group * max(n_pr_ids, 1) + pr_id_dense)
    gt_frame = cat("gt_frame", np.int64)

    pair_gt = np.concatenate([t.pair_gt + gt_off[s] for s, t in enumerate(inputs)]) if S else np.zeros(0, np.int64)
    pair_pr = np.concatenate([t.pair_pred + pr_off[s] for s, t in enumerate(inputs)]) if S else np.zeros(0, np.int64)
    pair_d = cat("pair_dist", np.float64)
    pair_t = gt_frame[pair_gt]
    order = np.lexsort((pair_gt, gt_group[pair_gt], pair_t))
    pair_gt, pair_pr, pair_d, pair_t = pair_gt[order], pair_pr[order], pair_d[order], pair_t[order]

    num_groups = S * NUM_JOINTS
    last_hyp = np.full(n_obj, -1, dtype=np.int64)
    gt_matched = np.zeros(gt_group.size, dtype=bool)
    pr_matched = np.zeros(pr_group.size, dtype=bool)
    is_switch = np.zeros(pair_gt.size, dtype=bool)
    chosen = np.zeros(pair_gt.size, dtype=bool)
    bounds = np.searchsorted(pair_t, np.arange((pair_t.max() + 2) if pair_t.size else 1))
    for t in range(bounds.size - 1):
        lo, hi = bounds[t], bounds[t + 1]
        if lo == hi:
            continue
        g, h = pair_gt[lo:hi], pair_pr[lo:hi]
        o, y = obj_key[g], hyp_key[h]
        # (1) continue previous correspondences; the first object (file order) claiming a hyp wins
        cont = np.flatnonzero(last_hyp[o] == y)
        if cont.size:
            _, first = np.unique(h[cont], return_index=True)
            keep = cont[first]
            chosen[lo + keep] = True
            gt_matched[g[keep]] = True
            pr_matched[h[keep]] = True
        # (2) assign the rest: isolated pairs directly, conflicting groups by the solver
        rest = np.flatnonzero(~gt_matched[g] & ~pr_matched[h])
        if rest.size == 0:
            continue
        _, g_inv, g_cnt = np.unique(g[rest], return_inverse=True, return_counts=True)
        _, h_inv, h_cnt = np.unique(h[rest], return_inverse=True, return_counts=True)
        simple = (g_cnt[g_inv.reshape(-1)] == 1) & (h_cnt[h_inv.reshape(-1)] == 1)
        picked = [rest[simple]]
        hard = rest[~simple]
        if hard.size:
            groups = gt_group[g[hard]]
            for grp in np.unique(groups):
                sub = hard[groups == grp]
                picked.append(sub[_assign(g[sub], h[sub], pair_d[lo + sub])])
        new = np.concatenate(picked)
        prev = last_hyp[o[new]]
        is_switch[lo + new] = (prev >= 0) & (prev != y[new])
        last_hyp[o[new]] = y[new]
        chosen[lo + new] = True
        gt_matched[g[new]] = True
        pr_matched[h[new]] = True

    pair_group = gt_group[pair_gt]
    detections = np.bincount(pair_group[chosen], minlength=num_groups)
    switches = np.bincount(pair_group[is_switch], minlength=num_groups)
    dist_sum = np.bincount(pair_group[chosen], weights=pair_d[chosen], minlength=num_groups)
    objects = np.bincount(gt_group, minlength=num_groups)
    hyps = np.bincount(pr_group, minlength=num_groups)
    dummy = np.repeat([t.dummy_frames for t in inputs], NUM_JOINTS) if S else np.zeros(0, np.int64)
    shape = (S, NUM_JOINTS)
    counts = MotCounts(
        objects=(objects + dummy).reshape(shape).astype(np.float64),
        matches=detections.reshape(shape).astype(np.float64),
        misses=(objects - detections + dummy).reshape(shape).astype(np.float64),
        false_positives=(hyps - detections + dummy).reshape(shape).astype(np.float64),
        switches=switches.reshape(shape).astype(np.float64),
        distance_sum=dist_sum.reshape(shape),
    )
    per_seq_matched = [gt_matched[gt_off[s] : gt_off[s + 1]] for s in range(S)]
    return counts, per_seq_matched


def mot_metrics(counts: MotCounts) -> dict[str, np.ndarray]:
    """Per-joint MOTA, MOTP, precision, recall in percent from summed counts (poseval's rules:
    MOTA/recall NaN without objects, MOTP 0 without matches, precision NaN without hypotheses)."""
    total = counts.total() if counts.objects.shape[0] != 1 else counts
    objects = total.objects[0]
    det = total.matches[0]
    fp = total.false_positives[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        num_obj = np.where(objects > 0, objects, np.nan)
        mota = 100 * (1.0 - (total.misses[0] + total.switches[0] + fp) / num_obj)
        motp = np.where(det > 0, 100 * (1.0 - total.distance_sum[0] / np.where(det > 0, det, 1)), 0.0)
        precision = 100 * (det / np.where(det + fp > 0, det + fp, np.nan))
        recall = 100 * (det / num_obj)
    return {"mota": mota, "motp": motp, "precision": precision, "recall": recall}
