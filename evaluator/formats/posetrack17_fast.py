"""The PoseTrack 2017 reader's fast path: every field of a file converted column by column.

The precise reader in ``posetrack17`` walks each point with a dozen Python calls (1.17 million
``_scalar`` calls on 30 real sequences). Here each field of all points (``id``, ``x``, ``y``,
``score``, ``is_visible``) -- and of all persons -- is gathered by one C-level ``map``, unwrapped
from its one-element lists by another, type-checked exactly (``set(map(type, ...))``: a boolean is
not a number here either, wrapped or bare) and converted by one numpy call, then checked
vectorised. Anything unusual -- a missing field, a type mix, a value out of range, a duplicate --
returns None, and the precise reader then names every problem, so both paths accept exactly the
same files and build the same arrays (``tests/test_posetrack17_fast.py`` compares them).
"""

from __future__ import annotations

from itertools import compress, repeat
from operator import is_not, itemgetter
from typing import Any

import numpy as np

from ..joints import NUM_JOINTS

_INTEGER = frozenset({int})
_NUMBER = frozenset({int, float})
_FLAG = frozenset({int, float, bool})  # is_visible: only its truth value is read
_HEAD = ("x1", "y1", "x2", "y2")


def _unwrapped(values: list) -> list | None:
    """The scalars of one field over many items: each value's element when every value is a
    one-element list (as in the official files), the values as they are when none is a list;
    None for a mix or a list of another length (the precise reader unwraps one value at a time,
    so a mix is only slower, never read differently)."""
    types = set(map(type, values))
    if types == {list}:
        try:
            return [scalar for [scalar] in values]  # one C-level unpacking per value
        except ValueError:  # a list of another length
            return None
    return None if list in types else values


def _column(values: list, allowed: frozenset, *, wrapped: bool = True) -> np.ndarray | None:
    """One field as an int64 (``allowed`` is integers only), bool (flags) or finite float64 array,
    or None when any value is of another type (or shape, with ``wrapped``)."""
    scalars = _unwrapped(values) if wrapped else values
    if scalars is None or not set(map(type, scalars)) <= allowed:
        return None
    try:
        if allowed is _INTEGER:
            return np.array(scalars, dtype=np.int64)
        if allowed is _FLAG:
            return np.array(scalars, dtype=bool)
        array = np.array(scalars, dtype=np.float64)
    except (OverflowError, ValueError, TypeError):
        return None
    return array if np.isfinite(array).all() else None


def _field(items: list, key: str) -> list:
    return list(map(dict.get, items, repeat(key)))


def _optional(values: list, allowed: frozenset) -> tuple[np.ndarray, np.ndarray] | None:
    """(present mask, values of the present ones) of an optional field (absent or null: not
    present, as the precise reader's ``_scalar(..., None)`` reads it)."""
    if None not in values:
        column = _column(values, allowed)
        return None if column is None else (np.ones(len(values), bool), column)
    present = np.fromiter(map(is_not, values, repeat(None)), dtype=bool, count=len(values))
    column = _column(list(compress(values, present)), allowed)
    return None if column is None else (present, column)


def _frames(annolist: list) -> tuple[list, list, list, list, list] | None:
    """Per frame: file name, labeled flag, whether it has ignore regions; and the kept persons
    (rectangles with a point list; the others are dropped, as poseval does) with their frame."""
    file_names, labeled, region_frames, kept, kept_frame = [], [], [], [], []
    for f, frame in enumerate(annolist):
        if type(frame) is not dict:
            return None
        image = frame.get("image")
        image = image[0] if type(image) is list and image else image
        name = image.get("name") if type(image) is dict else None
        if type(name) is not str:
            return None
        file_names.append(name)
        rects = frame.get("annorect", [])
        if type(rects) is not list:
            return None
        flag = frame.get("is_labeled")
        if type(flag) is list and len(flag) == 1:
            flag = flag[0]
        labeled.append(bool(flag) if flag is not None else len(rects) > 0)
        if frame.get("ignore_regions") is not None:
            region_frames.append(f)
        for rect in rects:
            if type(rect) is not dict:
                return None
            annopoints = rect.get("annopoints")
            if type(annopoints) is not list or not annopoints or type(annopoints[0]) is not dict:
                continue
            if type(annopoints[0].get("point")) is list:
                kept.append(rect)
                kept_frame.append(f)
    return file_names, labeled, region_frames, kept, kept_frame


def _track_ids(rects: list, person_frame: np.ndarray, is_gt: bool) -> np.ndarray | None:
    """Non-negative integers, unique within a frame; -1 for an untracked prediction."""
    track = _field(rects, "track_id")
    given = _optional(track, _INTEGER)
    if given is None or (is_gt and not given[0].all()) or (given[1] < 0).any():
        return None
    track_ids = np.full(len(rects), -1, np.int64)
    track_ids[given[0]] = given[1]
    frames, ids = person_frame[given[0]], given[1]
    order = np.lexsort((ids, frames))
    if ((np.diff(frames[order]) == 0) & (np.diff(ids[order]) == 0)).any():
        return None  # a track id twice in a frame
    return track_ids


