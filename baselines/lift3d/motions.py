"""Motion sources for the lifting library, as named 3D points in mm (y up), mapped to benchmark skeletons.

Two sources: a CMU BVH clip (forward kinematics, CMU units of 1/0.45 inch = 56.44 mm) and a
synthetic motion library (a parametric body driven by periodic joint angles: walking, running,
waving, squatting, reaching, boxing). Both give the same named points, from which
``h36m17`` and ``posetrack15`` poses are read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evaluator.pose3d.skeletons import SKELETONS

from .bvh import BvhMotion, forward_kinematics, read_bvh

CMU_UNIT_MM = 25.4 / 0.45  # ASF ":units length 0.45" means 1 unit = 1/0.45 inch

SIDES = ("left", "right")
LIMBS = ("hip", "knee", "ankle", "shoulder", "elbow", "wrist")
POINT_NAMES: tuple[str, ...] = ("pelvis", "spine", "thorax", "neck", "nose", "head_top") + tuple(
    f"{side}_{limb}" for side in SIDES for limb in LIMBS
)

# Skeleton joint -> named point.
_SKELETON_POINTS = {
    "h36m17": {"spine": "spine", "thorax": "thorax", "neck_nose": "nose", "head": "head_top", "pelvis": "pelvis"},
    "posetrack15": {"head_bottom": "neck", "nose": "nose", "head_top": "head_top"},
}

# CMU joint (or end site) giving each named point; the nose is placed from the head's frame.
_CMU_POINTS = {
    "pelvis": "Hips", "spine": "Spine1", "thorax": "Neck1", "neck": "Head", "head_top": "Head_end",
    "left_hip": "LeftUpLeg", "left_knee": "LeftLeg", "left_ankle": "LeftFoot",
    "left_shoulder": "LeftArm", "left_elbow": "LeftForeArm", "left_wrist": "LeftHand",
    "right_hip": "RightUpLeg", "right_knee": "RightLeg", "right_ankle": "RightFoot",
    "right_shoulder": "RightArm", "right_elbow": "RightForeArm", "right_wrist": "RightHand",
}
# Nose in the head joint's local frame (CMU units; +z is forward in the T-pose, +y up).
_CMU_NOSE_OFFSET = np.array([0.0, 0.6, 1.4])


def to_skeleton(points: dict[str, np.ndarray], skeleton: str) -> np.ndarray:
    """Named points (each (F, 3)) -> (F, J, 3) poses of a benchmark skeleton."""
    table = _SKELETON_POINTS[skeleton]
    names = SKELETONS[skeleton].joint_names
    return np.stack([points[table.get(n, n)] for n in names], axis=1)


def cmu_points(motion: BvhMotion, frames: np.ndarray | slice = slice(None)) -> dict[str, np.ndarray]:
    """Named points (mm, y up) of a CMU BVH clip; raises KeyError naming a missing CMU joint."""
    positions, rotations = forward_kinematics(motion, frames)
    index = {n: i for i, n in enumerate(motion.names)}
    missing = [j for j in (*_CMU_POINTS.values(), "Head") if j not in index]
    if missing:
        raise KeyError(f"BVH lacks the CMU joints {missing}; expected the CMU skeleton (Hips, LeftUpLeg, ...)")
    points = {name: positions[:, index[j]] * CMU_UNIT_MM for name, j in _CMU_POINTS.items()}
    head = index["Head"]
    points["nose"] = (positions[:, head] + rotations[:, head] @ _CMU_NOSE_OFFSET) * CMU_UNIT_MM
    return points


def load_bvh_poses(path: str | Path, skeleton: str, *, step: int = 4, skip_first: int = 1) -> np.ndarray:
    """(F, J, 3) mm poses of a CMU BVH file, every ``step``-th frame after the first ``skip_first``
    (the CMU clips open with a T-pose)."""
    motion = read_bvh(path)
    return to_skeleton(cmu_points(motion, slice(skip_first, None, step)), skeleton)


# ---- synthetic motions -----------------------------------------------------------------------
_BODY = {"pelvis_height": 950.0, "hip_half_width": 95.0, "thigh": 440.0, "shin": 420.0, "spine": 240.0,
         "thorax": 250.0, "neck": 110.0, "head": 200.0, "shoulder_half_width": 175.0, "upper_arm": 290.0,
         "forearm": 260.0}
MOTION_KINDS = ("walk", "run", "wave", "squat", "reach", "box")


def _kind_angles(kind: str, phase: np.ndarray, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Joint angles (radians, (F,)) of one motion kind over the phase ``phase`` (radians)."""
    amp = rng.uniform(0.8, 1.2)
    zeros = np.zeros_like(phase)
    s, c = np.sin(phase), np.cos(phase)
    a = {k: zeros.copy() for k in ("lean", "twist", "l_hip", "r_hip", "l_knee", "r_knee", "l_sh", "r_sh", "l_abd", "r_abd",
                                   "l_elb", "r_elb", "drop")}
    a["l_abd"] += 0.15
    a["r_abd"] += 0.15
    if kind in ("walk", "run"):
        k = 1.6 if kind == "run" else 1.0
        a["l_hip"] = amp * k * 0.45 * s
        a["r_hip"] = -amp * k * 0.45 * s
        a["l_knee"] = amp * k * 0.5 * np.clip(-c, 0, None) + 0.1
        a["r_knee"] = amp * k * 0.5 * np.clip(c, 0, None) + 0.1
        a["l_sh"] = -amp * k * 0.4 * s
        a["r_sh"] = amp * k * 0.4 * s
        a["l_elb"] = a["r_elb"] = zeros + (1.4 if kind == "run" else 0.3)
        a["lean"] = zeros + (0.25 if kind == "run" else 0.05)
        a["drop"] = 20 * k * np.abs(c)
    elif kind == "wave":
        a["r_sh"] = zeros + 2.6 * amp
        a["r_abd"] = 0.4 + 0.4 * s
        a["r_elb"] = 0.6 + 0.5 * s
        a["twist"] = 0.1 * s
    elif kind == "squat":
        depth = 0.5 * (1 - c) * amp
        a["l_hip"] = a["r_hip"] = 1.4 * depth
        a["l_knee"] = a["r_knee"] = 2.0 * depth
        a["lean"] = 0.5 * depth
        a["l_sh"] = a["r_sh"] = 1.4 * depth
        a["drop"] = 420 * depth
    elif kind == "reach":
        a["l_sh"] = 1.2 + 0.9 * s * amp
        a["r_sh"] = 0.3 - 0.3 * s
        a["l_abd"] = 0.2 + 0.6 * np.clip(c, 0, None)
        a["lean"] = 0.3 + 0.3 * s
        a["twist"] = 0.4 * c
        a["l_elb"] = 0.2 + 0.3 * (1 - s)
    elif kind == "box":
        a["l_sh"] = 1.4 + 0.4 * s
        a["r_sh"] = 1.4 - 0.4 * s
        a["l_elb"] = 1.2 - 0.9 * np.clip(s, 0, None) * amp
        a["r_elb"] = 1.2 - 0.9 * np.clip(-s, 0, None) * amp
        a["twist"] = 0.35 * s
        a["l_knee"] = a["r_knee"] = zeros + 0.3
        a["l_hip"] = a["r_hip"] = zeros + 0.2
        a["lean"] = zeros + 0.15
    else:
        raise ValueError(f"unknown motion kind {kind!r}; expected one of {MOTION_KINDS}")
    return a


