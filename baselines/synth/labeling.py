"""PoseTrack's labeling pattern: which frames, which people and which joints are annotated.

- Frames: train sequences label 30 consecutive frames in the middle; val and test sequences
  label every 4th frame (from a random offset 0..3).
- People: a foreground person is annotated in a labeled frame when at least
  :data:`MIN_JOINTS_IN_IMAGE` of its joints are inside the image and its head is at least
  :data:`MIN_HEAD_SIZE` px long. Crowd members and visible people below that size are never
  annotated; ignore regions cover them instead.
- Joints: 2 visible, 1 occluded (depth order), 0 unannotated when outside the image (truncation).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from evaluator.model import ABSENT, OCCLUDED, VISIBLE

from .scene import Scene

DENSE_TRAIN_FRAMES = 30
SPARSE_STEP = 4
MIN_JOINTS_IN_IMAGE = 2
MIN_HEAD_SIZE = 10.0  # px
IGNORE_PADDING = 0.4  # head sizes added around an ignored person's joints


def labeled_frames(num_frames: int, split: str, rng: np.random.Generator) -> np.ndarray:
    """(F,) bool: the frames that carry annotations."""
    labeled = np.zeros(num_frames, dtype=bool)
    if split == "train":
        n = min(DENSE_TRAIN_FRAMES, num_frames)
        start = (num_frames - n) // 2
        labeled[start : start + n] = True
    elif split in ("val", "test"):
        labeled[int(rng.integers(SPARSE_STEP)) :: SPARSE_STEP] = True
    else:
        raise ValueError(f"unknown split {split!r}; expected 'train', 'val' or 'test'")
    return labeled


def visibility_codes(scene: Scene) -> np.ndarray:
    """(F, P, 15) int8: VISIBLE, OCCLUDED, or ABSENT outside the image."""
    inside = scene.in_image()
    codes = np.where(scene.occluded, OCCLUDED, VISIBLE).astype(np.int8)
    codes[~inside] = ABSENT
    return codes


def annotated_persons(scene: Scene, labeled: np.ndarray) -> np.ndarray:
    """(F, P) bool: person annotated in that frame."""
    inside = scene.in_image()
    with np.errstate(invalid="ignore"):
        big_enough = scene.head_size >= MIN_HEAD_SIZE
    return (
        labeled[:, None]
        & scene.present
        & (scene.crowd_group < 0)[None, :]
        & (inside.sum(-1) >= MIN_JOINTS_IN_IMAGE)
        & big_enough
    )


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull of (K, 2) points; the bounding box when degenerate."""
    try:
        return points[ConvexHull(points).vertices]
    except QhullError:
        lo, hi = points.min(0), points.max(0)
        return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])


def ignore_regions(scene: Scene, labeled: np.ndarray, annotated: np.ndarray) -> tuple[tuple[np.ndarray, ...], ...]:
    """Per frame, polygons around visible but unannotated people (one per crowd, one per person).

    Each polygon is the convex hull of the padded joint boxes, clipped to the image.
    """
    width, height = scene.image_size
    inside = scene.in_image()
    visible_unannotated = scene.present & (inside.sum(-1) >= MIN_JOINTS_IN_IMAGE) & ~annotated
    regions: list[tuple[np.ndarray, ...]] = []
    for f in range(scene.num_frames):
        if not labeled[f]:
            regions.append(())
            continue
        people = np.flatnonzero(visible_unannotated[f])
        groups: dict[int, list[int]] = {}
        for p in people:
            key = int(scene.crowd_group[p]) if scene.crowd_group[p] >= 0 else -1 - int(p)
            groups.setdefault(key, []).append(int(p))
        polygons = []
        for key in sorted(groups):
            members = groups[key]
            pts = scene.joints[f, members]  # (m, 15, 2)
            pad = (IGNORE_PADDING * scene.head_size[f, members])[:, None]
            lo = np.nanmin(pts, axis=1) - pad
            hi = np.nanmax(pts, axis=1) + pad
            corners = np.concatenate(
                [lo, hi, np.stack([lo[:, 0], hi[:, 1]], -1), np.stack([hi[:, 0], lo[:, 1]], -1)]
            )
            corners = np.clip(corners, [0, 0], [width - 1, height - 1])
            hull = _convex_hull(np.round(corners, 1))
            if len(hull) >= 3 and np.ptp(hull[:, 0]) > 0 and np.ptp(hull[:, 1]) > 0:
                polygons.append(hull)
        regions.append(tuple(polygons))
    return tuple(regions)
