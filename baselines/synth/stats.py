"""Dataset statistics in the style of PoseTrack's paper tables, for any GT collection.

Per split, over labeled frames:

- people per frame: annotated persons per labeled frame (mean, median, max, histogram);
- track lengths: labeled frames per track id (mean, median, max);
- head-box sizes: ``0.6 * diagonal`` of each annotated head box (the PCKh scale), px;
- occlusion rate: occluded (v == 1) / annotated (v > 0) joints;
- truncation rate: unannotated (v == 0) joints / all joints of annotated persons;
- ignore regions per labeled frame; sequences, frames, labeled frames, tracks.

When evidence is given, its summary too: candidates and boxes per frame, correspondences per
candidate.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evaluator.model import ABSENT, OCCLUDED, Collection

from ..evidence import Evidence


def _summary(values: np.ndarray) -> dict[str, float | None]:
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        return {"mean": None, "median": None, "min": None, "max": None}
    return {
        "mean": float(values.mean()),
        "median": float(np.median(values)),
        "min": float(values.min()),
        "max": float(values.max()),
    }


def collection_arrays(collection: Collection) -> dict[str, np.ndarray]:
    """The per-frame, per-track and per-person arrays the statistics are computed from."""
    people_per_frame, track_lengths, head_sizes, regions = [], [], [], []
    visibility = []
    frames = labeled = 0
    for seq in collection.values():
        frames += seq.num_frames
        labeled_idx = np.flatnonzero(seq.is_labeled)
        labeled += labeled_idx.size
        counts = np.bincount(seq.person_frame, minlength=seq.num_frames)
        people_per_frame.append(counts[labeled_idx])
        regions.append(np.array([len(seq.ignore_regions[f]) for f in labeled_idx], dtype=np.int64))
        if seq.num_persons:
            _, lengths = np.unique(seq.track_ids, return_counts=True)
            track_lengths.append(lengths)
            boxes = seq.head_boxes
            head_sizes.append(0.6 * np.hypot(boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]))
            visibility.append(seq.visibility.reshape(-1))
    cat = lambda parts, dtype: np.concatenate(parts) if parts else np.zeros(0, dtype)  # noqa: E731
    return {
        "people_per_frame": cat(people_per_frame, np.int64),
        "track_lengths": cat(track_lengths, np.int64),
        "head_sizes": cat(head_sizes, np.float64),
        "ignore_regions_per_frame": cat(regions, np.int64),
        "visibility": cat(visibility, np.int8),
        "frames": np.array(frames),
        "labeled_frames": np.array(labeled),
    }


def collection_stats(collection: Collection) -> dict:
    arrays = collection_arrays(collection)
    vis = arrays["visibility"]
    annotated = int((vis != ABSENT).sum())
    people = arrays["people_per_frame"]
    return {
        "sequences": len(collection),
        "frames": int(arrays["frames"]),
        "labeled_frames": int(arrays["labeled_frames"]),
        "persons": int(people.sum()),
        "tracks": int(arrays["track_lengths"].size),
        "people_per_frame": {**_summary(people), "histogram": np.bincount(people).tolist() if people.size else []},
        "track_length_labeled_frames": _summary(arrays["track_lengths"]),
        "head_size_px": {
            **_summary(arrays["head_sizes"]),
            "percentiles_10_50_90": np.percentile(arrays["head_sizes"], [10, 50, 90]).tolist() if arrays["head_sizes"].size else None,
        },
        "occlusion_rate": float((vis == OCCLUDED).sum() / annotated) if annotated else None,
        "truncation_rate": float((vis == ABSENT).sum() / vis.size) if vis.size else None,
        "ignore_regions_per_labeled_frame": _summary(arrays["ignore_regions_per_frame"])["mean"],
    }


def evidence_stats(evidence: list[Evidence]) -> dict:
    frames = sum(e.num_frames for e in evidence)
    cands = sum(int(e.cand_frame.size) for e in evidence)
    boxes = sum(int(e.box_frame.size) for e in evidence)
    corr = sum(int(e.corr_a.size) for e in evidence)
    return {
        "candidates_per_frame": cands / frames if frames else None,
        "boxes_per_frame": boxes / frames if frames else None,
        "correspondences_per_candidate": corr / cands if cands else None,
    }


def write_stats_figure(per_split: dict[str, dict[str, np.ndarray]], path: Path) -> None:
    """A 2 x 2 figure: people per frame, track lengths, head sizes, visibility, one colour per split."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    for split, arrays in per_split.items():
        people = arrays["people_per_frame"]
        if people.size:
            axes[0, 0].hist(people, bins=np.arange(people.max() + 2) - 0.5, alpha=0.5, label=split, density=True)
        if arrays["track_lengths"].size:
            axes[0, 1].hist(arrays["track_lengths"], bins=20, alpha=0.5, label=split, density=True)
        if arrays["head_sizes"].size:
            axes[1, 0].hist(arrays["head_sizes"], bins=30, alpha=0.5, label=split, density=True)
        vis = arrays["visibility"]
        if vis.size:
            axes[1, 1].bar(
                np.arange(3) + 0.25 * list(per_split).index(split),
                np.bincount(vis, minlength=3)[:3] / vis.size, width=0.25, label=split,
            )
    axes[0, 0].set(title="annotated people per labeled frame", xlabel="people")
    axes[0, 1].set(title="track length", xlabel="labeled frames")
    axes[1, 0].set(title="head size (0.6 x head-box diagonal)", xlabel="px")
    axes[1, 1].set(title="joint visibility", xticks=np.arange(3) + 0.25, xticklabels=["unannotated", "occluded", "visible"])
    for ax in axes.flat:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=80, metadata={"Software": None})
    plt.close(fig)
