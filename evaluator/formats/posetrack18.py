"""PoseTrack 2018 JSON (``images`` / ``annotations`` / ``categories``): strict reader and writer.

A fast path converts well-formed files with a few C-speed numpy calls; only when it fails does a
slow path walk the file item by item to name every problem (file, JSON path, found, expected);
both, for the ``annotations``, are in ``posetrack18_annotations``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import Report
from ..joints import JOINT_INDEX, NUM_JOINTS, POSETRACK18_KEYPOINTS, POSETRACK18_SKELETON
from ..model import Sequence
from .jsonio import describe, is_int, is_number
from .posetrack18_annotations import fast_annotations, slow_annotation_problems
from .problems import FileProblems


def keypoint_table(doc: dict, problems: FileProblems, required: bool) -> np.ndarray | None:
    """Map file keypoint positions to internal joint indices (-1 for ears and other unused)."""
    categories = doc.get("categories")
    if categories is None:
        if required:
            problems.error("categories", "no categories", "a list with one 'person' category naming its keypoints")
            return None
        names = list(POSETRACK18_KEYPOINTS)
    else:
        if not isinstance(categories, list) or len(categories) != 1 or not isinstance(categories[0], dict):
            problems.error("categories", describe(categories), "a list with exactly one 'person' category")
            return None
        listed = categories[0].get("keypoints")
        if not isinstance(listed, list) or not all(isinstance(n, str) for n in listed):
            problems.error("categories[0].keypoints", describe(listed), "a list of keypoint names")
            return None
        names = listed
    unknown = [n for n in names if n not in JOINT_INDEX and n not in POSETRACK18_KEYPOINTS]
    missing = [n for n in JOINT_INDEX if n not in names]
    if unknown or missing or len(set(names)) != len(names):
        found = []
        if unknown:
            found.append(f"unknown joint name(s) {unknown}")
        if missing:
            found.append(f"missing joint name(s) {missing}")
        if len(set(names)) != len(names):
            found.append("repeated names")
        problems.error(
            "categories[0].keypoints", "; ".join(found),
            f"the PoseTrack keypoint names {list(POSETRACK18_KEYPOINTS)} (15 or 17 of them)",
        )
        return None
    return np.array([JOINT_INDEX.get(n, -1) for n in names], dtype=np.intp)


def _read_images(images: list, problems: FileProblems) -> dict[str, Any] | None:
    ids, frame_ids, file_names, labeled, regions = [], [], [], [], []
    seen: dict[int, int] = {}
    ok = True
    for i, image in enumerate(images):
        where = f"images[{i}]"
        if not isinstance(image, dict):
            problems.error(where, describe(image), "an image object")
            ok = False
            continue
        image_id = image.get("id")
        if not is_int(image_id):
            problems.error(f"{where}.id", describe(image_id), "an integer image id")
            ok = False
        elif image_id in seen:
            problems.error(f"{where}.id", f"id {image_id}, already used by images[{seen[image_id]}]", "unique image ids")
            ok = False
        else:
            seen[image_id] = i
        frame_id = image.get("frame_id", image_id)
        if not is_int(frame_id):
            problems.error(f"{where}.frame_id", describe(frame_id), "an integer frame id")
            ok = False
        file_name = image.get("file_name", "")
        if not isinstance(file_name, str):
            problems.error(f"{where}.file_name", describe(file_name), "a string")
            ok = False
        is_labeled = image.get("is_labeled", None)
        if is_labeled is not None and not isinstance(is_labeled, (bool, int)):
            problems.error(f"{where}.is_labeled", describe(is_labeled), "true or false")
            ok = False
        ids.append(image_id)
        frame_ids.append(frame_id)
        file_names.append(file_name)
        labeled.append(is_labeled)
        regions.append(_read_ignore_regions(image, where, problems))
    declared = {image.get("nframes") for image in images if isinstance(image, dict) and is_int(image.get("nframes"))}
    if len(declared) == 1 and (count := next(iter(declared))) != len(images):
        # Real files do this (mmpose's PoseTrack18 test data keeps the video's nframes on a
        # sequence cut down to its labeled frames), and poseval evaluates them: the listed
        # images are the frames; nframes is only reported.
        problems.warning(
            "images", f"{len(images)} frame(s) listed while the images' nframes says {count}",
            "one image per frame of the video; the listed images are evaluated as the sequence's frames",
        )
    if not ok:
        return None
    return {
        "ids": ids, "frame_ids": frame_ids, "file_names": file_names,
        "labeled": labeled, "regions": regions,
    }


def _read_ignore_regions(image: dict, where: str, problems: FileProblems) -> tuple[np.ndarray, ...]:
    xs, ys = image.get("ignore_regions_x"), image.get("ignore_regions_y")
    if xs is None and ys is None:
        return ()
    if not isinstance(xs, list) or not isinstance(ys, list) or len(xs) != len(ys):
        problems.error(
            f"{where}.ignore_regions_x/_y", f"{describe(xs)} and {describe(ys)}",
            "two lists with one coordinate list per polygon, of equal lengths",
        )
        return ()
    polygons = []
    for r, (px, py) in enumerate(zip(xs, ys)):
        if (
            not isinstance(px, list) or not isinstance(py, list) or len(px) != len(py)
            or not all(is_number(v) for v in px) or not all(is_number(v) for v in py)
        ):
            problems.error(
                f"{where}.ignore_regions_x[{r}]", f"{describe(px)} and {describe(py)}",
                "equal-length lists of numbers (one polygon)",
            )
            continue
        if px:
            polygons.append(np.column_stack([np.asarray(px, float), np.asarray(py, float)]))
    return tuple(polygons)


def read_posetrack18(doc: Any, file: str, name: str, report: Report, *, role: str,
                     exact_types: bool = False) -> Sequence | None:
    """Convert a parsed PoseTrack 2018 document into a :class:`Sequence` (None on errors).
    ``exact_types``: run the precise per-annotation checks even when the fast path succeeds."""
    return FileProblems.run(_read, doc, file, name, report, role, exact_types=exact_types)


def _read(doc: Any, file: str, name: str, problems: FileProblems, role: str, *,
          exact_types: bool = False) -> Sequence | None:
    is_gt = role == "gt"
    if not isinstance(doc, dict):
        problems.error("", describe(doc), "a PoseTrack 2018 object with 'images' and 'annotations'")
        return None
    images, annotations = doc.get("images"), doc.get("annotations")
    if not isinstance(images, list):
        problems.error("images", describe(images) if "images" in doc else "no 'images'", "a list of image objects")
        return None
    if not isinstance(annotations, list):
        problems.error(
            "annotations", describe(annotations) if "annotations" in doc else "no 'annotations'",
            "a list of person annotations",
        )
        return None
    table = keypoint_table(doc, problems, required=is_gt)
    frames = _read_images(images, problems)
    if table is None or frames is None:
        return None
    num_kp = len(table)
    index_of_image = {image_id: i for i, image_id in enumerate(frames["ids"])}

    persons = fast_annotations(annotations, index_of_image, num_kp, is_gt)
    if persons is not None and exact_types:
        # numpy promoted any boolean among the numbers to 1.0; the precise walk names it.
        before = problems.count
        slow_annotation_problems(annotations, index_of_image, num_kp, is_gt, problems)
        if problems.count != before:
            return None
    if persons is None:
        before = problems.count
        slow_annotation_problems(annotations, index_of_image, num_kp, is_gt, problems)
        if problems.count == before:  # safety net: never fail silently
            problems.error("annotations", "annotations that could not be converted", "PoseTrack 2018 person annotations")
        return None
    frame_of, raw_kp, track_ids, raw_scores, person_scores, head_boxes, boxes = persons

    # File keypoint axis -> internal 15 joints.
    used = table >= 0
    internal = np.full((len(annotations), NUM_JOINTS, 3), 0.0)
    internal[:, table[used], :] = raw_kp.reshape(-1, num_kp, 3)[:, used, :]
    xy, flags = internal[:, :, :2], internal[:, :, 2]
    # Official rule (poseval's converter): a keypoint is missing only when it is (0, 0, 0).
    absent = (xy[:, :, 0] == 0) & (xy[:, :, 1] == 0) & (flags == 0)
    keypoints = np.where(absent[:, :, None], np.nan, xy)
    visibility = np.clip(np.rint(flags), 0, 2).astype(np.int8)
    visibility[absent] = 0
    joint_scores = np.full((len(annotations), NUM_JOINTS), np.nan)
    if raw_scores is not None:
        joint_scores[:, table[used]] = raw_scores[:, used]
    joint_scores[absent] = np.nan

    bad = ~np.isfinite(keypoints[~absent])
    if bad.any() or not np.isfinite(joint_scores[~np.isnan(joint_scores)]).all():
        slow_annotation_problems(annotations, index_of_image, num_kp, is_gt, problems)
        return None
    if is_gt:
        sizes = np.hypot(head_boxes[:, 2] - head_boxes[:, 0], head_boxes[:, 3] - head_boxes[:, 1])
        needs_head = ~absent.all(axis=1)
        for k in np.flatnonzero(needs_head & ~(sizes > 0)):
            problems.error(
                f"annotations[{k}].bbox_head", describe(annotations[k].get("bbox_head")),
                "a head box [x, y, w, h] with a positive diagonal (it sets the PCKh scale)",
            )
        if problems.count:
            return None

    order = np.argsort(frame_of, kind="stable")
    has_flags = bool(is_gt and (visibility == 2).any())
    labeled = [bool(v) if v is not None else None for v in frames["labeled"]]
    if any(v is None for v in labeled):
        # No flag: a frame is labeled when it has annotations (PoseTrack 2017 semantics).
        annotated = np.zeros(len(labeled), bool)
        annotated[frame_of] = True
        labeled = [annotated[i] if v is None else v for i, v in enumerate(labeled)]
    vid_id = next((im.get("vid_id") for im in images if isinstance(im, dict) and "vid_id" in im), None)
    return Sequence(
        name=name,
        source=file,
        image_ids=np.asarray(frames["ids"], dtype=np.int64),
        frame_ids=np.asarray(frames["frame_ids"], dtype=np.int64),
        file_names=tuple(frames["file_names"]),
        is_labeled=np.asarray(labeled, dtype=bool),
        ignore_regions=tuple(frames["regions"]),
        person_frame=frame_of[order].astype(np.intp),
        track_ids=track_ids[order],
        keypoints=keypoints[order],
        visibility=visibility[order],
        joint_scores=joint_scores[order],
        person_scores=person_scores[order],
        head_boxes=head_boxes[order],
        boxes=boxes[order],
        vid_id=str(vid_id) if vid_id is not None else None,
        format="posetrack18",
        has_occlusion_flags=has_flags,
    )


def sequence_to_posetrack18(seq: Sequence) -> dict:
    """The PoseTrack 2018 document of a sequence (official field layout)."""
    from ..joints import POSETRACK18_FROM_INTERNAL

    images = []
    for f in range(seq.num_frames):
        image = {
            "id": int(seq.image_ids[f]),
            "file_name": seq.file_names[f],
            "frame_id": int(seq.frame_ids[f]),
            "vid_id": seq.vid_id if seq.vid_id is not None else seq.name.split("_")[0],
            "nframes": seq.num_frames,
            "is_labeled": bool(seq.is_labeled[f]),
        }
        polygons = seq.ignore_regions[f]
        if polygons:
            image["ignore_regions_x"] = [p[:, 0].tolist() for p in polygons]
            image["ignore_regions_y"] = [p[:, 1].tolist() for p in polygons]
        images.append(image)

    n = seq.num_persons
    kp17 = np.zeros((n, len(POSETRACK18_KEYPOINTS), 3))
    present = ~np.isnan(seq.keypoints[:, :, 0])
    xy = np.where(present[:, :, None], seq.keypoints, 0.0)
    flags = seq.visibility.astype(np.float64)
    if not seq.has_occlusion_flags:
        # No occlusion flags: v = 1 on every annotated point (a 2 would make the reader take the
        # file's 1s as "occluded"); 0 stays 0 (not annotated, for the posetrack protocol's GT).
        flags = np.minimum(flags, 1.0)
    # A present keypoint must not read back as missing (0, 0, 0).
    flags = np.where(present & (flags == 0) & (xy[:, :, 0] == 0) & (xy[:, :, 1] == 0), 1.0, flags)
    flags[~present] = 0
    kp17[:, POSETRACK18_FROM_INTERNAL, 0:2] = xy
    kp17[:, POSETRACK18_FROM_INTERNAL, 2] = flags
    scores17 = np.zeros((n, len(POSETRACK18_KEYPOINTS)))
    scores17[:, POSETRACK18_FROM_INTERNAL] = np.nan_to_num(seq.joint_scores, nan=0.0)
    has_scores = ~np.isnan(seq.joint_scores).all(axis=1)
    keypoint_lists = kp17.reshape(n, 3 * len(POSETRACK18_KEYPOINTS)).tolist()
    for row in keypoint_lists:  # visibility flags as integers, like the official files
        row[2::3] = [int(v) for v in row[2::3]]
    score_lists = scores17.tolist()
    # A present joint without a score in a scored person (PoseTrack 2017 allows it): null, which
    # reads back as "no score", so the conversion keeps every metric.
    unscored = present & np.isnan(seq.joint_scores) & has_scores[:, None]
    for k, j in zip(*np.nonzero(unscored)):
        score_lists[k][POSETRACK18_FROM_INTERNAL[j]] = None
    annotations = []
    for k in range(n):
        f = int(seq.person_frame[k])
        ann = {
            "id": int(seq.image_ids[f]) * 100 + k,
            "image_id": int(seq.image_ids[f]),
            "track_id": int(seq.track_ids[k]),
            "category_id": 1,
            "keypoints": keypoint_lists[k],
            "scores": score_lists[k] if has_scores[k] else [],
        }
        if not np.isnan(seq.person_scores[k]):
            ann["score"] = float(seq.person_scores[k])
        head = seq.head_boxes[k]
        if not np.isnan(head).any():
            ann["bbox_head"] = [float(head[0]), float(head[1]), float(head[2] - head[0]), float(head[3] - head[1])]
        box = seq.boxes[k]
        if not np.isnan(box).any():
            ann["bbox"] = [float(box[0]), float(box[1]), float(box[2] - box[0]), float(box[3] - box[1])]
        annotations.append(ann)
    return {
        "images": images,
        "annotations": annotations,
        "categories": [
            {
                "supercategory": "person",
                "name": "person",
                "skeleton": [list(edge) for edge in POSETRACK18_SKELETON],
                "keypoints": list(POSETRACK18_KEYPOINTS),
                "id": 1,
            }
        ],
    }
