"""The lifting pipeline: 2D poses + intrinsics -> 3D poses in camera coordinates (mm), in batches.

Per pose: K nearest library entries (kd-tree on normalised 2D), their 3D poses rotated into their
virtual cameras, camera fit to all K, PCA of the K poses (80 % variance), joint pose + camera
fit with the PCA prior (alpha). See ``library`` and ``fit`` for the formulas.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from .fit import fit_camera, fit_pose, pca_models
from .library import PoseLibrary


@dataclass(frozen=True)
class LiftConfig:
    k: int = 256
    eps: float = 0.1  # kd-tree approximation: neighbours within (1 + eps) of the true k-th distance
    alpha: float = 1.0
    keep_variance: float = 0.8
    iterations: int = 15
    batch: int = 64  # poses fitted together (memory: batch x k x joints x 2 x 6 doubles)
    camera_on_mean: bool = True  # fit the camera to the mean of the K poses (False: to all K, ~20x slower)


@dataclass(frozen=True, eq=False)
class LiftResult:
    poses_3d: np.ndarray  # (N, J, 3) mm, camera coordinates
    entries: np.ndarray  # (N, k) retrieved library entries, nearest first
    components: np.ndarray  # (N,) PCA components kept


def lift(library: PoseLibrary, points_2d: np.ndarray, intrinsics: np.ndarray, config: LiftConfig = LiftConfig()) -> LiftResult:
    """Lift (N, J, 2) pixel poses with per-pose intrinsics (N, 4) fx, fy, cx, cy (on one core)."""
    # Many small LAPACK calls: BLAS threads only add contention (7x slower eigh on 2 busy cores).
    with threadpool_limits(1):
        return _lift(library, points_2d, intrinsics, config)


def _lift(library: PoseLibrary, points_2d: np.ndarray, intrinsics: np.ndarray, config: LiftConfig) -> LiftResult:
    n, j, _ = points_2d.shape
    if n == 0:
        return LiftResult(np.empty((0, j, 3)), np.empty((0, config.k), dtype=np.intp), np.empty(0, dtype=np.intp))
    k = min(config.k, library.size)
    entries = library.query(points_2d, k=k, eps=config.eps)
    poses = np.empty((n, j, 3))
    kept = np.empty(n, dtype=np.intp)
    for start in range(0, n, config.batch):
        sl = slice(start, start + config.batch)
        neighbours = library.view_aligned(entries[sl])
        rotation, translation = fit_camera(neighbours, points_2d[sl], intrinsics[sl], iterations=config.iterations,
                                           use_mean=config.camera_on_mean)
        models = pca_models(neighbours, config.keep_variance)
        poses[sl], _ = fit_pose(models, rotation, translation, points_2d[sl], intrinsics[sl], alpha=config.alpha,
                                iterations=config.iterations)
        kept[sl] = models.kept
    return LiftResult(poses, entries, kept)
