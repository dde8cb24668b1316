"""Vectorised geometry used by the protocols: head sizes, distances, polygon interiors."""

from __future__ import annotations

import numpy as np


def head_sizes(head_boxes: np.ndarray) -> np.ndarray:
    """h = 0.6 * ||(x2, y2) - (x1, y1)||, the PCKh reference length (boxes as x1, y1, x2, y2)."""
    w = head_boxes[:, 2] - head_boxes[:, 0]
    h = head_boxes[:, 3] - head_boxes[:, 1]
    return 0.6 * np.sqrt(w * w + h * h)


def strictly_inside(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Whether each point lies strictly inside the polygon (boundary excluded, even-odd rule).

    Matches shapely's ``Polygon.contains`` (poseval's ignore-region test) on simple polygons.
    points: (N, 2); polygon: (K, 2), open or closed ring. NaN points are never inside.
    """
    n = points.shape[0]
    if polygon.shape[0] < 3 or n == 0:
        return np.zeros(n, dtype=bool)
    x = points[:, 0:1]
    y = points[:, 1:2]
    x1, y1 = polygon[:, 0][None, :], polygon[:, 1][None, :]
    x2, y2 = np.roll(polygon[:, 0], -1)[None, :], np.roll(polygon[:, 1], -1)[None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        straddles = (y1 > y) != (y2 > y)
        x_cross = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
        crossings = straddles & (x < x_cross)
        inside = (np.count_nonzero(crossings, axis=1) % 2) == 1
        # Points on an edge are not in the interior.
        cross = (x2 - x1) * (y - y1) - (y2 - y1) * (x - x1)
        on_segment = (
            (cross == 0)
            & (np.minimum(x1, x2) <= x) & (x <= np.maximum(x1, x2))
            & (np.minimum(y1, y2) <= y) & (y <= np.maximum(y1, y2))
        )
    return inside & ~on_segment.any(axis=1) & ~np.isnan(points).any(axis=1)
