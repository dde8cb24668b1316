"""PoseTrack 2017 JSON (``annolist[].annorect[].annopoints[0].point[]``): reader and writer.

Scalars are wrapped in one-element lists in the official files (``"x": [12.5]``); bare scalars
are accepted too. Point ``id`` is the internal joint index (0 right_ankle ... 14 head_top).
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from ..errors import Report
from ..joints import NUM_JOINTS
from ..model import Sequence
from .jsonio import describe, is_int, is_number
from .posetrack17_fast import read_fast
from .problems import FileProblems

_MISSING = object()


def _scalar(container: dict, key: str, default: Any = _MISSING) -> Any:
    value = container.get(key, default)
    if isinstance(value, list) and len(value) == 1:
        return value[0]
    return value


def posetrack18_image_id(file_name: str, position: int) -> int:
    """PoseTrack 2018 image id of a 2017 frame: 10000000000 + video * 10000 + frame number."""
    match = re.search(r"(\d+)_[^/\\]*[/\\](\d+)\.\w+$", file_name)
    if match is None:
        return position
    return 10_000_000_000 + int(match.group(1)) * 10_000 + int(match.group(2))


def read_posetrack17(doc: Any, file: str, name: str, report: Report, *, role: str) -> Sequence | None:
    """Convert a parsed PoseTrack 2017 document into a :class:`Sequence` (None on errors).

    The fast path (``posetrack17_fast``) reads well-formed files column by column with exact type
    checks (a JSON boolean is no number there either, so it needs no byte scan); anything it does
    not take goes to the precise reader, which names every problem."""
    if isinstance(doc, dict) and isinstance(doc.get("annolist"), list):
        arrays = read_fast(doc["annolist"], role == "gt")
        if arrays is not None:
            problems = FileProblems(file, report)
            regions: list[tuple[np.ndarray, ...]] = [()] * len(arrays["file_names"])
            for f in arrays["region_frames"]:
                regions[f] = _ignore_regions(doc["annolist"][f], f"annolist[{f}]", problems)
            problems.finish()
            return None if problems.count else _sequence(name, file, role == "gt", arrays, regions)
    return read_posetrack17_precise(doc, file, name, report, role=role)


def read_posetrack17_precise(doc: Any, file: str, name: str, report: Report, *, role: str) -> Sequence | None:
    """The precise reader alone: item by item, every problem named (file, JSON path, found, expected)."""
    return FileProblems.run(_read, doc, file, name, report, role)


def _sequence(name: str, file: str, is_gt: bool, a: dict, regions: list) -> Sequence:
    file_names = a["file_names"]
    ids = [posetrack18_image_id(fn, i) for i, fn in enumerate(file_names)]
    if len(set(ids)) != len(ids):
        ids = list(range(len(file_names)))
    n = len(a["person_frame"])
    return Sequence(
        name=name,
        source=file,
        image_ids=np.asarray(ids, dtype=np.int64),
        frame_ids=np.asarray(ids, dtype=np.int64),
        file_names=tuple(file_names),
        is_labeled=np.asarray(a["labeled"], dtype=bool),
        ignore_regions=tuple(regions),
        person_frame=np.asarray(a["person_frame"], dtype=np.intp),
        track_ids=np.asarray(a["track_ids"], dtype=np.int64),
        keypoints=np.asarray(a["keypoints"], dtype=np.float64).reshape(n, NUM_JOINTS, 2),
        visibility=np.asarray(a["visibility"], dtype=np.int8).reshape(n, NUM_JOINTS),
        joint_scores=np.asarray(a["joint_scores"], dtype=np.float64).reshape(n, NUM_JOINTS),
        person_scores=np.asarray(a["person_scores"], dtype=np.float64),
        head_boxes=np.asarray(a["heads"], dtype=np.float64).reshape(n, 4),
        boxes=np.asarray(a["boxes"], dtype=np.float64).reshape(n, 4),
        format="posetrack17",
        has_occlusion_flags=bool(is_gt and a["any_hidden"]),
    )


def _read(doc: Any, file: str, name: str, problems: FileProblems, role: str) -> Sequence | None:
    is_gt = role == "gt"
    annolist = doc.get("annolist") if isinstance(doc, dict) else None
    if not isinstance(annolist, list):
        problems.error("annolist", describe(annolist), "a list of frames (PoseTrack 2017)")
        return None
    file_names, labeled, regions = [], [], []
    person_frame, track_ids, person_scores, heads, boxes = [], [], [], [], []
    keypoints, visibility, joint_scores = [], [], []
    any_hidden = False
    for f, frame in enumerate(annolist):
        where = f"annolist[{f}]"
        if not isinstance(frame, dict):
            problems.error(where, describe(frame), "a frame object")
            continue
        image = frame.get("image")
        image = image[0] if isinstance(image, list) and image else image
        image_name = image.get("name") if isinstance(image, dict) else None
        if not isinstance(image_name, str):
            problems.error(f"{where}.image", describe(frame.get("image")), "[{\"name\": \"images/.../000000.jpg\"}]")
            image_name = ""
        file_names.append(image_name)
        rects = frame.get("annorect", [])
        if not isinstance(rects, list):
            problems.error(f"{where}.annorect", describe(rects), "a list of person rectangles")
            rects = []
        flag = _scalar(frame, "is_labeled", None)
        labeled.append(bool(flag) if flag is not None else len(rects) > 0)
        regions.append(_ignore_regions(frame, where, problems))
        seen_ids: dict[int, int] = {}
        for r, rect in enumerate(rects):
            rwhere = f"{where}.annorect[{r}]"
            if not isinstance(rect, dict):
                problems.error(rwhere, describe(rect), "a person rectangle object")
                continue
            points = _points(rect)
            if points is None:
                continue  # official evaluator drops rectangles without annopoints
            track_id = _scalar(rect, "track_id", None)
            if track_id is None:
                if is_gt:
                    problems.error(f"{rwhere}.track_id", "no track_id", "a non-negative integer track id")
                track_id = -1
            elif not is_int(track_id) or track_id < 0:
                problems.error(f"{rwhere}.track_id", describe(track_id), "a non-negative integer track id")
                track_id = -1
            elif track_id in seen_ids:
                problems.error(
                    f"{rwhere}.track_id", f"track id {track_id} again (also annorect[{seen_ids[track_id]}])",
                    "unique track ids within a frame",
                )
            else:
                seen_ids[track_id] = r
            score = _scalar(rect, "score", None)
            if score is not None and not (is_number(score) and np.isfinite(score)):
                problems.error(f"{rwhere}.score", describe(score), "a finite number (person confidence)")
                score = None
            box = _person_box(rect, rwhere, problems)
            head = [_scalar(rect, k, None) for k in ("x1", "y1", "x2", "y2")]
            head_ok = all(is_number(v) for v in head)
            if head_ok:
                head_box = [float(v) for v in head]
            else:
                head_box = [np.nan] * 4
                if is_gt and points:
                    c = next(c for c, v in enumerate(head) if not is_number(v))
                    problems.error(f"{rwhere}.{('x1', 'y1', 'x2', 'y2')[c]}", describe(head[c]),
                                   "a number (the head box corners x1, y1, x2, y2)")
            if is_gt and points and head_ok and not np.hypot(head_box[2] - head_box[0], head_box[3] - head_box[1]) > 0:
                problems.error(f"{rwhere}.x1/y1/x2/y2", describe(head), "a head box with a positive diagonal")
            xy = np.full((NUM_JOINTS, 2), np.nan)
            vis = np.zeros(NUM_JOINTS, np.int8)
            sc = np.full(NUM_JOINTS, np.nan)
            for p, point in enumerate(points):
                pwhere = f"{rwhere}.annopoints[0].point[{p}]"
                if not isinstance(point, dict):
                    problems.error(pwhere, describe(point), "a point object")
                    continue
                joint = _scalar(point, "id", None)
                if not is_int(joint) or not 0 <= joint < NUM_JOINTS:
                    problems.error(f"{pwhere}.id", describe(joint), f"a joint id 0..{NUM_JOINTS - 1}")
                    continue
                if not np.isnan(xy[joint, 0]):
                    problems.error(f"{pwhere}.id", f"joint id {joint} twice in one person", "each joint at most once")
                    continue
                x, y = _scalar(point, "x", None), _scalar(point, "y", None)
                if not (is_number(x) and is_number(y) and np.isfinite(x) and np.isfinite(y)):
                    problems.error(f"{pwhere}.x/y", f"{describe(x)}, {describe(y)}", "finite numbers")
                    continue
                xy[joint] = (x, y)
                visible = _scalar(point, "is_visible", None)
                hidden = visible is not None and not bool(visible)
                any_hidden |= hidden
                vis[joint] = 1 if hidden else 2
                s = _scalar(point, "score", None)
                if s is not None:
                    if is_number(s) and np.isfinite(s):
                        sc[joint] = s
                    else:
                        problems.error(f"{pwhere}.score", describe(s), "a finite number (joint confidence)")
            person_frame.append(f)
            track_ids.append(track_id)
            person_scores.append(np.nan if score is None else float(score))
            heads.append(head_box)
            boxes.append(box)
            keypoints.append(xy)
            visibility.append(vis)
            joint_scores.append(sc)
    if problems.count:
        return None
    arrays = {
        "file_names": file_names, "labeled": labeled, "person_frame": person_frame, "track_ids": track_ids,
        "person_scores": person_scores, "heads": heads, "boxes": boxes, "keypoints": keypoints,
        "visibility": visibility, "joint_scores": joint_scores, "any_hidden": any_hidden,
    }
    return _sequence(name, file, is_gt, arrays, regions)


def _person_box(rect: dict, where: str, problems: FileProblems) -> list[float]:
    """The person box ``bbox: [x, y, w, h]`` as x1, y1, x2, y2 (NaN when absent). Not in the
    official 2017 files (whose readers ignore it): ``convert`` writes it so the box of a 2018 file
    (OKS-AP's object area) survives a trip through 2017."""
    box = rect.get("bbox")
    if box is None:
        return [np.nan] * 4
    if not (isinstance(box, list) and len(box) == 4 and all(is_number(v) and np.isfinite(v) for v in box)):
        problems.error(f"{where}.bbox", describe(box), "a person box [x, y, w, h] of finite numbers")
        return [np.nan] * 4
    return [float(box[0]), float(box[1]), float(box[0]) + float(box[2]), float(box[1]) + float(box[3])]


def _points(rect: dict) -> list | None:
    annopoints = rect.get("annopoints")
    if not isinstance(annopoints, list) or not annopoints or not isinstance(annopoints[0], dict):
        return None
    points = annopoints[0].get("point")
    return points if isinstance(points, list) else None


def _ignore_regions(frame: dict, where: str, problems: FileProblems) -> tuple[np.ndarray, ...]:
    regions = frame.get("ignore_regions")
    if regions is None:
        return ()
    if not isinstance(regions, list):
        problems.error(f"{where}.ignore_regions", describe(regions), "a list of {\"point\": [...]} polygons")
        return ()
    polygons = []
    for r, region in enumerate(regions):
        points = region.get("point") if isinstance(region, dict) else None
        if not isinstance(points, list):
            problems.error(f"{where}.ignore_regions[{r}]", describe(region), "{\"point\": [{\"x\": [..], \"y\": [..]}]}")
            continue
        coords = [(_scalar(p, "x", None), _scalar(p, "y", None)) for p in points if isinstance(p, dict)]
        if len(coords) != len(points) or not all(is_number(x) and is_number(y) for x, y in coords):
            problems.error(f"{where}.ignore_regions[{r}].point", describe(points), "points with numeric x and y")
            continue
        if coords:
            polygons.append(np.asarray(coords, dtype=np.float64))
    return tuple(polygons)


def sequence_to_posetrack17(seq: Sequence) -> dict:
    """The PoseTrack 2017 document of a sequence (scalars wrapped in lists, as officially)."""
    offsets = seq.frame_slices()
    annolist = []
    for f in range(seq.num_frames):
        rects = []
        for k in range(offsets[f], offsets[f + 1]):
            points = []
            for j in range(NUM_JOINTS):
                x, y = seq.keypoints[k, j]
                if np.isnan(x):
                    continue
                point = {"id": [j], "x": [float(x)], "y": [float(y)]}
                if not np.isnan(seq.joint_scores[k, j]):
                    point["score"] = [float(seq.joint_scores[k, j])]
                if seq.has_occlusion_flags:
                    point["is_visible"] = [int(seq.visibility[k, j] == 2)]
                points.append(point)
            rect = {"track_id": [int(seq.track_ids[k])], "annopoints": [{"point": points}]}
            head = seq.head_boxes[k]
            if not np.isnan(head).any():
                rect.update(x1=[float(head[0])], y1=[float(head[1])], x2=[float(head[2])], y2=[float(head[3])])
            if not np.isnan(seq.person_scores[k]):
                rect["score"] = [float(seq.person_scores[k])]
            box = seq.boxes[k]
            if not np.isnan(box).any():
                rect["bbox"] = [float(box[0]), float(box[1]), float(box[2] - box[0]), float(box[3] - box[1])]
            rects.append(rect)
        frame = {
            "image": [{"name": seq.file_names[f]}],
            "imgnum": [f + 1],
            "is_labeled": [int(bool(seq.is_labeled[f]))],
            "annorect": rects,
        }
        if seq.ignore_regions[f]:
            frame["ignore_regions"] = [
                {"point": [{"x": [float(x)], "y": [float(y)]} for x, y in polygon]}
                for polygon in seq.ignore_regions[f]
            ]
        annolist.append(frame)
    return {"annolist": annolist}
