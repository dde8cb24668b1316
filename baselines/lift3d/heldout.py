"""Held-out evaluation data for the lifter: library poses minus a test block, test poses seen by
random perspective cameras, with Gaussian 2D noise.

Random camera: looks at the root from distance 3.5..6 m, elevation -5..45 deg, any azimuth,
roll -5..5 deg; fx = fy in 900..1400 px, principal point near (640, 360).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evaluator.pose3d.skeletons import SKELETONS

from .library import camera_rotation


@dataclass(frozen=True, eq=False)
class Views:
    points_2d: np.ndarray  # (N, J, 2) px, noise-free
    intrinsics: np.ndarray  # (N, 4)
    poses_cam: np.ndarray  # (N, J, 3) mm, camera coordinates (the GT)


def _roll(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(angle.shape + (3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1], out[:, 2, 2] = c, -s, s, c, 1.0
    return out


def random_views(poses: np.ndarray, skeleton: str, rng: np.random.Generator) -> Views:
    """Each pose (N, J, 3) mm, y up, seen by its own random perspective camera."""
    n = poses.shape[0]
    centred = poses - SKELETONS[skeleton].root(poses)[:, None, :]
    elevation = rng.uniform(-5, 45, n)
    azimuth = rng.uniform(0, 360, n)
    rotation = _roll(np.radians(rng.uniform(-5, 5, n))) @ camera_rotation(elevation, azimuth)
    distance = rng.uniform(3500, 6000, n)
    cam = np.einsum("nde,nje->njd", rotation, centred)
    cam[..., 2] += distance[:, None]
    cam[..., :2] += rng.uniform(-300, 300, (n, 1, 2))  # subject off the optical axis
    fx = rng.uniform(900, 1400, n)
    intrinsics = np.stack([fx, fx, 640 + rng.uniform(-10, 10, n), 360 + rng.uniform(-10, 10, n)], axis=1)
    uv = intrinsics[:, None, :2] * cam[..., :2] / cam[..., 2:3] + intrinsics[:, None, 2:]
    return Views(uv, intrinsics, cam)


def contiguous_blocks(num_poses: int, num_blocks: int) -> np.ndarray:
    """(num_poses,) block id of each pose in time order (held-out motions of a single clip)."""
    return np.minimum(np.arange(num_poses) * num_blocks // max(num_poses, 1), num_blocks - 1)


def sequence_camera(poses: np.ndarray, skeleton: str, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One random perspective camera for a whole clip (the body-3d format has one per sequence):
    rotation (3, 3), translation (3,) and intrinsics (4,), looking at the clip's mean root."""
    centre = SKELETONS[skeleton].root(poses).mean(axis=0)
    rotation = _roll(np.radians(rng.uniform(-5, 5, 1))) @ camera_rotation(rng.uniform(-5, 45, 1), rng.uniform(0, 360, 1))
    translation = np.array([rng.uniform(-300, 300), rng.uniform(-300, 300), rng.uniform(3500, 6000)]) - rotation[0] @ centre
    fx = rng.uniform(900, 1400)
    return rotation[0], translation, np.array([fx, fx, 640 + rng.uniform(-10, 10), 360 + rng.uniform(-10, 10)])


def write_body_split(out_dir, *, skeleton: str = "h36m17", num_sequences: int = 6, frames_per_sequence: int = 60,
                     seed: int = 1, sigma_2d: float = 5.0) -> tuple:
    """Write ``gt/`` (joints_3d and joints_2d) and ``evidence/`` (noisy joints_2d only) body-3d files.

    Clips are synthetic motions drawn with ``seed`` (the default lifting library uses seed 0, so
    the split's motions are held out from it), one per motion kind in turn, each seen by its own
    fixed random camera.
    """
    from pathlib import Path

    from evaluator.pose3d.formats import BodySequence, write_body3d

    from .motions import MOTION_KINDS, synthetic_points, to_skeleton

    out_dir = Path(out_dir)
    gt_dir, ev_dir = out_dir / "gt", out_dir / "evidence"
    gt_dir.mkdir(parents=True, exist_ok=True)
    ev_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    for s in range(num_sequences):
        kind = MOTION_KINDS[s % len(MOTION_KINDS)]
        world = to_skeleton(synthetic_points(kind, frames_per_sequence, seed * 1000 + 500 + s), skeleton)
        rotation, translation, intrinsics = sequence_camera(world, skeleton, rng)
        cam = world @ rotation.T + translation
        uv = intrinsics[:2] * cam[..., :2] / cam[..., 2:] + intrinsics[2:]
        frames = np.arange(frames_per_sequence, dtype=np.int64)
        tracks = np.ones(frames_per_sequence, dtype=np.int64)
        name = f"body_{s:04d}_{kind}"
        gt = BodySequence(name, "synthetic", skeleton, intrinsics, frames, frames, tracks, cam, uv)
        write_body3d(gt, gt_dir / f"{name}.json")
        noisy = uv + rng.normal(size=uv.shape) * sigma_2d
        evidence = BodySequence(name, "synthetic", skeleton, intrinsics, frames, frames, tracks,
                                np.full_like(cam, np.nan), noisy)
        write_body3d(evidence, ev_dir / f"{name}.json")
    return gt_dir, ev_dir
