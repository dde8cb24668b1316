"""PoseTrack21 JSON: the PoseTrack 2018 layout with PoseTrack21's extra fields.

PoseTrack21 (``posetrack_data/<split>/<sequence>.json``) keeps the 2018 ``images`` /
``annotations`` / ``categories`` layout and adds ``person_id`` on persons (a re-identification id,
stable across sequences), ``has_labeled_person`` on images (the frame has annotated boxes, with or
without keypoints) and persons that have a box but no keypoints (all 17 keypoints ``(0, 0, 0)``).
Its 17 keypoints include ``left_ear`` / ``right_ear`` only as placeholders; they are never read.

The persons, keypoints and frames are read by the 2018 reader (same rules, same messages); this
module checks the extra fields and keeps them in ``Sequence.extra``:

- ``person_ids``: (N,) int64 in the sequence's person order (0 where a person has none) and
  ``has_person_id``: (N,) bool;
- ``has_labeled_person``: (F,) bool per frame, or absent when no image gives the flag.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ..errors import Report
from ..model import Sequence
from .jsonio import describe, is_int
from .posetrack18 import read_posetrack18

MAX_LISTED = 200  # problems listed per field kind, as the 2018 reader caps its own


def looks_like_posetrack21(doc: Any) -> bool:
    """A 2018-layout document carrying a PoseTrack21 field (``person_id`` on a person or
    ``has_labeled_person`` on an image). Files without either read the same as PoseTrack 2018."""
    if not isinstance(doc, dict):
        return False
    images, annotations = doc.get("images"), doc.get("annotations")
    if isinstance(images, list) and any(isinstance(im, dict) and "has_labeled_person" in im for im in images):
        return True
    return isinstance(annotations, list) and any(isinstance(a, dict) and "person_id" in a for a in annotations)


def _extra_field_problems(doc: dict, file: str, report: Report) -> bool:
    """Check ``person_id`` and ``has_labeled_person``; True when they are well-formed."""
    listed = 0
    ok = True

    def error(path: str, found: str, expected: str) -> None:
        nonlocal listed, ok
        ok = False
        listed += 1
        if listed <= MAX_LISTED:
            report.error(file, path, found, expected)

    for i, image in enumerate(doc.get("images") or []):
        if isinstance(image, dict) and "has_labeled_person" in image:
            flag = image["has_labeled_person"]
            if not isinstance(flag, (bool, int)) or (is_int(flag) and flag not in (0, 1)):
                error(f"images[{i}].has_labeled_person", describe(flag), "true or false")
    for k, ann in enumerate(doc.get("annotations") or []):
        if isinstance(ann, dict) and ann.get("person_id") is not None:
            pid = ann["person_id"]
            if not is_int(pid) or not -(2**63) <= pid < 2**63:
                error(f"annotations[{k}].person_id", describe(pid), "a 64-bit integer person id (or null)")
    if listed > MAX_LISTED:
        report.error(file, "", f"{listed - MAX_LISTED} further PoseTrack21 field problems (not listed)",
                     "a file with fewer problems; fix the listed ones first")
    return ok


def read_posetrack21(doc: Any, file: str, name: str, report: Report, *, role: str,
                     exact_types: bool = False) -> Sequence | None:
    """Convert a parsed PoseTrack21 document into a :class:`Sequence` (None on errors).

    Every rule of the 2018 reader applies (GT: ``track_id`` and ``bbox_head`` on every person, as
    the PoseTrack21 kit reads both from every GT person, box-only persons included); in addition
    ``person_id`` must be an integer or null and ``has_labeled_person`` a flag.
    """
    extra_ok = isinstance(doc, dict) and _extra_field_problems(doc, file, report)
    seq = read_posetrack18(doc, file, name, report, role=role, exact_types=exact_types)
    if seq is None or not extra_ok:
        return None
    images, annotations = doc["images"], doc["annotations"]
    # The 2018 reader sorts persons by frame, keeping file order within a frame (stable sort).
    index_of_image = {image["id"]: i for i, image in enumerate(images)}
    frame_of = np.array([index_of_image[a["image_id"]] for a in annotations], dtype=np.intp)
    order = np.argsort(frame_of, kind="stable")
    raw_ids = [a.get("person_id") for a in annotations]
    person_ids = np.array([0 if p is None else p for p in raw_ids], dtype=np.int64)[order]
    given = np.array([p is not None for p in raw_ids], dtype=bool)[order]
    extra: dict[str, Any] = {**seq.extra, "person_ids": person_ids, "has_person_id": given}
    flags = [image.get("has_labeled_person") for image in images]
    if any(f is not None for f in flags):
        # No flag on an image: the frame has a labeled person when it has an annotation.
        annotated = np.zeros(len(images), bool)
        annotated[frame_of] = True
        extra["has_labeled_person"] = np.array(
            [annotated[i] if f is None else bool(f) for i, f in enumerate(flags)], dtype=bool
        )
    return replace(seq, format="posetrack21", extra=extra)


def sequence_to_posetrack21(seq: Sequence) -> dict:
    """The PoseTrack21 document of a sequence: the 2018 document plus ``person_id`` (where known)
    and ``has_labeled_person`` (kept from a PoseTrack21 file, else: the frame has a person)."""
    from .posetrack18 import sequence_to_posetrack18

    doc = sequence_to_posetrack18(seq)
    flags = seq.extra.get("has_labeled_person")
    if flags is None:
        flags = np.zeros(seq.num_frames, bool)
        flags[seq.person_frame] = True
    for image, flag in zip(doc["images"], flags):
        image["has_labeled_person"] = bool(flag)
    person_ids, given = seq.extra.get("person_ids"), seq.extra.get("has_person_id")
    if person_ids is not None and given is not None:
        for ann, pid, has in zip(doc["annotations"], person_ids, given):
            if has:
                ann["person_id"] = int(pid)
    return doc
