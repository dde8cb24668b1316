"""Ground truth of a synthetic sequence as an ``evaluator.model.Sequence`` (PoseTrack 2018 layout).

Image ids follow PoseTrack 2018: ``10000000000 + vid * 10000 + frame`` (``frame_id`` equal to
the id, as in the official files); file names ``images/<split>/<name>/<frame:06d>.jpg``. Persons
are annotated only in labeled frames; each has a head box, the tight box of its annotated joints
and occlusion-aware visibility (2 visible, 1 occluded, 0 unannotated).
"""

from __future__ import annotations

import numpy as np

from evaluator.model import ABSENT, Sequence

from .labeling import annotated_persons, ignore_regions, visibility_codes
from .scene import Scene

IMAGE_ID_BASE = 10_000_000_000


def image_ids(vid: int, num_frames: int) -> np.ndarray:
    return IMAGE_ID_BASE + vid * 10_000 + np.arange(num_frames, dtype=np.int64)


def sequence_name(vid: int, split: str) -> str:
    return f"{vid:06d}_synth_{split}"


def ground_truth(scene: Scene, labeled: np.ndarray, vid: int, split: str) -> Sequence:
    name = sequence_name(vid, split)
    ids = image_ids(vid, scene.num_frames)
    annotated = annotated_persons(scene, labeled)
    codes = visibility_codes(scene)
    frame, person = np.nonzero(annotated)  # frame-major, then scene person order == track id order
    vis = codes[frame, person]
    keypoints = np.where((vis != ABSENT)[..., None], scene.joints[frame, person], np.nan)
    with np.errstate(invalid="ignore"):
        boxes = np.concatenate([np.nanmin(keypoints, axis=1), np.nanmax(keypoints, axis=1)], -1)
    persons = Sequence.empty_persons(len(frame))
    persons.update(
        person_frame=frame.astype(np.intp),
        track_ids=scene.track_id[person].astype(np.int64),
        keypoints=keypoints,
        visibility=vis.astype(np.int8),
        head_boxes=scene.head_boxes()[frame, person],
        boxes=boxes,
    )
    return Sequence(
        name=name,
        source=f"synthetic:{name}",
        image_ids=ids,
        frame_ids=ids.copy(),
        file_names=tuple(f"images/{split}/{name}/{f:06d}.jpg" for f in range(scene.num_frames)),
        is_labeled=labeled.copy(),
        ignore_regions=ignore_regions(scene, labeled, annotated),
        vid_id=f"{vid:06d}",
        format="posetrack18",
        has_occlusion_flags=True,
        **persons,
    )
