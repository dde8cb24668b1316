"""Keypoint HOTA as the PoseTrack21 evaluation kit computes and prints it (``HOTAeypoints``).

The kit (PoseTrack21 ``eval/posetrack21``, built on TrackEval) differs from this project's HOTA
(``metrics/hota.py``) in its own, documented ways, all reproduced here:

- similarity S = max(0, 1 - d / 0.5001) of a GT and a predicted keypoint of the same frame and
  joint (d: distance / head size; 0 when either keypoint is missing);
- each frame and joint is matched by one Hungarian assignment on S alone (no global-alignment
  weighting), over every GT and predicted person of the frame; a match with S >= alpha - eps is
  a TP at alpha; FN and FP are the frame's other GT / predicted keypoints;
- per sequence, AssA / AssRe / AssPr / FragA / LocA per joint, and a 16th "Total" column that is
  the *mean over the 15 joints* of each per-joint value (counts: their sum);
- over sequences, counts add and AssA / AssRe / AssPr / FragA / LocA are TP-weighted averages of
  the per-sequence values (Total column included); DetA, DetRe, DetPr, HOTA, RHOTA, FA-HOTA and
  FA-RHOTA are then recomputed from the combined values.

One thing is not reproduced: the kit adds the whole sequence's GT keypoint count to FN for every
frame without predictions (and the sequence's predicted count to FP for every frame without GT).
Here such a frame adds its own counts (the empty-frame fix of ``metrics/hota.py``); on inputs
without such frames the numbers are the kit's.

Statistics are per (alpha, column), 19 x 16, and add over sequences: the counts and each
per-sequence value times the sequence's TP (which is how the kit combines).
"""

from __future__ import annotations

from collections.abc import Sequence as Seq
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..joints import JOINT_NAMES, NUM_JOINTS, POSETRACK18_KEYPOINTS
from .assignment import linear_sum_assignment  # SciPy's solver, without importing scipy.optimize
from .hota import ALPHAS, NUM_ALPHAS
from .mergeable import Additive

KIT_GATE = 0.5001  # the kit's distance2sim slope: S = max(0, 1 - d / 0.5001)
_EPS = np.finfo(float).eps
NUM_COLUMNS = NUM_JOINTS + 1  # 15 joints, then Total
# The kit's joint columns: the PoseTrack 2018 keypoints without the two ears, and their labels.
KIT_ORDER = np.array(
    [JOINT_NAMES.index(n) for n in POSETRACK18_KEYPOINTS if not n.endswith("_ear")], dtype=np.intp
)
KIT_LABELS = ("Nose", "Neck", "Head", "LS", "RS", "LE", "RE", "LW", "RW", "LH", "RH", "LK", "RK", "LA", "RA")
_WEIGHTED = ("assa", "assre", "asspr", "fraga", "loca")


@dataclass(frozen=True, eq=False)
class Pt21HotaStats(Additive):
    """Per (alpha, column) sums, each (19, 16) in the kit's column order (KIT_LABELS, Total)."""

    tp: np.ndarray
    fn: np.ndarray
    fp: np.ndarray
    assa: np.ndarray  # per-sequence AssA x TP, summed over sequences
    assre: np.ndarray
    asspr: np.ndarray
    fraga: np.ndarray
    loca: np.ndarray


