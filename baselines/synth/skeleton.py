"""Articulated body model: limb lengths, joint-angle limits and forward kinematics.

A person is a 3D kinematic tree in a right-handed body frame (x = the person's right, y = up,
z = forward, metres, origin on the ground under the pelvis). Joint angles (degrees) drive it:

- legs: hip flexion ``h`` (forward +), knee flexion ``k``; thigh direction ``(0, -cos h, sin h)``,
  shank direction ``(0, -cos(h - k), sin(h - k))`` (the knee bends backwards);
- torso: pitch ``p`` (bending forward +) and lateral lean ``l``; torso axis
  ``u = (sin l, cos l cos p, cos l sin p)``;
- arms: shoulder flexion ``s`` and abduction ``a``, upper arm
  ``d = (-u cos s + f sin s) cos a + side * r sin a`` in the torso frame (r right, f forward);
  elbow flexion ``e`` bends the forearm towards ``b`` (forward rotated up by the arm twist ``t``,
  made orthogonal to ``d``): ``forearm = d cos e + b sin e``.

Angles are clipped to :data:`ANGLE_LIMITS` before kinematics, so every pose is anatomically
plausible. The 15 output joints use the internal order of ``evaluator.joints``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evaluator.joints import JOINT_INDEX, NUM_JOINTS

# Anatomical ranges (degrees) of every angle channel; applied by :func:`clip_angles`.
ANGLE_LIMITS: dict[str, tuple[float, float]] = {
    "hip_flex": (-30.0, 120.0),
    "knee_flex": (0.0, 150.0),
    "shoulder_flex": (-60.0, 180.0),
    "shoulder_abd": (0.0, 170.0),
    "elbow_flex": (0.0, 150.0),
    "arm_twist": (-30.0, 100.0),
    "torso_pitch": (-10.0, 90.0),
    "torso_lean": (-30.0, 30.0),
}
SIDES = ("right", "left")
# Channels that exist once per side; the rest are whole-body channels.
SIDED_CHANNELS = ("hip_flex", "knee_flex", "shoulder_flex", "shoulder_abd", "elbow_flex", "arm_twist")
BODY_CHANNELS = ("torso_pitch", "torso_lean")


@dataclass(frozen=True)
class BodyShape:
    """Segment lengths (metres) of one person; defaults are a 1.75 m adult (anthropometric ratios)."""

    height: float = 1.75
    thigh: float = 0.44
    shank: float = 0.43
    ankle_height: float = 0.08
    hip_half_width: float = 0.10
    torso: float = 0.50
    shoulder_half_width: float = 0.19
    shoulder_drop: float = 0.04
    upper_arm: float = 0.30
    forearm: float = 0.27
    neck: float = 0.06
    head: float = 0.24  # head_bottom -> head_top
    nose_up: float = 0.11
    nose_forward: float = 0.10

    @staticmethod
    def sample(rng: np.random.Generator) -> BodyShape:
        """A random adult or teenager: overall height 1.45..1.95 m, +-6% per-segment variation."""
        height = float(rng.uniform(1.45, 1.95))
        k = height / 1.75
        base = BodyShape()
        jitter = rng.uniform(0.94, 1.06, size=13)
        names = (
            "thigh", "shank", "ankle_height", "hip_half_width", "torso", "shoulder_half_width",
            "shoulder_drop", "upper_arm", "forearm", "neck", "head", "nose_up", "nose_forward",
        )
        values = {n: getattr(base, n) * k * float(j) for n, j in zip(names, jitter)}
        return BodyShape(height=height, **values)


def clip_angles(angles: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Clip every channel (``"<side>_<name>"`` or body channel) to its anatomical range."""
    clipped = {}
    for key, values in angles.items():
        name = key.split("_", 1)[1] if key.startswith(SIDES) else key
        lo, hi = ANGLE_LIMITS[name]
        clipped[key] = np.clip(values, lo, hi)
    return clipped


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def forward_kinematics(
    angles: dict[str, np.ndarray], shape: BodyShape, pelvis_height: np.ndarray | None = None
) -> np.ndarray:
    """(T, 15, 3) body-frame joint positions for T frames of clipped angle channels (degrees).

    When ``pelvis_height`` is None the pelvis is placed so that the lower ankle stands
    ``shape.ankle_height`` above the ground (feet on the floor).
    """
    a = {k: np.deg2rad(v) for k, v in clip_angles(angles).items()}
    T = next(iter(a.values())).shape[0]
    out = np.zeros((T, NUM_JOINTS, 3))
    pitch, lean = a["torso_pitch"], a["torso_lean"]
    up = np.stack([np.sin(lean), np.cos(lean) * np.cos(pitch), np.cos(lean) * np.sin(pitch)], -1)
    right = np.broadcast_to(np.array([1.0, 0.0, 0.0]), up.shape)
    forward = _unit(np.cross(right, up))  # torso forward, orthogonal to up
    right = _unit(np.cross(up, forward))
    zeros = np.zeros(T)

    # Legs, relative to the pelvis centre.
    drops = []
    for side, sign in (("right", 1.0), ("left", -1.0)):
        h, k = a[f"{side}_hip_flex"], a[f"{side}_knee_flex"]
        hip = np.stack([np.full(T, sign * shape.hip_half_width), zeros, zeros], -1)
        knee = hip + shape.thigh * np.stack([zeros, -np.cos(h), np.sin(h)], -1)
        ankle = knee + shape.shank * np.stack([zeros, -np.cos(h - k), np.sin(h - k)], -1)
        out[:, JOINT_INDEX[f"{side}_hip"]] = hip
        out[:, JOINT_INDEX[f"{side}_knee"]] = knee
        out[:, JOINT_INDEX[f"{side}_ankle"]] = ankle
        drops.append(-ankle[:, 1])

    # Torso, head and arms.
    neck = shape.torso * up
    head_pitch = -0.5 * pitch  # people keep looking ahead while bending
    head_up = np.stack([np.sin(lean) * 0.5, np.cos(pitch + head_pitch), np.sin(pitch + head_pitch)], -1)
    head_up = _unit(head_up)
    head_fwd = _unit(np.cross(right, head_up))
    head_bottom = neck + shape.neck * up
    out[:, JOINT_INDEX["head_bottom"]] = head_bottom
    out[:, JOINT_INDEX["head_top"]] = head_bottom + shape.head * head_up
    out[:, JOINT_INDEX["nose"]] = head_bottom + shape.nose_up * head_up + shape.nose_forward * head_fwd
    for side, sign in (("right", 1.0), ("left", -1.0)):
        s, ab = a[f"{side}_shoulder_flex"], a[f"{side}_shoulder_abd"]
        e, tw = a[f"{side}_elbow_flex"], a[f"{side}_arm_twist"]
        shoulder = neck + sign * shape.shoulder_half_width * right - shape.shoulder_drop * up
        flex_dir = -up * np.cos(s)[:, None] + forward * np.sin(s)[:, None]
        upper = flex_dir * np.cos(ab)[:, None] + sign * right * np.sin(ab)[:, None]
        bend = forward * np.cos(tw)[:, None] + up * np.sin(tw)[:, None]
        bend = bend - np.sum(bend * upper, -1, keepdims=True) * upper
        # Degenerate when the bend direction is parallel to the arm: fall back to forward.
        weak = np.linalg.norm(bend, axis=-1) < 1e-3
        bend[weak] = forward[weak] - np.sum(forward[weak] * upper[weak], -1, keepdims=True) * upper[weak]
        bend = _unit(bend)
        elbow = shoulder + shape.upper_arm * upper
        wrist = elbow + shape.forearm * (upper * np.cos(e)[:, None] + bend * np.sin(e)[:, None])
        out[:, JOINT_INDEX[f"{side}_shoulder"]] = shoulder
        out[:, JOINT_INDEX[f"{side}_elbow"]] = elbow
        out[:, JOINT_INDEX[f"{side}_wrist"]] = wrist

    if pelvis_height is None:
        pelvis_height = np.maximum(drops[0], drops[1]) + shape.ankle_height
    out[:, :, 1] += np.asarray(pelvis_height, dtype=np.float64).reshape(-1, 1)
    return out
