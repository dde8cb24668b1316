"""COCO keypoint files: GT (``images``, ``annotations``, ``categories``) and results (a list).

Strict readers: every problem is collected with file, JSON path, what was found and what was
expected; the caller raises them together. Semantics follow pycocotools where it defines them:

* GT ``num_keypoints`` decides whether a person is ignored (0 => ignored); when a file omits it,
  it is the number of keypoints with v > 0. ``iscrowd`` defaults to 0. ``area`` and ``bbox`` are
  required (OKS scale, and the box rule for GT persons without keypoints).
* Results: ``image_id`` must be an image of the GT (pycocotools' loadRes asserts the same);
  detection area is the ``bbox`` area when the first result carries a non-empty ``bbox`` (then
  every result must), else the extent of the keypoints, exactly as loadRes chooses.
* An empty results list is valid (every AP is 0); pycocotools cannot load one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import Report
from ..metrics.oks import KeypointDetections, KeypointGroundTruth
from .jsonio import FAILED, describe, is_int, is_number, numeric_matrix, read_json_scanned

COCO_NUM_KEYPOINTS = 17


def _finite_numbers(value: Any, length: int) -> bool:
    return (
        isinstance(value, list)
        and len(value) == length
        and all(is_number(v) and np.isfinite(v) for v in value)
    )


def _keypoint_matrix(rows: list, width: int, file: str, paths: list[str], report: Report,
                     exact: bool = True) -> np.ndarray:
    """``exact``: the file may hold a boolean array element (numpy reads true as 1.0), so every
    row is also checked item by item."""
    matrix = numeric_matrix(rows, width)
    if matrix is not None and np.isfinite(matrix).all() and not (exact and not all(_finite_numbers(r, width) for r in rows)):
        return matrix
    for row, path in zip(rows, paths):
        if not _finite_numbers(row, width):
            _name_bad_numbers(row, width, file, path, "x, y, v per keypoint", report)
    return np.zeros((len(rows), width))


def _name_bad_numbers(value: Any, length: int, file: str, path: str, what: str, report: Report) -> None:
    """The first item that is not a finite number, by index (a boolean is not a number)."""
    if isinstance(value, list) and len(value) == length:
        j = next(j for j, v in enumerate(value) if not (is_number(v) and np.isfinite(v)))
        report.error(file, f"{path}[{j}]", describe(value[j]), f"a finite number ({what})")
    else:
        report.error(file, path, describe(value), f"a list of {length} finite numbers ({what})")


def read_coco_ground_truth(
    path: Path, report: Report, num_keypoints: int = COCO_NUM_KEYPOINTS
) -> KeypointGroundTruth | None:
    """Read a COCO keypoint GT file; None (with problems in ``report``) when it is invalid."""
    file = str(path)
    doc, suspicious = read_json_scanned(Path(path), report)
    if doc is FAILED:
        return None
    if not isinstance(doc, dict):
        report.error(file, "", describe(doc), "a COCO object with 'images', 'annotations' and 'categories'")
        return None
    for key in ("images", "annotations", "categories"):
        if not isinstance(doc.get(key), list):
            report.error(file, key, describe(doc.get(key)) if key in doc else "nothing", "a list")
    if not report.ok:
        return None

    image_ids: list[int] = []
    for i, image in enumerate(doc["images"]):
        if not isinstance(image, dict) or not is_int(image.get("id")):
            found = describe(image.get("id")) if isinstance(image, dict) and "id" in image else describe(image)
            report.error(file, f"images[{i}].id", found, "an integer image id")
        else:
            image_ids.append(image["id"])
    category_ids: list[int] = []
    for i, category in enumerate(doc["categories"]):
        if not isinstance(category, dict) or not is_int(category.get("id")):
            found = describe(category.get("id") if isinstance(category, dict) else category)
            report.error(file, f"categories[{i}].id", found, "an integer category id")
            continue
        category_ids.append(category["id"])
        names = category.get("keypoints")
        if names is not None and (not isinstance(names, list) or len(names) != num_keypoints):
            report.error(file, f"categories[{i}].keypoints", describe(names),
                         f"a list of {num_keypoints} keypoint names (one OKS sigma each)")
    if not category_ids:
        report.error(file, "categories", "no category", "at least one category with an integer id")
    known_images, known_categories = set(image_ids), set(category_ids)

    anns = doc["annotations"]
    width = 3 * num_keypoints
    rows, row_paths = [], []
    image, category, num_kp, area, bbox, iscrowd = [], [], [], [], [], []
    for i, ann in enumerate(anns):
        where = f"annotations[{i}]"
        if not isinstance(ann, dict):
            report.error(file, where, describe(ann), "an annotation object")
            continue
        image_id, category_id = ann.get("image_id"), ann.get("category_id")
        if not is_int(image_id) or image_id not in known_images:
            report.error(file, f"{where}.image_id", describe(image_id), "the id of an image in 'images'")
        if not is_int(category_id) or category_id not in known_categories:
            report.error(file, f"{where}.category_id", describe(category_id), "the id of a category in 'categories'")
        keypoints = ann.get("keypoints")
        rows.append(keypoints)
        row_paths.append(f"{where}.keypoints")
        n = ann.get("num_keypoints")
        if n is None:
            n = sum(1 for v in (keypoints[2::3] if isinstance(keypoints, list) else []) if is_number(v) and v > 0)
        elif not is_int(n) or n < 0:
            report.error(file, f"{where}.num_keypoints", describe(n), "an integer >= 0")
            n = 0
        a = ann.get("area")
        if not (is_number(a) and np.isfinite(a) and a >= 0):
            report.error(file, f"{where}.area", describe(a), "a finite number >= 0 (the person's area)")
            a = 0.0
        box = ann.get("bbox")
        if not _finite_numbers(box, 4):
            _name_bad_numbers(box, 4, file, f"{where}.bbox", "[x, y, w, h]", report)
            box = [0.0, 0.0, 0.0, 0.0]
        crowd = ann.get("iscrowd", 0)
        if crowd not in (0, 1) or isinstance(crowd, float):
            report.error(file, f"{where}.iscrowd", describe(crowd), "0 or 1")
            crowd = 0
        image.append(image_id if is_int(image_id) else -1)
        category.append(category_id if is_int(category_id) else -1)
        num_kp.append(n)
        area.append(float(a))
        bbox.append(box)
        iscrowd.append(bool(crowd))
    keypoints = _keypoint_matrix(rows, width, file, row_paths, report, suspicious)
    if not report.ok:
        return None
    return KeypointGroundTruth(
        image_ids=np.unique(np.array(image_ids, dtype=np.int64)),
        category_ids=np.unique(np.array(category_ids, dtype=np.int64)),
        image=np.array(image, dtype=np.int64),
        category=np.array(category, dtype=np.int64),
        keypoints=keypoints.reshape(-1, num_keypoints, 3),
        num_keypoints=np.array(num_kp, dtype=np.int64),
        area=np.array(area, dtype=np.float64),
        bbox=np.array(bbox, dtype=np.float64).reshape(-1, 4),
        iscrowd=np.array(iscrowd, dtype=bool),
    )


def read_coco_results(path: Path, gt: KeypointGroundTruth, report: Report) -> KeypointDetections | None:
    """Read a COCO keypoint results file (a list of detections) against its GT."""
    file = str(path)
    doc, suspicious = read_json_scanned(Path(path), report)
    if doc is FAILED:
        return None
    if not isinstance(doc, list):
        report.error(file, "", describe(doc), "a list of keypoint results {image_id, category_id, keypoints, score}")
        return None
    num_keypoints = gt.keypoints.shape[1]
    width = 3 * num_keypoints
    known_images = set(gt.image_ids.tolist())
    first = doc[0] if doc and isinstance(doc[0], dict) else {}
    # pycocotools' loadRes takes the box area for every result when the first one has a box.
    area_from_box = isinstance(first.get("bbox"), list) and first.get("bbox") != []
    rows, row_paths, image, category, score, boxes = [], [], [], [], [], []
    for i, res in enumerate(doc):
        where = f"[{i}]"
        if not isinstance(res, dict):
            report.error(file, where, describe(res), "a result object")
            continue
        image_id, category_id, s = res.get("image_id"), res.get("category_id"), res.get("score")
        if not is_int(image_id) or image_id not in known_images:
            report.error(file, f"{where}.image_id", describe(image_id), "the id of an image of the ground truth")
        if not is_int(category_id):
            report.error(file, f"{where}.category_id", describe(category_id), "an integer category id")
        if not (is_number(s) and np.isfinite(s)):
            report.error(file, f"{where}.score", describe(s), "a finite number (the detection's confidence)")
            s = 0.0
        if area_from_box:
            box = res.get("bbox")
            if not _finite_numbers(box, 4):
                report.error(file, f"{where}.bbox", describe(box),
                             "a list of 4 finite numbers [x, y, w, h] (the first result has one)")
                box = [0.0, 0.0, 0.0, 0.0]
            boxes.append(box)
        rows.append(res.get("keypoints"))
        row_paths.append(f"{where}.keypoints")
        image.append(image_id if is_int(image_id) else -1)
        category.append(category_id if is_int(category_id) else -1)
        score.append(float(s))
    keypoints = _keypoint_matrix(rows, width, file, row_paths, report, suspicious).reshape(-1, num_keypoints, 3)
    if not report.ok:
        return None
    if area_from_box:
        box_array = np.array(boxes, dtype=np.float64).reshape(-1, 4)
        area = box_array[:, 2] * box_array[:, 3]
    else:
        xs, ys = keypoints[:, :, 0], keypoints[:, :, 1]
        area = (xs.max(axis=1) - xs.min(axis=1)) * (ys.max(axis=1) - ys.min(axis=1))
    return KeypointDetections(
        image=np.array(image, dtype=np.int64),
        category=np.array(category, dtype=np.int64),
        keypoints=keypoints[:, :, :2].copy(),
        score=np.array(score, dtype=np.float64),
        area=np.asarray(area, dtype=np.float64),
    )
