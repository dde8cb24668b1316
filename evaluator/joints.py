"""The 15 evaluated PoseTrack joints, their names, table columns and file-format index maps.

Internal joint order is the PoseTrack 2017 / MPII id order used by the official evaluator
(``poseval``): 0 right_ankle ... 14 head_top. Every array with a joint axis uses it.
"""

from __future__ import annotations

import numpy as np

NUM_JOINTS = 15

# Internal order == PoseTrack 2017 point ids 0..14 (poseval's order).
JOINT_NAMES: tuple[str, ...] = (
    "right_ankle",
    "right_knee",
    "right_hip",
    "left_hip",
    "left_knee",
    "left_ankle",
    "right_wrist",
    "right_elbow",
    "right_shoulder",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "head_bottom",
    "nose",
    "head_top",
)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}

# PoseTrack 2018 keypoint list (categories[0].keypoints), 17 entries; ears are never labeled.
POSETRACK18_KEYPOINTS: tuple[str, ...] = (
    "nose",
    "head_bottom",
    "head_top",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
)
# For each internal joint, its index among the 17 PoseTrack 2018 keypoints.
POSETRACK18_FROM_INTERNAL = np.array(
    [POSETRACK18_KEYPOINTS.index(name) for name in JOINT_NAMES], dtype=np.intp
)

# PoseTrack 2018 skeleton (1-based keypoint indices), as in the official files.
POSETRACK18_SKELETON: tuple[tuple[int, int], ...] = (
    (16, 14), (14, 12), (17, 15), (15, 13), (12, 13), (6, 12), (7, 13), (6, 7), (6, 8),
    (7, 9), (8, 10), (9, 11), (2, 3), (1, 2), (1, 3), (2, 4), (3, 5), (4, 6), (5, 7),
)

# Table columns of the official tables; Total is the mean over the 15 joints, not the columns.
COLUMN_GROUPS: dict[str, tuple[int, ...]] = {
    "Head": (JOINT_INDEX["head_top"], JOINT_INDEX["head_bottom"], JOINT_INDEX["nose"]),
    "Shou": (JOINT_INDEX["right_shoulder"], JOINT_INDEX["left_shoulder"]),
    "Elb": (JOINT_INDEX["right_elbow"], JOINT_INDEX["left_elbow"]),
    "Wri": (JOINT_INDEX["right_wrist"], JOINT_INDEX["left_wrist"]),
    "Hip": (JOINT_INDEX["right_hip"], JOINT_INDEX["left_hip"]),
    "Knee": (JOINT_INDEX["right_knee"], JOINT_INDEX["left_knee"]),
    "Ankl": (JOINT_INDEX["right_ankle"], JOINT_INDEX["left_ankle"]),
}

# Left/right mirror of each internal joint (for flips and left/right confusions).
MIRROR = np.array(
    [
        JOINT_INDEX[n.replace("left_", "@").replace("right_", "left_").replace("@", "right_")]
        for n in JOINT_NAMES
    ],
    dtype=np.intp,
)
