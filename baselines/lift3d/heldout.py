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