def synthetic_points(kind: str, num_frames: int, seed: int) -> dict[str, np.ndarray]:
    """Named points (mm, y up, facing +x, right side +z) of a synthetic motion clip."""
    rng = np.random.default_rng(seed)
    size = rng.uniform(0.9, 1.1)
    b = {k: v * size for k, v in _BODY.items()}
    cycles = rng.uniform(1.5, 3.0)
    phase = np.linspace(0, 2 * np.pi * cycles, num_frames) + rng.uniform(0, 2 * np.pi)
    a = _kind_angles(kind, phase, rng)
    f = num_frames
    up = np.array([0.0, 1.0, 0.0])
    fwd0 = np.array([1.0, 0.0, 0.0])
    right0 = np.array([0.0, 0.0, 1.0])
    pelvis = np.zeros((f, 3))
    pelvis[:, 1] = b["pelvis_height"] - a["drop"]
    points = {"pelvis": pelvis}
    # Torso: lean forward about the right axis, twist about the vertical.
    tw, ln = a["twist"], a["lean"]
    fwd = np.cos(tw)[:, None] * fwd0 + np.sin(tw)[:, None] * right0
    right = -np.sin(tw)[:, None] * fwd0 + np.cos(tw)[:, None] * right0
    trunk = np.cos(ln)[:, None] * up + np.sin(ln)[:, None] * fwd
    points["spine"] = pelvis + b["spine"] * trunk
    points["thorax"] = points["spine"] + b["thorax"] * trunk
    points["neck"] = points["thorax"] + b["neck"] * trunk
    points["head_top"] = points["neck"] + b["head"] * trunk
    points["nose"] = points["neck"] + 0.45 * b["head"] * trunk + 90 * size * fwd
    for side, sign in (("left", -1.0), ("right", 1.0)):
        p = side[0]
        hip = pelvis + sign * b["hip_half_width"] * right0
        thigh_dir = np.sin(a[f"{p}_hip"])[:, None] * fwd0 - np.cos(a[f"{p}_hip"])[:, None] * up
        knee = hip + b["thigh"] * thigh_dir
        shin_angle = a[f"{p}_hip"] - a[f"{p}_knee"]
        ankle = knee + b["shin"] * (np.sin(shin_angle)[:, None] * fwd0 - np.cos(shin_angle)[:, None] * up)
        shoulder = points["thorax"] + sign * b["shoulder_half_width"] * right + 0.1 * b["thorax"] * trunk
        flex, abd = a[f"{p}_sh"], a[f"{p}_abd"]
        down = -trunk
        arm_dir = (np.cos(flex) * np.cos(abd))[:, None] * down + (np.sin(flex) * np.cos(abd))[:, None] * fwd \
            + sign * np.sin(abd)[:, None] * right
        elbow = shoulder + b["upper_arm"] * arm_dir
        fore = flex + a[f"{p}_elb"]
        fore_dir = (np.cos(fore) * np.cos(abd))[:, None] * down + (np.sin(fore) * np.cos(abd))[:, None] * fwd \
            + sign * np.sin(abd)[:, None] * right
        wrist = elbow + b["forearm"] * fore_dir
        points.update({f"{side}_hip": hip, f"{side}_knee": knee, f"{side}_ankle": ankle, f"{side}_shoulder": shoulder,
                       f"{side}_elbow": elbow, f"{side}_wrist": wrist})
    return points


def synthetic_library_poses(skeleton: str, *, motions_per_kind: int = 4, num_frames: int = 120, seed: int = 0,
                            kinds: tuple[str, ...] = MOTION_KINDS) -> tuple[np.ndarray, np.ndarray]:
    """(P, J, 3) poses of the synthetic motion library and (P,) motion ids."""
    poses, ids = [], []
    for m, (kind, _rep) in enumerate((k, r) for k in kinds for r in range(motions_per_kind)):
        poses.append(to_skeleton(synthetic_points(kind, num_frames, seed * 1000 + m), skeleton))
        ids.append(np.full(num_frames, m))
    return np.concatenate(poses), np.concatenate(ids)
