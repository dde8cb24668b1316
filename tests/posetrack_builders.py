"""Tiny hand-built PoseTrack 2018 documents for tests (numbers easy to check by hand).

A person is a fixed 15-joint template translated to (cx, cy); its head box is 40 x 30 px, so
the head size is 0.6 * 50 = 30 px and the PCKh@0.5 threshold is 15 px.
"""

from __future__ import annotations

import json
from pathlib import Path

from evaluator.joints import JOINT_NAMES, POSETRACK18_KEYPOINTS

# Internal joint offsets (dx, dy) from the person centre, in JOINT_NAMES order.
TEMPLATE = {
    "right_ankle": (-10, 120), "right_knee": (-10, 80), "right_hip": (-10, 40),
    "left_hip": (10, 40), "left_knee": (10, 80), "left_ankle": (10, 120),
    "right_wrist": (-40, 40), "right_elbow": (-30, 15), "right_shoulder": (-20, -10),
    "left_shoulder": (20, -10), "left_elbow": (30, 15), "left_wrist": (40, 40),
    "head_bottom": (0, -15), "nose": (0, -30), "head_top": (0, -50),
}
HEAD_SIZE = 30.0


def person(track_id, cx, cy, *, score=None, joint_score=0.9, drop=(), shift=(0.0, 0.0), visibility=1,
           occluded=(), head=True, scores=True):
    """One PoseTrack 2018 annotation; ``drop`` leaves joints out, ``shift`` moves all joints."""
    kp = []
    sc = []
    for name in POSETRACK18_KEYPOINTS:
        if name not in JOINT_NAMES or name in drop:
            kp += [0, 0, 0]
            sc.append(0.0)
            continue
        dx, dy = TEMPLATE[name]
        v = 1 if name in occluded else visibility
        kp += [cx + dx + shift[0], cy + dy + shift[1], v]
        sc.append(joint_score)
    ann = {"track_id": track_id, "category_id": 1, "keypoints": kp}
    if scores:
        ann["scores"] = sc
    if head:
        ann["bbox_head"] = [cx - 20, cy - 65, 40, 30]
    if score is not None:
        ann["score"] = score
    return ann


def sequence(frames, *, vid=1, labeled=None, ignore=None):
    """A 2018 document: ``frames`` is a list of lists of annotations (one list per frame)."""
    images, annotations = [], []
    for f, people in enumerate(frames):
        image_id = 10_000_000_000 + vid * 10_000 + f
        image = {
            "id": image_id, "frame_id": image_id, "vid_id": f"{vid:06d}", "nframes": len(frames),
            "file_name": f"images/val/{vid:06d}_mpii_test/{f:06d}.jpg",
            "is_labeled": True if labeled is None else bool(labeled[f]),
        }
        if ignore and f in ignore:
            image["ignore_regions_x"] = [[p[0] for p in poly] for poly in ignore[f]]
            image["ignore_regions_y"] = [[p[1] for p in poly] for poly in ignore[f]]
        images.append(image)
        for k, ann in enumerate(people):
            annotations.append({**ann, "image_id": image_id, "id": image_id * 100 + k})
    return {
        "images": images,
        "annotations": annotations,
        "categories": [{"name": "person", "supercategory": "person", "id": 1, "keypoints": list(POSETRACK18_KEYPOINTS), "skeleton": []}],
    }


def write(folder: Path, docs: dict[str, dict]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, doc in docs.items():
        (folder / f"{name}.json").write_text(json.dumps(doc))
    return folder
