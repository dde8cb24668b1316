"""The ``annotations`` of a PoseTrack 2018 file: the fast path (every person as arrays with a few
C-speed numpy calls, or None when anything is off) and the slow path that then walks every
annotation to name each problem (file, JSON path, found, expected)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .jsonio import describe, is_int, is_number, numeric_matrix
from .problems import FileProblems


def _box_array(values: list, n: int) -> np.ndarray | None:
    """[x, y, w, h] lists (or None) -> (n, 4) x1, y1, x2, y2 with NaN where absent."""
    out = np.full((n, 4), np.nan)
    present = [i for i, v in enumerate(values) if v is not None]
    if present:
        boxes = numeric_matrix([values[i] for i in present], 4)
        if boxes is None:
            return None
        out[present, 0:2] = boxes[:, 0:2]
        out[present, 2:4] = boxes[:, 0:2] + boxes[:, 2:4]
    return out


def fast_annotations(annotations: list, index_of_image: dict, num_kp: int, is_gt: bool):
    """All annotations as arrays, or None when anything is off (then the slow path explains)."""
    n = len(annotations)
    try:
        image_list = [a["image_id"] for a in annotations]
        frame_of = np.fromiter((index_of_image[i] for i in image_list), dtype=np.intp, count=n)
        raw_kp = numeric_matrix([a["keypoints"] for a in annotations], 3 * num_kp)
        track_list = [a.get("track_id") for a in annotations]
        score_lists = [a.get("scores") for a in annotations]
        person_list = [a.get("score") for a in annotations]
        heads = _box_array([a.get("bbox_head") for a in annotations], n)
        boxes = _box_array([a.get("bbox") for a in annotations], n)
    except (KeyError, TypeError, AttributeError):
        return None
    if raw_kp is None or heads is None or boxes is None:
        return None
    # true == 1 in Python and numpy: a boolean id would pass as 1 (issue 20.6). Object values, so
    # the byte scan for array booleans does not see them; one C-level pass over the types does.
    if bool in set(map(type, image_list)) or bool in set(map(type, track_list)):
        return None
    if any(t is None for t in track_list):
        if is_gt or not all(t is None for t in track_list):
            return None
        track_ids = np.full(n, -1, dtype=np.int64)  # predictions without tracking
    else:
        try:
            track_ids = np.array(track_list) if n else np.zeros(0, np.int64)
        except (ValueError, TypeError):
            return None  # e.g. lists among the ids; the slow path names them
        if track_ids.ndim != 1 or track_ids.dtype.kind not in "iu" or (track_ids < 0).any():
            return None
        track_ids = track_ids.astype(np.int64)
        pairs = frame_of.astype(np.int64) * (1 << 32) + track_ids
        if np.unique(pairs).size != n:
            return None  # duplicate track ids in a frame
    # Scores: a list of num_kp numbers per person (null: no score for that keypoint), or missing /
    # empty (no scores for that person); what has no score gets the protocol's fallback, as in
    # poseval, which reads a person's empty list the same way.
    given = [i for i, s in enumerate(score_lists) if s] if not is_gt else []
    raw_scores = None
    if given:
        rows = [score_lists[i] for i in given]
        values = numeric_matrix(rows, num_kp)
        if values is None:
            values = _scores_with_nulls(rows, num_kp)
            if values is None:
                return None
        raw_scores = values if len(given) == n else np.full((n, num_kp), np.nan)
        raw_scores[given] = values
    if is_gt and heads.shape[0] and np.isnan(heads).any(axis=1).any():
        return None
    person_scores = np.full(n, np.nan)
    present = [i for i, s in enumerate(person_list) if s is not None]
    if present:
        person_values = [person_list[i] for i in present]
        if not all(is_number(v) for v in person_values):
            return None
        person_scores[present] = person_values
    return frame_of, raw_kp, track_ids, raw_scores, person_scores, heads, boxes


def _scores_with_nulls(rows: list, width: int) -> np.ndarray | None:
    """Score lists holding ``null`` (no score for that keypoint) as floats with NaN, or None when
    anything else is off. Only files with such nulls get here (``convert`` writes them for a
    PoseTrack 2017 person whose points are partly scored)."""
    out = np.full((len(rows), width), np.nan)
    for i, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != width or not all(v is None or is_number(v) for v in row):
            return None
        out[i] = [np.nan if v is None else v for v in row]
    return out


def _check_numbers(value: Any, length: int, path: str, what: str, problems: FileProblems, *,
                   nulls: bool = False) -> None:
    if not isinstance(value, list) or len(value) != length:
        problems.error(path, describe(value), f"a list of {length} numbers ({what})")
        return
    for j, v in enumerate(value):
        if nulls and v is None:
            continue
        if not is_number(v):
            problems.error(f"{path}[{j}]", describe(v), "a number")
        elif not np.isfinite(v):
            problems.error(f"{path}[{j}]", f"the non-finite number {v!r}", "a finite number")


def slow_annotation_problems(annotations, index_of_image, num_kp, is_gt, problems: FileProblems) -> None:
    """Walk every annotation and record each problem precisely."""
    seen: dict[tuple[Any, Any], int] = {}
    with_ids = without_ids = 0
    first_without = None
    for k, ann in enumerate(annotations):
        where = f"annotations[{k}]"
        if not isinstance(ann, dict):
            problems.error(where, describe(ann), "a person annotation object")
            continue
        image_id = ann.get("image_id")
        if not is_int(image_id) or image_id not in index_of_image:
            problems.error(
                f"{where}.image_id", describe(image_id) if "image_id" in ann else "no image_id",
                "the id of an image listed in 'images'",
            )
        if "keypoints" not in ann:
            problems.error(f"{where}.keypoints", "no keypoints", f"a list of {3 * num_kp} numbers ({num_kp} x [x, y, v])")
        else:
            _check_numbers(ann["keypoints"], 3 * num_kp, f"{where}.keypoints", f"{num_kp} x [x, y, v]", problems)
        track_id = ann.get("track_id")
        if track_id is None:
            without_ids += 1
            first_without = k if first_without is None else first_without
            if is_gt:
                problems.error(f"{where}.track_id", "no track_id", "a non-negative integer track id")
        elif not is_int(track_id) or track_id < 0:
            problems.error(f"{where}.track_id", describe(track_id), "a non-negative integer track id")
        elif is_int(image_id):
            with_ids += 1
            key = (image_id, track_id)
            if key in seen:
                problems.error(
                    f"{where}.track_id",
                    f"track id {track_id} again in image {image_id} (also annotations[{seen[key]}])",
                    "unique track ids within a frame",
                )
            else:
                seen[key] = k
        scores = ann.get("scores")
        if scores is not None and scores != []:
            _check_numbers(scores, num_kp, f"{where}.scores", "one confidence per keypoint, or null", problems,
                           nulls=True)
        score = ann.get("score")
        if score is not None and (not is_number(score) or not np.isfinite(score)):
            problems.error(f"{where}.score", describe(score), "a finite number (person confidence)")
        head = ann.get("bbox_head")
        if head is None:
            if is_gt:
                problems.error(f"{where}.bbox_head", "no bbox_head", "a head box [x, y, w, h] (it sets the PCKh scale)")
        else:
            _check_numbers(head, 4, f"{where}.bbox_head", "[x, y, w, h]", problems)
        box = ann.get("bbox")
        if box is not None:
            _check_numbers(box, 4, f"{where}.bbox", "[x, y, w, h]", problems)
    if not is_gt and with_ids and without_ids:
        problems.error(
            f"annotations[{first_without}].track_id",
            f"{'null' if 'track_id' in annotations[first_without] else 'no track_id'} "
            f"({without_ids} person(s) without track_id among {with_ids} with one; the first is listed)",
            "a track_id on every person (or on none, for pose estimation only)",
        )
