"""The PoseTrack 2017 reader's fast path: every point of a file converted column by column.

The precise reader in ``posetrack17`` walks each point with a dozen Python calls (1.17 million
``_scalar`` calls on 30 real sequences). Here the points of all persons are gathered by list
comprehensions into one list per field (``id``, ``x``, ``y``, ``score``, ``is_visible``), each
converted by one numpy call and checked vectorised. Anything unusual -- a missing field, a type
mix, a value out of range, a duplicate -- returns None, and the precise reader then names every
problem, so both paths accept exactly the same files and build the same arrays.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..joints import NUM_JOINTS

_NUMBER_TYPES = {int, float}


def _column(values: list, *, integer: bool = False) -> np.ndarray | None:
    """Official files wrap scalars in one-element lists (``[12.5]``); bare scalars are fine too,
    but not a mix. Booleans are refused: bare ones by type, ones inside lists by the file's byte
    scan, which sends such files to the precise reader (the caller only comes here without)."""
    if not values:
        return np.zeros(0, np.int64 if integer else np.float64)
    types = set(map(type, values))
    if types == {list}:
        try:
            array = np.array(values)
        except (ValueError, TypeError):
            return None
        if array.ndim != 2 or array.shape[1] != 1:
            return None
        array = array[:, 0]
    elif types <= _NUMBER_TYPES:
        array = np.array(values)
    else:
        return None
    if integer:
        return array.astype(np.int64) if array.dtype.kind in "iu" else None
    if array.dtype.kind not in "iuf":
        return None
    array = array.astype(np.float64, copy=False)
    return array if np.isfinite(array).all() else None


def _optional(values: list, *, flag: bool = False) -> tuple[np.ndarray, np.ndarray] | None:
    """(present mask, values of the present ones) of an optional field (None where absent)."""
    present = np.fromiter((v is not None for v in values), dtype=bool, count=len(values))
    given = values if present.all() else [v for v in values if v is not None]
    if flag:  # is_visible: only its truth value is read; numbers or booleans, wrapped or bare
        types = set(map(type, given))
        if types == {list}:
            if not all(len(v) == 1 for v in given):
                return None
            given = [v[0] for v in given]
            types = set(map(type, given))
        if not types <= {int, float, bool}:
            return None
        return present, np.fromiter((bool(v) for v in given), dtype=bool, count=len(given))
    column = _column(given)
    return None if column is None else (present, column)


def read_fast(annolist: list, is_gt: bool) -> dict[str, Any] | None:
    """The sequence's arrays, or None when anything is off (the precise reader explains)."""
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
                continue  # dropped, as poseval does
            points = annopoints[0].get("point")
            if type(points) is not list:
                continue
            kept.append((rect, points))
            kept_frame.append(f)
    n = len(kept)
    rects = [r for r, _ in kept]
    track = [r.get("track_id") for r in rects]
    given = np.fromiter((t is not None for t in track), dtype=bool, count=n)
    if is_gt and not given.all():
        return None
    ids = _column(track if given.all() else [t for t in track if t is not None], integer=True)
    if ids is None or (ids < 0).any():
        return None
    track_ids = np.full(n, -1, np.int64)  # predictions without tracking: -1
    track_ids[given] = ids
    person_frame = np.asarray(kept_frame, dtype=np.intp)
    tracked = given
    pairs = person_frame[tracked].astype(np.int64) * (1 << 32) + track_ids[tracked]
    if np.unique(pairs).size != pairs.size:
        return None  # a track id twice in a frame
    scores = _optional([r.get("score") for r in rects])
    if scores is None:
        return None
    person_scores = np.full(n, np.nan)
    person_scores[scores[0]] = scores[1]
    head_given = [all(k in r for k in ("x1", "y1", "x2", "y2")) for r in rects]
    heads = np.full((n, 4), np.nan)
    with_head = [r for r, g in zip(rects, head_given) if g]
    if with_head:
        columns = [_column([r[k] for r in with_head]) for k in ("x1", "y1", "x2", "y2")]
        if any(c is None for c in columns):
            return None
        heads[np.asarray(head_given)] = np.column_stack(columns)
    boxes = np.full((n, 4), np.nan)
    box_given = np.fromiter(("bbox" in r for r in rects), dtype=bool, count=n)
    if box_given.any():  # written by convert (the 2018 person box)
        values = [r["bbox"] for r, g in zip(rects, box_given) if g]
        if set(map(type, values)) != {list} or not all(len(v) == 4 for v in values):
            return None
        columns = [_column([v[k] for v in values]) for k in range(4)]
        if any(c is None for c in columns):
            return None
        xywh = np.column_stack(columns)
        boxes[box_given] = np.column_stack([xywh[:, :2], xywh[:, :2] + xywh[:, 2:]])
    counts = np.fromiter((len(p) for _, p in kept), dtype=np.intp, count=n)
    if is_gt:
        with_points = counts > 0
        size = np.hypot(heads[:, 2] - heads[:, 0], heads[:, 3] - heads[:, 1])
        if not (size[with_points] > 0).all():  # NaN (no head) fails too
            return None
    points = [p for _, ps in kept for p in ps]
    if set(map(type, points)) - {dict}:
        return None
    try:
        joint = _column([p["id"] for p in points], integer=True)
        x = _column([p["x"] for p in points])
        y = _column([p["y"] for p in points])
    except KeyError:
        return None
    if joint is None or x is None or y is None or ((joint < 0) | (joint >= NUM_JOINTS)).any():
        return None
    owner = np.repeat(np.arange(n), counts)
    slot = owner * NUM_JOINTS + joint
    if np.unique(slot).size != slot.size:
        return None  # a joint twice in one person
    point_scores = _optional([p.get("score") for p in points])
    visible = _optional([p.get("is_visible") for p in points], flag=True)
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
        "heads": heads, "boxes": boxes,
        "keypoints": keypoints.reshape(n, NUM_JOINTS, 2), "visibility": vis.reshape(n, NUM_JOINTS),
        "joint_scores": joint_scores.reshape(n, NUM_JOINTS), "any_hidden": bool(hidden.any()),
    }