def _similarity(gt_xy, gt_ok, gt_head, pr_xy, pr_ok) -> np.ndarray:
    """(G, P, 15) S of every GT and predicted person of a frame."""
    dx = gt_xy[:, None, :, 0] - pr_xy[None, :, :, 0]
    dy = gt_xy[:, None, :, 1] - pr_xy[None, :, :, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        dist = np.sqrt(dx * dx + dy * dy) / gt_head[:, None, None]
    dist = np.where(gt_ok[:, None, :] & pr_ok[None, :, :], dist, np.inf)
    return np.maximum(1.0 - dist / KIT_GATE, 0.0)


def _dense(ids: np.ndarray) -> tuple[np.ndarray, int]:
    values, rank = np.unique(ids, return_inverse=True)
    return rank.reshape(-1), int(values.size)


def pt21_hota_stats(frames: Seq) -> Pt21HotaStats:
    """Statistics of one sequence from its ``prepare_pt21.kit_frames``."""
    all_gt = np.concatenate([f.gt_ids for f in frames]) if frames else np.zeros(0, np.int64)
    all_pr = np.concatenate([f.pr_ids for f in frames]) if frames else np.zeros(0, np.int64)
    gt_rank, num_gt_ids = _dense(all_gt)
    pr_rank, num_pr_ids = _dense(all_pr)
    gt_count = np.zeros((num_gt_ids, NUM_JOINTS))
    pr_count = np.zeros((num_pr_ids, NUM_JOINTS))
    tp = np.zeros((NUM_ALPHAS, NUM_JOINTS))
    fn = np.zeros((NUM_ALPHAS, NUM_JOINTS))
    fp = np.zeros((NUM_ALPHAS, NUM_JOINTS))
    events: list[tuple[np.ndarray, ...]] = []  # (joint, gt id, pred id, S) of each match, frame order
    ng_ids, np_ids = max(num_gt_ids, 1), max(num_pr_ids, 1)
    g0 = p0 = 0
    for frame in frames:
        gt_ids = gt_rank[g0 : g0 + frame.gt_ids.size]
        pr_ids = pr_rank[p0 : p0 + frame.pr_ids.size]
        g0, p0 = g0 + frame.gt_ids.size, p0 + frame.pr_ids.size
        gt_ok = (frame.gt_xy[:, :, 0] > 0) & (frame.gt_xy[:, :, 1] > 0)
        pr_ok = (frame.pr_xy[:, :, 0] > 0) & (frame.pr_xy[:, :, 1] > 0)
        gt_count[gt_ids] += gt_ok  # ids are unique within a frame
        pr_count[pr_ids] += pr_ok
        n_gt, n_pr = gt_ok.sum(axis=0), pr_ok.sum(axis=0)
        fn += n_gt
        fp += n_pr
        if gt_ids.size == 0 or pr_ids.size == 0:
            continue  # the empty-frame fix: only this frame's own keypoints are FN / FP
        sim = _similarity(frame.gt_xy, gt_ok, frame.gt_head, frame.pr_xy, pr_ok)
        positive = sim > 0
        # A joint whose positive pairs share no person: every optimal assignment holds them all
        # (pairs with S = 0 are never TPs), so the kit's Hungarian is needed only on the others.
        conflicted = (positive.sum(axis=1) > 1).any(axis=0) | (positive.sum(axis=0) > 1).any(axis=0)
        rows, cols, js = np.nonzero(positive & ~conflicted)
        events.append((js, gt_ids[rows], pr_ids[cols], sim[rows, cols, js]))
        for j in np.flatnonzero(conflicted):
            rows, cols = linear_sum_assignment(-sim[:, :, j])
            events.append((np.full(rows.size, j), gt_ids[rows], pr_ids[cols], sim[rows, cols, j]))
    if events:
        joint, gid, pid, s = (np.concatenate(parts) for parts in zip(*events))
    else:
        joint = gid = pid = np.zeros(0, np.intp)
        s = np.zeros(0)
    passes = np.searchsorted(ALPHAS - _EPS, s, side="right")  # alphas each match is a TP at
    # (joint, GT id, predicted id) pairs of the matches, and their entry counts.
    pairs, inverse = np.unique((joint.astype(np.int64) * ng_ids + gid) * np_ids + pid, return_inverse=True)
    inverse = inverse.reshape(-1)
    pj = pairs // (ng_ids * np_ids)
    ng = gt_count[(pairs // np_ids) % ng_ids, pj]
    nh = pr_count[pairs % np_ids, pj]
    # Fragments: runs of consecutive TPs of one GT id (and joint) with one predicted id; the
    # matches sorted by (joint, GT id), frame order kept.
    order = np.lexsort((gid, joint))
    track_sorted = (joint.astype(np.int64) * ng_ids + gid)[order]
    pid_sorted, pair_sorted, passes_sorted = pid[order], inverse[order], passes[order]
    shape = (NUM_ALPHAS, NUM_JOINTS)
    loca_sum, assa, assre, asspr, fraga = (np.zeros(shape) for _ in range(5))
    for a in range(NUM_ALPHAS):
        hit = passes > a
        tp[a] = np.bincount(joint[hit], minlength=NUM_JOINTS)
        loca_sum[a] = np.bincount(joint[hit], weights=s[hit], minlength=NUM_JOINTS)
        mc = np.bincount(inverse[hit], minlength=pairs.size).astype(np.float64)
        union = np.maximum(1.0, ng + nh - mc)
        assa[a] = np.bincount(pj, weights=mc * (mc / union), minlength=NUM_JOINTS)
        assre[a] = np.bincount(pj, weights=mc * (mc / np.maximum(1.0, ng)), minlength=NUM_JOINTS)
        asspr[a] = np.bincount(pj, weights=mc * (mc / np.maximum(1.0, nh)), minlength=NUM_JOINTS)
        keep = passes_sorted > a
        track, h = track_sorted[keep], pid_sorted[keep]
        new_run = np.ones(track.size, bool)
        new_run[1:] = (track[1:] != track[:-1]) | (h[1:] != h[:-1])
        run_len = np.bincount(np.cumsum(new_run) - 1).astype(np.float64)
        frag = np.bincount(pair_sorted[keep][new_run], weights=run_len * run_len, minlength=pairs.size)
        fraga[a] = np.bincount(pj, weights=frag / union, minlength=NUM_JOINTS)
    fn -= tp  # the frames' keypoints less their matches
    fp -= tp
    denom = np.maximum(1.0, tp)
    per_joint = {
        "assa": assa / denom, "assre": assre / denom, "asspr": asspr / denom, "fraga": fraga / denom,
        "loca": np.maximum(1e-10, loca_sum) / np.maximum(1e-10, tp),
    }

    def kit_columns(values: np.ndarray, how: str) -> np.ndarray:
        ordered = np.ascontiguousarray(values[:, KIT_ORDER])  # Total column: sum or mean, in kit order
        total = ordered.sum(axis=1) if how == "sum" else ordered.mean(axis=1)
        return np.concatenate([ordered, total[:, None]], axis=1)

    counts = {name: kit_columns(v, "sum") for name, v in (("tp", tp), ("fn", fn), ("fp", fp))}
    weighted = {name: kit_columns(v, "mean") * counts["tp"] for name, v in per_joint.items()}
    return Pt21HotaStats(**counts, **weighted)


# The kit's fields: arrays over alpha (printed as their mean), then the alpha-0 values.
FLOAT_ARRAY_FIELDS = ("HOTA", "DetA", "AssA", "FragA", "DetRe", "DetPr", "AssRe", "AssPr", "LocA", "RHOTA",
                      "FA-HOTA", "FA-RHOTA")
INTEGER_ARRAY_FIELDS = ("HOTA_TP", "HOTA_FN", "HOTA_FP")
FLOAT_FIELDS = ("HOTA(0)", "LocA(0)", "HOTALocA(0)")
INTEGER_FIELDS = ("HOTA_TP(0)", "HOTA_FN(0)", "HOTA_FP(0)")
# The order in which the kit prints its Summary table (its combined result's field order).
PRINT_ORDER = ("HOTA_TP(0)", "HOTA_FN(0)", "HOTA_FP(0)", "HOTA_TP", "HOTA_FN", "HOTA_FP", "AssRe", "AssPr", "AssA",
               "FragA", "LocA", "DetRe", "DetPr", "DetA", "HOTA", "RHOTA", "FA-HOTA", "FA-RHOTA", "HOTA(0)", "LocA(0)",
               "HOTALocA(0)")
# The order of the kit's summary file (pose_hota_results.txt), Total column only.
SUMMARY_ORDER = ("DetPr", "DetRe", "DetA", "AssPr", "AssRe", "AssA", "LocA", "FragA", "HOTA", "RHOTA",
                 "FA-HOTA", "FA-RHOTA", "LocA(0)", "HOTALocA(0)", "HOTA(0)", "HOTA_TP", "HOTA_FP", "HOTA_FN",
                 "HOTA_TP(0)", "HOTA_FP(0)", "HOTA_FN(0)")


def _kit_ratios(stats: Pt21HotaStats, part) -> dict[str, np.ndarray]:
    """The kit's ratio fields (AssA ... FA-RHOTA) of ``stats``' arrays indexed by ``part``:
    combined (every column) or one sequence's joints."""
    tp, fn, fp = stats.tp[part], stats.fn[part], stats.fp[part]
    res = {name: getattr(stats, key)[part] / np.maximum(1.0, tp) for name, key in
           (("AssA", "assa"), ("AssRe", "assre"), ("AssPr", "asspr"), ("FragA", "fraga"))}
    res["LocA"] = np.maximum(1e-10, stats.loca[part]) / np.maximum(1e-10, tp)
    res["DetRe"] = tp / np.maximum(1, tp + fn)
    res["DetPr"] = tp / np.maximum(1, tp + fp)
    res["DetA"] = tp / np.maximum(1, tp + fn + fp)
    res["HOTA"] = np.sqrt(res["DetA"] * res["AssA"])
    res["RHOTA"] = np.sqrt(res["DetRe"] * res["AssA"])
    res["FA-HOTA"] = np.sqrt(res["DetA"] * np.sqrt(res["AssA"] * res["FragA"]))
    res["FA-RHOTA"] = np.sqrt(res["DetRe"] * np.sqrt(res["AssA"] * res["FragA"]))
    return res


def pt21_hota_fields(stats: Pt21HotaStats) -> dict[str, np.ndarray]:
    """The kit's combined fields: (19, 16) arrays for the array fields, (16,) for the others."""
    tp, fn, fp = stats.tp, stats.fn, stats.fp
    res = _kit_ratios(stats, slice(None))
    res["HOTA_TP"], res["HOTA_FN"], res["HOTA_FP"] = tp, fn, fp
    res["HOTA(0)"], res["LocA(0)"] = res["HOTA"][0], res["LocA"][0]
    res["HOTALocA(0)"] = res["HOTA(0)"] * res["LocA(0)"]
    res["HOTA_TP(0)"], res["HOTA_FN(0)"], res["HOTA_FP(0)"] = tp[0], fn[0], fp[0]
    return res


# The order of the kit's per-sequence table (a sequence's result fields as the kit creates them).
SEQUENCE_ORDER = FLOAT_ARRAY_FIELDS + INTEGER_ARRAY_FIELDS + FLOAT_FIELDS + INTEGER_FIELDS


def pt21_sequence_row(stats: Pt21HotaStats) -> dict[str, float | int]:
    """One sequence's row of the kit's per-sequence table: its Total column *before* combining,
    which for every float field is the mean over the 15 joints of the per-joint values (DetA and
    HOTA included), counts summed; float fields in percent, array fields averaged over alphas."""
    tp, fn, fp = (getattr(stats, f)[:, :NUM_JOINTS] for f in ("tp", "fn", "fp"))
    res = _kit_ratios(stats, np.s_[:, :NUM_JOINTS])
    row: dict[str, float | int] = {}
    for name in SEQUENCE_ORDER:
        if name in FLOAT_ARRAY_FIELDS:
            row[name] = float(100.0 * np.mean(res[name].mean(axis=1)))
        elif name in INTEGER_ARRAY_FIELDS:
            counts = {"HOTA_TP": tp, "HOTA_FN": fn, "HOTA_FP": fp}[name]
            row[name] = int(np.mean(counts.sum(axis=1)))
        elif name == "HOTALocA(0)":
            row[name] = float(100.0 * np.mean(res["HOTA"][0] * res["LocA"][0]))
        elif name in FLOAT_FIELDS:
            row[name] = float(100.0 * np.mean(res[name.removesuffix("(0)")][0]))
        else:
            counts = {"HOTA_TP(0)": tp, "HOTA_FN(0)": fn, "HOTA_FP(0)": fp}[name]
            row[name] = int(counts[0].sum())
    return row


def format_pt21_sequences(rows: dict[str, dict[str, float | int]]) -> str:
    """The kit's per-sequence table (``print_table``, before its Summary): one row per sequence
    file, the Total column of each field."""

    def row(cells: Seq[str]) -> str:
        return f"{cells[0]:<25}" + "".join(f"{c:<15}" for c in cells[1:])

    lines = [row(["Sequence", *SEQUENCE_ORDER])]
    for name in sorted(rows):
        lines.append(row([f"{name}.json", *(_cell(rows[name][f]) for f in SEQUENCE_ORDER)]))
    return "\n".join(lines)


def pt21_hota_result(stats: Pt21HotaStats) -> dict[str, Any]:
    """The kit's Summary table as JSON: each field per joint (this project's joint names) and
    ``total``, in the kit's print order; float fields in percent (array fields: mean over the
    19 alphas), counts as the kit prints them (array counts: mean over alphas, truncated)."""
    fields = pt21_hota_fields(stats)
    internal = [JOINT_NAMES[j] for j in KIT_ORDER]
    out: dict[str, Any] = {}
    for name in PRINT_ORDER:
        values = fields[name]
        if name in FLOAT_ARRAY_FIELDS:  # the kit: 100 * np.mean(result[:, j]), column by column
            row = [float(100.0 * np.mean(values[:, c])) for c in range(NUM_COLUMNS)]
        elif name in INTEGER_ARRAY_FIELDS:  # truncated, as the kit's astype(int)
            row = [int(np.mean(values[:, c])) for c in range(NUM_COLUMNS)]
        elif name in FLOAT_FIELDS:
            row = [float(100.0 * v) for v in values]
        else:
            row = [int(v) for v in values]
        out[name] = {**dict(zip(internal, row[:NUM_JOINTS])), "total": row[NUM_JOINTS]}
    return out


def format_pt21_table(result: dict[str, Any]) -> str:
    """The kit's Summary block (``print_table``): one row per field, columns Nose .. RA, Total,
    values as the kit formats them ("{:1.5g}" of percentages, integers for counts)."""
    internal = [JOINT_NAMES[j] for j in KIT_ORDER] + ["total"]

    def row(label: str, cells: Seq[str]) -> str:
        return f"{label:<25}" + "".join(f"{c:<10}" for c in cells)

    lines = [row("\t", [*KIT_LABELS, "Total"]), row("\tMetric", [])]
    for name, values in result.items():
        lines.append(row(f"\t{name}", [_cell(values[k]) for k in internal]))
    return "\n".join(lines)


def _cell(v) -> str:
    return f"{v:d}" if isinstance(v, int) else f"{v:1.5g}"


def format_pt21_summary(result: dict[str, Any]) -> str:
    """The two lines of the kit's ``pose_hota_results.txt`` (Total column, LaTeX row syntax)."""
    header = " & ".join(["Summary", *(name.replace("_", "\\_") for name in SUMMARY_ORDER)])
    values = " & ".join(["", *(_cell(result[name]["total"]) for name in SUMMARY_ORDER)])
    return header + "\n" + values
