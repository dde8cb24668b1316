"""Write the PoseTrack21-layout conformance cases of this folder (fixed seed, nothing copied).

    python tests/data/posetrack21/generate.py     # rewrites */gt and */pred

Layout of PoseTrack21's ``posetrack_data/<split>/<sequence>.json`` (its doc/dataset_structure.md):
``images`` with ``is_labeled``, ``has_labeled_person``, ``nframes``, ``frame_id``, ``vid_id``,
``file_name``, ``ignore_regions_x/_y``; ``annotations`` with ``bbox``, ``bbox_head``,
``category_id``, ``image_id``, ``id``, ``keypoints`` (17 x [x, y, v], ears (0, 0, 0)),
``person_id``, ``track_id``; persons with a box but no keypoints; submissions with ``scores``.
The coordinates are random draws of this script; the expected numbers come from the kit
(README.md beside this file).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
NAMES = ["nose", "head_bottom", "head_top", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
         "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee",
         "right_knee", "left_ankle", "right_ankle"]
# A standing person: offsets in head units from the head centre, per keypoint (ears unused).
TEMPLATE = np.array([[0, 0.3], [0, 0.9], [0, -0.9], [0, 0], [0, 0], [1.2, 1.4], [-1.2, 1.4], [1.6, 3.0],
                     [-1.6, 3.0], [1.8, 4.4], [-1.8, 4.4], [0.9, 4.8], [-0.9, 4.8], [1.0, 7.0], [-1.0, 7.0],
                     [1.0, 9.0], [-1.0, 9.0]])
SKELETON = [[16, 14], [14, 12], [17, 15], [15, 13], [12, 13], [6, 12], [7, 13], [6, 7], [6, 8], [7, 9], [8, 10],
            [9, 11], [2, 3], [1, 2], [1, 3], [2, 4], [3, 5], [4, 6], [5, 7]]
EARS = (3, 4)


def image_id(video: int, frame: int) -> int:
    return 10000000000 + video * 10000 + frame


def _round(values) -> list:
    return [round(float(v), 2) for v in values]


def person_keypoints(rng, centre, head, missing: float) -> np.ndarray:
    kp = np.zeros((17, 3))
    kp[:, :2] = centre + TEMPLATE * head + rng.normal(0, 0.05 * head, (17, 2))
    kp[:, 2] = 1
    drop = rng.random(17) < missing
    kp[drop] = 0
    kp[list(EARS)] = 0  # placeholders
    return kp


def write_sequence(case: Path, name: str, video: int, num_frames: int, labeled: list[int], people: list[dict],
                   rng, *, empty_pred_frames=(), empty_gt_frames=(), region_frame=None,
                   region=(0.0, 0.0, 110.0, 120.0)) -> None:
    """people: dicts with track, pid, start centre, velocity, head size, box_only, pred track ids per
    frame (a callable frame -> id or None), prediction noise."""
    gt_images, pr_images, gt_anns, pr_anns = [], [], [], []
    for f in range(num_frames):
        iid = image_id(video, f)
        file_name = f"images/val/{name}/{f:06d}.jpg"
        persons_here = [p for p in people if p["first"] <= f <= p["last"]]
        is_labeled = f in labeled
        in_region = is_labeled and f == region_frame
        gt_images.append({
            "is_labeled": is_labeled, "nframes": num_frames, "frame_id": iid, "id": iid, "vid_id": f"{video:06d}",
            "file_name": file_name, "has_labeled_person": bool(persons_here) and f not in empty_gt_frames,
            "ignore_regions_y": [[region[1], region[1], region[3], region[3]]] if in_region else [],
            "ignore_regions_x": [[region[0], region[2], region[2], region[0]]] if in_region else [],
        })
        pr_images.append({"file_name": file_name, "id": iid, "frame_id": iid})
        for k, p in enumerate(persons_here):
            centre = p["centre"] + p["velocity"] * f
            head = p["head"]
            if f not in empty_gt_frames:
                box_only = p["box_only"] or not is_labeled
                kp = np.zeros((17, 3)) if box_only else person_keypoints(rng, centre, head, p["missing"])
                gt_anns.append({
                    "bbox": _round([centre[0] - 2.5 * head, centre[1] - 1.5 * head, 5 * head, 11 * head]),
                    "bbox_head": _round([centre[0] - 0.6 * head, centre[1] - 1.0 * head, 1.2 * head, 2.0 * head]),
                    "category_id": 1, "image_id": iid, "id": iid * 100 + k,
                    "keypoints": [round(float(v), 2) if i % 3 < 2 else int(v) for i, v in enumerate(kp.ravel())],
                    "person_id": p["pid"], "track_id": p["track"],
                })
            track = p["pred_track"](f)
            if track is None or f in empty_pred_frames or p["box_only"]:
                continue
            kp = np.zeros((17, 3))
            kp[:, :2] = centre + TEMPLATE * head + rng.normal(0, p["noise"] * head, (17, 2))
            kp[:, 2] = 1
            kp[rng.random(17) < 0.08] = 0
            scores = np.where(kp[:, 2] > 0, rng.uniform(0.3, 1.0, 17), 0.0)
            pr_anns.append({
                "bbox": _round([centre[0] - 2.5 * head, centre[1] - 1.5 * head, 5 * head, 11 * head]),
                "image_id": iid, "keypoints": [round(float(v), 2) for v in kp.ravel()],
                "scores": _round(scores), "person_id": p["pid"], "track_id": track,
            })
        if f not in empty_pred_frames and is_labeled and rng.random() < 0.5:  # a spurious detection
            centre = np.array([rng.uniform(300, 500), rng.uniform(60, 120)])
            kp = np.zeros((17, 3))
            kp[:, :2] = centre + TEMPLATE * 12 + rng.normal(0, 2, (17, 2))
            kp[:, 2] = 1
            pr_anns.append({"bbox": _round([centre[0] - 30, centre[1] - 18, 60, 132]), "image_id": iid,
                            "keypoints": [round(float(v), 2) for v in kp.ravel()],
                            "scores": _round(rng.uniform(0.05, 0.3, 17)), "person_id": -1, "track_id": 90 + f})
    categories = [{"supercategory": "person", "id": 1, "name": "person", "keypoints": NAMES, "skeleton": SKELETON}]
    for sub, doc in (("gt", {"images": gt_images, "annotations": gt_anns, "categories": categories}),
                     ("pred", {"images": pr_images, "annotations": pr_anns})):
        (case / sub).mkdir(parents=True, exist_ok=True)
        (case / sub / f"{name}.json").write_text(json.dumps(doc, indent=1) + "\n")


def person(track, pid, first, last, centre, velocity, head, pred_track, *, box_only=False, noise=0.12,
           missing=0.1) -> dict:
    return {"track": track, "pid": pid, "first": first, "last": last, "centre": np.array(centre, float),
            "velocity": np.array(velocity, float), "head": head, "pred_track": pred_track, "box_only": box_only,
            "noise": noise, "missing": missing}


def main() -> None:
    rng = np.random.default_rng(2021)
    basic = HERE / "basic"
    write_sequence(basic, "000001_bonn_test", 1, 8, [0, 2, 3, 4, 6], [
        person(0, 1024, 0, 7, [80, 60], [3, 0], 14, lambda f: 5),
        person(1, 1025, 0, 7, [200, 70], [-2, 1], 16, lambda f: 6 if f < 4 else 7, noise=0.18),
        person(2, 1026, 2, 7, [320, 40], [0, 0], 10, lambda f: None),  # box only, never predicted
        person(3, 1027, 0, 5, [160, 50], [1, 0], 12, lambda f: 6 if f >= 4 else 8, noise=0.25, missing=0.3),
    ], rng, region_frame=3)
    write_sequence(basic, "000002_mpii_test", 2, 6, [1, 2, 3, 5], [
        person(0, 2001, 0, 5, [100, 80], [2, 2], 18, lambda f: 1 if f % 2 else 2, noise=0.1),
        person(4, 2002, 1, 5, [260, 90], [-3, 0], 15, lambda f: 3),
        person(5, 2003, 0, 5, [40, 20], [0, 1], 9, lambda f: None, box_only=True),
    ], rng)
    empty = HERE / "empty_frames"
    write_sequence(empty, "000003_bonn_test", 3, 5, [0, 1, 2, 4], [
        person(0, 3001, 0, 4, [90, 70], [2, 0], 15, lambda f: 1),
        person(1, 3002, 0, 3, [220, 60], [0, 2], 13, lambda f: 2, noise=0.2),
    ], rng, empty_pred_frames=(1,))
    crowded = HERE / "crowded"  # persons closer than the gate: frames need the kit's Hungarian
    write_sequence(crowded, "000004_mpii_test", 4, 7, [0, 1, 2, 3, 4, 5, 6], [
        person(0, 4001, 0, 6, [120, 60], [1, 0], 14, lambda f: 1 if f < 3 else 2, noise=0.2),
        person(1, 4002, 0, 6, [123, 62], [0, 0.5], 14, lambda f: 2 if f < 3 else 1, noise=0.2),
        person(2, 4003, 0, 6, [300, 80], [-1, 0], 12, lambda f: 3, noise=0.15),
        person(3, 4004, 1, 6, [302, 81], [-1, 0.2], 12, lambda f: 4 if f % 3 else 5, noise=0.3, missing=0.2),
    ], rng, region_frame=2, region=(270.0, 55.0, 335.0, 200.0))  # covers persons 2 and 3 whole


if __name__ == "__main__":
    main()
