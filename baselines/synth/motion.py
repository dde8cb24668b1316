"""Motion model: joint-angle trajectories and root motion for six activities.

Each activity is a periodic gait or gesture with per-person frequency, phase and amplitude, plus
smooth random perturbations (a sum of three low-frequency sinusoids per channel, ~4 deg), so no
two people move alike. Angles are degrees (channels of :mod:`baselines.synth.skeleton`); the
root moves along the facing direction at ``speed`` m/s and turns at ``yaw_rate`` rad/s.

Cyclic gaits follow the textbook shape: for phase ``w t + phi`` the same-side hip flexes
``h0 + A sin(.)``, the opposite leg is half a cycle later, the knee flexes most during swing
(``k0 + K ((1 + sin(. + pi/2)) / 2)^2``) and each arm swings against its leg.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .skeleton import BODY_CHANNELS, SIDED_CHANNELS

ACTIVITIES = ("walking", "running", "waving", "bending", "sitting", "dancing")
# How often each activity is drawn for a foreground person (PoseTrack is mostly everyday motion).
ACTIVITY_WEIGHTS = np.array([0.34, 0.12, 0.12, 0.12, 0.14, 0.16])
MOVING = {"walking": True, "running": True, "waving": False, "bending": False, "sitting": False, "dancing": False}


@dataclass(frozen=True, eq=False)
class Motion:
    """One person's motion over T frames."""

    activity: str
    angles: dict[str, np.ndarray]  # channel -> (T,) degrees, unclipped
    speed: float  # m/s along the facing direction
    yaw_rate: np.ndarray  # (T,) rad/s
    bob: np.ndarray  # (T,) m, vertical root offset
    pelvis_height: np.ndarray | None  # (T,) m when fixed (sitting), else feet on the floor


def _perturbation(t: np.ndarray, rng: np.random.Generator, amplitude: float) -> np.ndarray:
    freqs = rng.uniform(0.05, 0.6, size=3)
    phases = rng.uniform(0, 2 * np.pi, size=3)
    amps = rng.normal(0, amplitude, size=3)
    return np.sum(amps[:, None] * np.sin(2 * np.pi * freqs[:, None] * t[None, :] + phases[:, None]), 0)


def _gait(t, rng, freq, hip_amp, hip0, knee_amp, knee0, arm_amp, elbow0, pitch):
    w = 2 * np.pi * freq
    phi = rng.uniform(0, 2 * np.pi)
    ph_r, ph_l = w * t + phi, w * t + phi + np.pi
    swing = lambda ph: ((1 + np.sin(ph + np.pi / 2)) / 2) ** 2  # noqa: E731 - knee peaks in swing
    return {
        "right_hip_flex": hip0 + hip_amp * np.sin(ph_r),
        "left_hip_flex": hip0 + hip_amp * np.sin(ph_l),
        "right_knee_flex": knee0 + knee_amp * swing(ph_r),
        "left_knee_flex": knee0 + knee_amp * swing(ph_l),
        "right_shoulder_flex": -arm_amp * np.sin(ph_r),
        "left_shoulder_flex": -arm_amp * np.sin(ph_l),
        "right_shoulder_abd": np.full_like(t, 8.0),
        "left_shoulder_abd": np.full_like(t, 8.0),
        "right_elbow_flex": elbow0 + 0.3 * elbow0 * (1 + np.sin(ph_r + 0.5)),
        "left_elbow_flex": elbow0 + 0.3 * elbow0 * (1 + np.sin(ph_l + 0.5)),
        "right_arm_twist": np.zeros_like(t),
        "left_arm_twist": np.zeros_like(t),
        "torso_pitch": np.full_like(t, pitch),
        "torso_lean": np.zeros_like(t),
    }


