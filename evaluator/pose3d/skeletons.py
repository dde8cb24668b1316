"""Joint tables of the 3D tasks: body skeletons (``h36m17``, ``posetrack15``) and the 21-keypoint hand.

A body skeleton declares its joint names and its root as weights over joints (the root of
``posetrack15`` is the hip midpoint, as it has no pelvis joint).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evaluator.joints import JOINT_INDEX, JOINT_NAMES


@dataclass(frozen=True, eq=False)
class BodySkeleton:
    name: str
    joint_names: tuple[str, ...]
    root_weights: np.ndarray  # (J,) root = sum_j w_j X_j

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    def root(self, poses: np.ndarray) -> np.ndarray:
        """(..., J, D) -> (..., D): the weighted root point of every pose."""
        return np.einsum("j,...jd->...d", self.root_weights, poses)


H36M17_NAMES: tuple[str, ...] = (
    "pelvis",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_hip",
    "left_knee",
    "left_ankle",
    "spine",
    "thorax",
    "neck_nose",
    "head",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
)

_h36m_root = np.zeros(17)
_h36m_root[0] = 1.0
_pt_root = np.zeros(15)
_pt_root[[JOINT_INDEX["right_hip"], JOINT_INDEX["left_hip"]]] = 0.5


SKELETONS: dict[str, BodySkeleton] = {
    "h36m17": BodySkeleton("h36m17", H36M17_NAMES, _h36m_root),
    "posetrack15": BodySkeleton("posetrack15", JOINT_NAMES, _pt_root),
}

# ---- hand: 21 keypoints, root = wrist/palm ---------------------------------------------------
NUM_HAND_KEYPOINTS = 21
_FINGERS = ("thumb", "index", "middle", "ring", "little")
_THUMB = ("cmc", "mcp", "ip", "tip")
_FINGER = ("mcp", "pip", "dip", "tip")
HAND_KEYPOINT_NAMES: tuple[str, ...] = ("wrist",) + tuple(
    f"{finger}_{part}"
    for finger in _FINGERS
    for part in (_THUMB if finger == "thumb" else _FINGER)
)
HAND_ROOT = 0
# Bone j (j = 1..20) joins keypoint j to HAND_PARENTS[j]: 0 for finger bases, else j - 1.
HAND_PARENTS = np.array([-1] + [0 if j in (1, 5, 9, 13, 17) else j - 1 for j in range(1, 21)], dtype=np.intp)
HAND_BONES = np.arange(1, 21, dtype=np.intp)  # child keypoint of each of the 20 bones, in bone order
# Normalisation bone: bone 5, index MCP (keypoint 5) to the root.
HAND_NORMALISATION_KEYPOINT = 5