def _boxes(rects: list) -> tuple[np.ndarray, np.ndarray] | None:
    """Head boxes (x1, y1, x2, y2; NaN unless all four are numbers) and person boxes
    (``bbox: [x, y, w, h]`` as corners, written by convert: bare numbers; NaN when absent)."""
    n = len(rects)
    heads = np.full((n, 4), np.nan)
    head_given = np.fromiter((all(k in r for k in _HEAD) for r in rects), dtype=bool, count=n)
    if head_given.any():
        with_head = list(compress(rects, head_given))
        head_columns = [_column(_field(with_head, k), _NUMBER) for k in _HEAD]
        columns = [c for c in head_columns if c is not None]
        if len(columns) < 4:
            return None
        heads[head_given] = np.column_stack(columns)
    boxes = np.full((n, 4), np.nan)
    values = _field(rects, "bbox")
    if values.count(None) < n:
        box_given = np.fromiter(map(is_not, values, repeat(None)), dtype=bool, count=n)
        values = list(compress(values, box_given))
        if set(map(type, values)) != {list} or set(map(len, values)) != {4}:
            return None
        box_columns = [_column(list(map(itemgetter(k), values)), _NUMBER, wrapped=False) for k in range(4)]
        columns = [c for c in box_columns if c is not None]
        if len(columns) < 4:
            return None
        xywh = np.column_stack(columns)
        boxes[box_given] = np.column_stack([xywh[:, :2], xywh[:, :2] + xywh[:, 2:]])
    return heads, boxes


def read_fast(annolist: list, is_gt: bool) -> dict[str, Any] | None:
    """The sequence's arrays, or None when anything is off (the precise reader explains)."""
    frames = _frames(annolist)
    if frames is None:
        return None
    file_names, labeled, region_frames, rects, kept_frame = frames
    n = len(rects)
    person_frame = np.asarray(kept_frame, dtype=np.intp)
    track_ids = _track_ids(rects, person_frame, is_gt)
    scores = _optional(_field(rects, "score"), _NUMBER)
    boxes = _boxes(rects)
    if track_ids is None or scores is None or boxes is None:
        return None
    person_scores = np.full(n, np.nan)
    person_scores[scores[0]] = scores[1]
    heads, person_boxes = boxes
    point_lists = [r["annopoints"][0]["point"] for r in rects]
    counts = np.fromiter(map(len, point_lists), dtype=np.intp, count=n)
    if is_gt:
        size = np.hypot(heads[:, 2] - heads[:, 0], heads[:, 3] - heads[:, 1])
        if not (size[counts > 0] > 0).all():  # NaN (no head) fails too
            return None
    points = [p for ps in point_lists for p in ps]
    if points and set(map(type, points)) != {dict}:
        return None
    try:
        joint, x, y = (_column(list(map(itemgetter(k), points)), allowed)
                       for k, allowed in (("id", _INTEGER), ("x", _NUMBER), ("y", _NUMBER)))
    except KeyError:
        return None
    if joint is None or x is None or y is None or ((joint < 0) | (joint >= NUM_JOINTS)).any():
        return None
    slot = np.repeat(np.arange(n), counts) * NUM_JOINTS + joint
    if slot.size and np.bincount(slot).max() > 1:
        return None  # a joint twice in one person
    point_scores = _optional(_field(points, "score"), _NUMBER)
    visible = _optional(_field(points, "is_visible"), _FLAG)
    if point_scores is None or visible is None:
        return None
    keypoints = np.full((n * NUM_JOINTS, 2), np.nan)
    keypoints[slot, 0], keypoints[slot, 1] = x, y
    joint_scores = np.full(n * NUM_JOINTS, np.nan)
    joint_scores[slot[point_scores[0]]] = point_scores[1]
    hidden = np.zeros(slot.size, bool)
    hidden[visible[0]] = ~visible[1]
    vis = np.zeros(n * NUM_JOINTS, np.int8)
    vis[slot] = np.where(hidden, 1, 2)
    return {
        "file_names": file_names, "labeled": labeled, "region_frames": region_frames,
        "person_frame": person_frame, "track_ids": track_ids, "person_scores": person_scores,
        "heads": heads, "boxes": person_boxes,
        "keypoints": keypoints.reshape(n, NUM_JOINTS, 2), "visibility": vis.reshape(n, NUM_JOINTS),
        "joint_scores": joint_scores.reshape(n, NUM_JOINTS), "any_hidden": bool(hidden.any()),
    }