def activity_motion(activity: str, t: np.ndarray, rng: np.random.Generator) -> Motion:
    """Angle channels and root motion of ``activity`` at times ``t`` (seconds)."""
    s = rng.uniform(0.85, 1.15)  # per-person tempo and amplitude
    zeros = np.zeros_like(t)
    pelvis = None
    yaw_rate = zeros.copy()
    if activity == "walking":
        freq = 0.9 * s
        angles = _gait(t, rng, freq, 24 * s, 6, 38, 5, 20 * s, 18, 4)
        speed = 1.3 * s
        bob = 0.02 * np.sin(4 * np.pi * freq * t)
        yaw_rate = np.full_like(t, rng.normal(0, 0.05))
    elif activity == "running":
        freq = 1.4 * s
        angles = _gait(t, rng, freq, 38 * s, 18, 95, 15, 40 * s, 80, 12)
        speed = 3.4 * s
        bob = 0.05 * np.abs(np.sin(2 * np.pi * freq * t))
        yaw_rate = np.full_like(t, rng.normal(0, 0.05))
    elif activity == "waving":
        freq = 1.5 * s
        hand = rng.integers(2)  # 0: right hand waves, 1: left
        wave = np.sin(2 * np.pi * freq * t + rng.uniform(0, 2 * np.pi))
        angles = _gait(t, rng, 0.0, 0, 2, 0, 3, 0, 12, 2)
        wav, rest = ("right", "left") if hand == 0 else ("left", "right")
        angles[f"{wav}_shoulder_abd"] = 95 + 15 * wave
        angles[f"{wav}_shoulder_flex"] = 20 + zeros
        angles[f"{wav}_arm_twist"] = 90 + zeros
        angles[f"{wav}_elbow_flex"] = 55 + 30 * wave
        angles[f"{rest}_elbow_flex"] = 10 + zeros
        angles["torso_lean"] = 4 * np.sin(np.pi * freq * t)
        speed, bob = 0.0, zeros
    elif activity == "bending":
        freq = 0.22 * s
        cycle = (1 - np.cos(2 * np.pi * freq * t + rng.uniform(0, 2 * np.pi))) / 2
        angles = _gait(t, rng, 0.0, 0, 0, 0, 4, 0, 8, 0)
        pitch = 5 + 75 * cycle
        angles["torso_pitch"] = pitch
        # Arms hang under gravity: relative to the torso they flex by the torso pitch.
        angles["right_shoulder_flex"] = pitch * 0.9
        angles["left_shoulder_flex"] = pitch * 0.9 + 5
        angles["right_knee_flex"] = 4 + 25 * cycle
        angles["left_knee_flex"] = 4 + 25 * cycle
        angles["right_hip_flex"] = 12 * cycle
        angles["left_hip_flex"] = 12 * cycle
        speed, bob = 0.0, zeros
    elif activity == "sitting":
        angles = _gait(t, rng, 0.0, 0, 88, 0, 88, 0, 60, 6)
        angles["right_shoulder_flex"] = 30 + zeros
        angles["left_shoulder_flex"] = 30 + zeros
        # Occasional gesture with one forearm.
        angles["right_elbow_flex"] = 60 + 35 * np.clip(np.sin(2 * np.pi * 0.3 * s * t + rng.uniform(0, 6)), 0, 1)
        pelvis = np.full_like(t, 0.47 + rng.uniform(-0.03, 0.03))
        speed, bob = 0.0, zeros
    elif activity == "dancing":
        freq = rng.uniform(0.8, 1.6)
        w = 2 * np.pi * freq
        phi = rng.uniform(0, 2 * np.pi, size=4)
        angles = _gait(t, rng, freq, 18, 10, 35, 15, 0, 40, 5)
        angles["right_shoulder_abd"] = 70 + 60 * np.sin(w * t + phi[0])
        angles["left_shoulder_abd"] = 70 + 60 * np.sin(w * t + phi[1])
        angles["right_shoulder_flex"] = 40 * np.sin(0.5 * w * t + phi[2])
        angles["left_shoulder_flex"] = 40 * np.sin(0.5 * w * t + phi[3])
        angles["right_elbow_flex"] = 50 + 40 * np.sin(w * t + phi[1])
        angles["left_elbow_flex"] = 50 + 40 * np.sin(w * t + phi[0])
        angles["right_arm_twist"] = 45 + zeros
        angles["left_arm_twist"] = 45 + zeros
        angles["torso_lean"] = 12 * np.sin(w * t + phi[2])
        speed = 0.0
        bob = 0.05 * np.abs(np.sin(w * t))
        yaw_rate = 1.2 * np.sin(0.25 * w * t + phi[3])
    else:
        raise ValueError(f"unknown activity {activity!r}; expected one of {ACTIVITIES}")
    for name in SIDED_CHANNELS:
        for side in ("right", "left"):
            angles[f"{side}_{name}"] = angles[f"{side}_{name}"] + _perturbation(t, rng, 4.0)
    for name in BODY_CHANNELS:
        angles[name] = angles[name] + _perturbation(t, rng, 2.0)
    return Motion(activity, angles, float(speed), yaw_rate, bob, pelvis)
