"""All same-frame pairs of a set of detections: the spatial pairs of the pairwise models' training
(:mod:`baselines.pairwise_labels`) and of the spatio-temporal graph (:mod:`baselines.stgraph`)."""

from __future__ import annotations

import numpy as np


def same_frame_pairs(ids: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (ids[a], ids[b]), a < b, of entries with the same frame; ``frames`` (of each id) is
    sorted. Frame by frame in ascending order, each frame's pairs in ``np.triu_indices`` order."""
    starts = np.flatnonzero(np.r_[True, frames[1:] != frames[:-1]]) if frames.size else np.zeros(0, np.intp)
    ends = np.r_[starts[1:], ids.size]
    first, second = [], []
    for s, e in zip(starts, ends):  # one step per frame; the pairs of a frame are vectorised
        a, b = np.triu_indices(e - s, k=1)
        first.append(ids[s + a])
        second.append(ids[s + b])
    if not first:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    return np.concatenate(first), np.concatenate(second)
