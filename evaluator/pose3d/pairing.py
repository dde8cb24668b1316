"""Pairing 3D GT and predictions: every GT row (a person of a frame, a hand of a frame) with the
prediction row of the same key, and a problem for every gap (missing sequences and rows are
errors, extra ones warnings)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from evaluator.errors import Report

if TYPE_CHECKING:
    from .formats import BodySequence, HandSequence


def _pair_keys(gt_keys: list[tuple], pred_keys: list[tuple]) -> np.ndarray:
    """For each GT key, the index of the equal prediction key, or -1."""
    index = {k: i for i, k in enumerate(pred_keys)}
    return np.array([index.get(k, -1) for k in gt_keys], dtype=np.intp)


def pair_sequences(gt: dict, pred: dict, key_of, what: str, pred_root: str, report: Report,
                   unreadable: frozenset[str] = frozenset()) -> dict[str, np.ndarray]:
    """Per GT sequence, the prediction row of every GT row (by ``key_of(seq)``); problems for gaps.

    Missing sequences and missing rows are errors; extra prediction sequences and rows are
    warnings (they are ignored). Sequences in ``unreadable`` (their file already has an error)
    are skipped without a second "no prediction file" error.
    """
    pairs: dict[str, np.ndarray] = {}
    for name, g in gt.items():
        p = pred.get(name)
        if p is None and name in unreadable:
            continue
        if p is None:
            report.error(f"{pred_root}/{name}.json", "", "no prediction file", f"predictions for GT sequence {name!r}")
            continue
        gt_keys, pred_keys = key_of(g), key_of(p)
        rows = _pair_keys(gt_keys, pred_keys)
        for i in np.flatnonzero(rows < 0):
            report.error(p.source, "frames", f"no {what} for frame {gt_keys[i][0]}, {gt_keys[i][1]}",
                         f"a prediction for every GT {what}")
        extra = len(pred_keys) - int((rows >= 0).sum())
        if extra:
            report.warning(p.source, "frames", f"{extra} {what}(s) that are not in the GT",
                           "only GT entries (extra ones are ignored)")
        pairs[name] = rows
    for name in pred.keys() - gt.keys():
        report.warning(pred[name].source, "", "a sequence that is not in the GT", "GT sequence names (ignored)")
    return pairs


def body_keys(seq: BodySequence) -> list[tuple]:
    return [(int(f), f"track {int(t)}") for f, t in zip(seq.frame_ids, seq.track_ids)]


def hand_keys(seq: HandSequence) -> list[tuple]:
    return [(int(f), f"{s} hand") for f, s in zip(seq.frame_ids, seq.sides)]
