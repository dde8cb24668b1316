"""Checks of a prediction collection against its GT, beyond what each file's reader checks.

Every problem names the file, the JSON path, what was found and what was expected; all are
returned together in one :class:`Report`.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from .errors import Report
from .evaluate import normalise_tasks
from .model import Collection, Sequence
from .prepare import align_frames
from .protocols import Protocol, get_protocol

MAX_PERSONS_PER_FRAME = 500
MAX_ABS_COORDINATE = 1e7  # pixels; anything larger is a unit or encoding mistake
MAX_LISTED = 10  # frames listed by name in one problem


def _listing(values: Iterable[object], total: int) -> str:
    values = list(values)[:MAX_LISTED]
    more = f" and {total - len(values)} more" if total > len(values) else ""
    return ", ".join(str(v) for v in values) + more


def validate_sequence_pair(gt: Sequence, pred: Sequence, protocol: Protocol, tasks: tuple[str, ...], report: Report) -> None:
    file = pred.source
    if protocol.align_by == "position":
        if pred.num_frames != gt.num_frames:
            report.error(
                file, "annolist" if pred.format == "posetrack17" else "images",
                f"{pred.num_frames} frames",
                f"{gt.num_frames} frames, one per GT frame in the same order (protocol poseval aligns by position)",
            )
    else:
        pred_of_gt, key = align_frames(gt, pred, "image")
        needed = np.flatnonzero(gt.is_labeled)
        missing = needed[pred_of_gt[needed] < 0]
        if missing.size:
            report.error(
                file, "images",
                f"no frame for {missing.size} labeled GT frame(s) (GT image ids {_listing(gt.image_ids[missing], missing.size)}; matched by {key})",
                "a prediction frame for every labeled GT frame, with the GT's image id, frame id or file name",
            )
        known = set(pred_of_gt[pred_of_gt >= 0].tolist())
        extra = [i for i in range(pred.num_frames) if i not in known]
        if extra:
            report.error(
                file, "images",
                f"{len(extra)} frame(s) not in the GT sequence (image ids {_listing(pred.image_ids[extra], len(extra))})",
                f"only frames of GT sequence {gt.name!r} (matched by {key})",
            )
    if pred.num_persons:
        per_frame = np.bincount(pred.person_frame, minlength=pred.num_frames)
        crowded = np.flatnonzero(per_frame > MAX_PERSONS_PER_FRAME)
        if crowded.size:
            f = int(crowded[0])
            report.error(
                file, f"frame with image id {int(pred.image_ids[f])}",
                f"{int(per_frame[f])} persons in one frame ({crowded.size} such frame(s))",
                f"at most {MAX_PERSONS_PER_FRAME} persons per frame",
            )
        coords = pred.keypoints[~np.isnan(pred.keypoints[:, :, 0])]
        if coords.size and np.abs(coords).max() > MAX_ABS_COORDINATE:
            k = int(np.argmax(np.nanmax(np.abs(np.nan_to_num(pred.keypoints)), axis=(1, 2))))
            report.error(
                file, f"person {k} of frame with image id {int(pred.image_ids[pred.person_frame[k]])}: keypoints",
                f"a coordinate of magnitude {float(np.abs(coords).max()):.3g}",
                f"pixel coordinates within ±{MAX_ABS_COORDINATE:.0e}",
            )
        if "pose-tracking" in tasks and (pred.track_ids < 0).any():
            report.error(
                file, "annotations[].track_id", f"{int((pred.track_ids < 0).sum())} person(s) without a track id",
                "a non-negative integer track_id on every person (needed for pose tracking)",
            )
        present = ~np.isnan(pred.keypoints[:, :, 0])
        unscored = present & np.isnan(pred.joint_scores)
        if "pose-estimation" in tasks and unscored[present].all():
            report.warning(
                file, "annotations[].scores", "no keypoint scores",
                "a confidence per keypoint; without them AP ranks all joints equally",
            )
        elif "pose-estimation" in tasks and unscored.any():
            persons = int(unscored.any(axis=1).sum())
            report.warning(
                file, "annotations[].scores",
                f"{int(unscored.sum())} keypoint(s) without a score, on {persons} of {pred.num_persons} person(s)",
                "a confidence per keypoint; unscored keypoints rank below every scored one (poseval's fallback)",
            )


def validate_submission(
    gt: Collection,
    pred: Collection,
    *,
    protocol: str | Protocol = "posetrack",
    tasks: Iterable[str] | str | None = None,
    pred_root: str = "predictions",
    read_report: Report | None = None,
) -> Report:
    """Every problem of a prediction collection relative to its GT (readers' problems excluded).

    ``read_report``: the report of reading the predictions; sequences whose file failed to read
    are not reported again as missing.
    """
    proto = get_protocol(protocol)
    tasks = normalise_tasks(tasks)
    report = Report()
    unreadable = set()
    if read_report is not None:
        for problem in read_report.errors:
            stem = problem.file.replace("\\", "/").rsplit("/", 1)[-1]
            unreadable.add(stem.split("#")[-1].removesuffix(".json"))
    for name in sorted(gt):
        if name not in pred and name in unreadable:
            continue
        if name not in pred:
            report.error(
                f"{pred_root}/{name}.json", "", "no prediction file for this GT sequence",
                f"a prediction file {name}.json (one per GT sequence)",
            )
            continue
        validate_sequence_pair(gt[name], pred[name], proto, tasks, report)
    for name in sorted(set(pred) - set(gt)):
        report.warning(pred[name].source, "", f"a prediction for sequence {name!r}, which is not in the GT", "only GT sequences (it is ignored)")
    return report
