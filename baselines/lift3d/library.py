"""The retrieval library: normalised 3D poses seen by 120 orthographic virtual cameras, in a kd-tree.

* Pose normalisation: root (skeleton root: pelvis or hip midpoint) at the origin, then a
  rotation about the vertical (y) so that the body faces +x; the facing direction is
  ``f = a x up`` with ``a`` the horizontal part of (left_hip - right_hip) + (left_shoulder -
  right_shoulder).
* Virtual cameras: elevation e in {0, 15, ..., 60} deg, azimuth in {0, 15, ..., 345} deg
  (5 x 24 = 120); camera axes (rows of R): z = -d (looking at the origin from direction
  d = (cos e cos az, sin e, cos e sin az)), x = z x up (image right), y = z x x (image down).
* Orthographic projection (first two camera coordinates), then 2D normalisation:
  ``q = (p - c) / h`` with c the centre of the 2D bounding box and h half its height, so
  y spans [-1, 1] and x keeps the aspect ratio.
* Retrieval: a kd-tree (scipy cKDTree) over the flattened normalised 2D poses; a query
  returns the K nearest (pose, camera) pairs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from evaluator.pose3d.skeletons import SKELETONS

from .. import fpmath

ELEVATIONS_DEG = np.arange(0.0, 61.0, 15.0)
AZIMUTHS_DEG = np.arange(0.0, 360.0, 15.0)
UP = np.array([0.0, 1.0, 0.0])


def _pairs(skeleton: str) -> tuple[np.ndarray, np.ndarray]:
    names = SKELETONS[skeleton].joint_names
    left = [names.index(n) for n in ("left_hip", "left_shoulder")]
    right = [names.index(n) for n in ("right_hip", "right_shoulder")]
    return np.array(left), np.array(right)


def facing_angles(poses: np.ndarray, skeleton: str) -> np.ndarray:
    """(N,) heading psi of each pose: its facing direction is (cos psi, 0, sin psi)."""
    left, right = _pairs(skeleton)
    across = (poses[:, left] - poses[:, right]).sum(axis=1)
    across[:, 1] = 0.0
    forward = np.cross(across, UP)
    return fpmath.arctan2(forward[:, 2], forward[:, 0])


def yaw_rotations(psi: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations about +y taking (cos psi, 0, sin psi) to +x."""
    c, s = np.cos(psi), np.sin(psi)
    out = np.zeros(psi.shape + (3, 3))
    out[:, 0, 0] = c
    out[:, 0, 2] = s
    out[:, 1, 1] = 1.0
    out[:, 2, 0] = -s
    out[:, 2, 2] = c
    return out


def normalise_poses(poses: np.ndarray, skeleton: str) -> np.ndarray:
    """Root at the origin, facing +x (y stays up)."""
    centred = poses - SKELETONS[skeleton].root(poses)[:, None, :]
    rot = yaw_rotations(facing_angles(centred, skeleton))
    return np.einsum("nde,nje->njd", rot, centred)


def camera_rotation(elevation_deg: float | np.ndarray, azimuth_deg: float | np.ndarray) -> np.ndarray:
    """(..., 3, 3) world-to-camera rotations of cameras looking at the origin (module docstring)."""
    e, a = np.radians(elevation_deg), np.radians(azimuth_deg)
    d = np.stack(np.broadcast_arrays(np.cos(e) * np.cos(a), np.sin(e), np.cos(e) * np.sin(a)), axis=-1)
    z = -d
    x = np.cross(z, UP)
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-2)


def virtual_cameras() -> np.ndarray:
    """(120, 3, 3): elevations 0..60 deg x azimuths 0..345 deg, 15 deg steps."""
    e, a = np.meshgrid(ELEVATIONS_DEG, AZIMUTHS_DEG, indexing="ij")
    return camera_rotation(e.ravel(), a.ravel())


def normalise_2d(points: np.ndarray) -> np.ndarray:
    """(N, J, 2) -> (N, J, 2): bounding-box centre at 0, y spanning [-1, 1]."""
    lo, hi = points.min(axis=1), points.max(axis=1)
    centre = (lo + hi) / 2
    half_height = np.maximum((hi[:, 1] - lo[:, 1]) / 2, 1e-9)
    return (points - centre[:, None, :]) / half_height[:, None, None]


@dataclass(frozen=True, eq=False)
class PoseLibrary:
    skeleton: str
    poses: np.ndarray  # (P, J, 3) normalised 3D poses (mm)
    cameras: np.ndarray  # (C, 3, 3) virtual camera rotations
    tree: cKDTree  # over (P * C, J * 2) normalised projections; entry i = (pose i // C, camera i % C)

    @property
    def size(self) -> int:
        return int(self.tree.n)

    def view_aligned(self, entries: np.ndarray) -> np.ndarray:
        """Library entries (...) -> their 3D poses rotated into their virtual camera (..., J, 3)."""
        pose, cam = np.divmod(entries, self.cameras.shape[0])
        return np.einsum("...de,...je->...jd", self.cameras[cam], self.poses[pose])

    def query(self, points_2d: np.ndarray, k: int = 256, eps: float = 0.1, workers: int = 1) -> np.ndarray:
        """(B, J, 2) image points -> (B, k) library entries, nearest first."""
        features = normalise_2d(points_2d).reshape(points_2d.shape[0], -1)
        _, entries = self.tree.query(features, k=k, eps=eps, workers=workers)
        return np.asarray(entries).reshape(points_2d.shape[0], -1)


def build_library(poses: np.ndarray, skeleton: str, cameras: np.ndarray | None = None) -> PoseLibrary:
    """Normalise ``poses`` (P, J, 3), project them through every virtual camera, index the 2D poses."""
    normalised = normalise_poses(poses, skeleton)
    cameras = virtual_cameras() if cameras is None else cameras
    projected = np.einsum("cde,pje->pcjd", cameras[:, :2], normalised)  # (P, C, J, 2)
    p, c, j, _ = projected.shape
    features = normalise_2d(projected.reshape(p * c, j, 2)).reshape(p * c, j * 2)
    return PoseLibrary(skeleton, normalised, cameras, cKDTree(features))
