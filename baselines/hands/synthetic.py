"""Synthetic hands: 21 keypoints with finger flexion limits, random wrist poses and pinhole cameras.

A hand is built in a local frame (root at the origin, palm in the x-y plane, fingers along +y,
thumb towards +x, back of the hand +z; left hands mirror x), rotated uniformly at random and
placed at depth 300..1000 mm so that its root projects inside a 640 x 480 image. Optionally a
share of hands is turned so that the normalisation bone (root -> index MCP) points within a
small angle of the viewing ray through the root, towards or away from the camera: the case in
which both roots of the depth quadratic lie in front of the camera.

``keypoints_25d`` = (u, v, (Z_k - Z_root) / ||P_5 - P_0||): pixels and scale-normalised
root-relative depth, the representation the 2.5D baseline reconstructs from.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evaluator.pose3d.formats import HandSequence, write_hand3d
from evaluator.pose3d.skeletons import HAND_NORMALISATION_KEYPOINT, HAND_ROOT

from . import anatomy as A

IMAGE_SIZE = (640, 480)


@dataclass(frozen=True, eq=False)
class SyntheticHands:
    keypoints_3d: np.ndarray  # (N, 21, 3) mm, camera coordinates
    keypoints_2d: np.ndarray  # (N, 21, 2) px
    keypoints_25d: np.ndarray  # (N, 21, 3) u, v px and z_rel
    cameras: np.ndarray  # (N, 4) fx, fy, cx, cy
    sides: np.ndarray  # (N,) "left" / "right"
    bone_lengths: np.ndarray  # (N, 20) mm, this hand's true lengths (bone order 1..20)
    along_ray: np.ndarray  # (N,) bool, normalisation bone turned close to the viewing ray

    @property
    def num_hands(self) -> int:
        return int(self.sides.shape[0])


def random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3, 3) rotations, uniform on SO(3) (normalised Gaussian quaternions)."""
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations taking unit vectors u[i] to v[i] (Rodrigues about u x v)."""
    axis = np.cross(u, v)
    sin = np.linalg.norm(axis, axis=1)
    cos = np.einsum("nd,nd->n", u, v)
    k = np.divide(axis, sin[:, None], out=np.zeros_like(axis), where=sin[:, None] > 1e-15)
    # Opposite vectors: any axis orthogonal to u.
    opposite = (sin <= 1e-15) & (cos < 0)
    if opposite.any():
        helper = np.where(np.abs(u[opposite, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        k_opp = np.cross(u[opposite], helper)
        k[opposite] = k_opp / np.linalg.norm(k_opp, axis=1, keepdims=True)
    zero = np.zeros_like(sin)
    kx = np.stack([np.stack([zero, -k[:, 2], k[:, 1]], -1), np.stack([k[:, 2], zero, -k[:, 0]], -1),
                   np.stack([-k[:, 1], k[:, 0], zero], -1)], axis=1)
    eye = np.broadcast_to(np.eye(3), kx.shape)
    return eye + sin[:, None, None] * kx + (1 - cos)[:, None, None] * (kx @ kx)


def _uniform(rng, limits, n, shape=()):
    lo, hi = np.radians(limits)
    return rng.uniform(lo, hi, size=(n, *shape))


def local_hands(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Right hands in the local frame, (n, 21, 3) mm, and their bone lengths (n, 20)."""
    size = rng.uniform(*A.HAND_SIZE_RANGE, size=(n, 1))
    jitter = np.clip(rng.normal(size=(n, 20)), -3, 3) * A.BONE_JITTER  # symmetric: mean 0
    lengths = A.MEAN_BONE_LENGTHS * size * (1 + jitter)
    points = np.zeros((n, 21, 3))
    normal = np.array([0.0, 0.0, 1.0])
    alpha = np.radians(A.METACARPAL_ANGLES_DEG)
    # Four fingers: metacarpal in the palm plane, abduction in it, flexion towards the palm.
    for f in range(1, 5):
        j0 = 1 + 4 * f
        m = np.array([np.sin(alpha[f]), np.cos(alpha[f]), 0.0])
        lateral = np.array([np.cos(alpha[f]), -np.sin(alpha[f]), 0.0])
        points[:, j0] = lengths[:, j0 - 1, None] * m
        phi = _uniform(rng, A.FINGER_MCP_ABDUCTION, n)
        plane = np.cos(phi)[:, None] * m + np.sin(phi)[:, None] * lateral
        pip = _uniform(rng, A.FINGER_PIP_FLEXION, n)
        dip = np.clip(pip * 2 / 3 + _uniform(rng, (-10, 10), n), *np.radians(A.FINGER_DIP_FLEXION))
        theta = np.cumsum(np.stack([_uniform(rng, A.FINGER_MCP_FLEXION, n), pip, dip], 1), axis=1)
        for k in range(3):
            direction = np.cos(theta[:, k, None]) * plane - np.sin(theta[:, k, None]) * normal
            points[:, j0 + k + 1] = points[:, j0 + k] + lengths[:, j0 + k, None] * direction
    # Thumb: CMC slightly palmar of the palm plane, metacarpal out of the plane, MCP/IP flexion.
    cmc = np.array([np.sin(alpha[0]) * np.cos(0.17), np.cos(alpha[0]) * np.cos(0.17), -np.sin(0.17)])
    points[:, 1] = lengths[:, 0, None] * cmc
    gamma = _uniform(rng, A.THUMB_METACARPAL_IN_PLANE, n)
    delta = _uniform(rng, A.THUMB_METACARPAL_PALMAR, n)
    f_t = np.stack([np.sin(gamma) * np.cos(delta), np.cos(gamma) * np.cos(delta), -np.sin(delta)], 1)
    n_t = normal - f_t * f_t[:, 2:3]
    n_t /= np.linalg.norm(n_t, axis=1, keepdims=True)
    theta = np.cumsum(np.stack([np.zeros(n), _uniform(rng, A.THUMB_MCP_FLEXION, n), _uniform(rng, A.THUMB_IP_FLEXION, n)], 1), 1)
    for k in range(3):
        direction = np.cos(theta[:, k, None]) * f_t - np.sin(theta[:, k, None]) * n_t
        points[:, 2 + k] = points[:, 1 + k] + lengths[:, 1 + k, None] * direction
    return points, lengths


def random_cameras(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 4) pinhole intrinsics fx, fy, cx, cy for a 640 x 480 image."""
    fx = rng.uniform(500, 1500, n)
    return np.stack([fx, fx * rng.uniform(0.97, 1.03, n), rng.uniform(300, 340, n), rng.uniform(220, 260, n)], 1)


def project(points: np.ndarray, cameras: np.ndarray) -> np.ndarray:
    """Pinhole projection (N, K, 3) -> (N, K, 2): u = fx X / Z + cx, v = fy Y / Z + cy."""
    fx, fy, cx, cy = (cameras[:, i, None] for i in range(4))
    return np.stack([fx * points[..., 0] / points[..., 2] + cx, fy * points[..., 1] / points[..., 2] + cy], -1)


def to_25d(keypoints_3d: np.ndarray, cameras: np.ndarray) -> np.ndarray:
    """(u, v, z_rel) with z_rel = (Z_k - Z_root) / ||P_5 - P_root||."""
    root = keypoints_3d[:, HAND_ROOT]
    scale = np.linalg.norm(keypoints_3d[:, HAND_NORMALISATION_KEYPOINT] - root, axis=1)
    z_rel = (keypoints_3d[..., 2] - root[:, None, 2]) / scale[:, None]
    return np.concatenate([project(keypoints_3d, cameras), z_rel[..., None]], axis=-1)


def generate_hands(
    n: int,
    seed: int | np.random.Generator = 0,
    *,
    along_ray_fraction: float = 0.0,
    max_ray_angle_deg: float = 2.0,
    cameras: np.ndarray | None = None,
    sides: np.ndarray | None = None,
) -> SyntheticHands:
    """``n`` random hands; a share ``along_ray_fraction`` has the normalisation bone within
    ``max_ray_angle_deg`` of the viewing ray through the root (random sense)."""
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    local, lengths = local_hands(rng, n)
    if sides is None:
        sides = np.where(rng.random(n) < 0.5, "left", "right")
    sides = np.asarray(sides, dtype="<U5")
    local[sides == "left", :, 0] *= -1.0
    if cameras is None:
        cameras = random_cameras(rng, n)
    depth = rng.uniform(300, 1000, n)
    u0 = rng.uniform(120, IMAGE_SIZE[0] - 120, n)
    v0 = rng.uniform(100, IMAGE_SIZE[1] - 100, n)
    root = depth[:, None] * np.stack([(u0 - cameras[:, 2]) / cameras[:, 0], (v0 - cameras[:, 3]) / cameras[:, 1], np.ones(n)], 1)
    rotated = np.einsum("nde,nke->nkd", random_rotations(rng, n), local)
    along = rng.random(n) < along_ray_fraction
    if along.any():
        m = int(along.sum())
        bone = rotated[along, HAND_NORMALISATION_KEYPOINT]
        bone = bone / np.linalg.norm(bone, axis=1, keepdims=True)
        ray = root[along] / np.linalg.norm(root[along], axis=1, keepdims=True)
        ray *= np.where(rng.random(m) < 0.5, 1.0, -1.0)[:, None]
        # Tilt the target by a random angle <= max in a random direction orthogonal to the ray.
        ortho = np.cross(ray, rng.normal(size=(m, 3)))
        ortho /= np.linalg.norm(ortho, axis=1, keepdims=True)
        tilt = np.radians(max_ray_angle_deg) * rng.random(m)
        target = np.cos(tilt)[:, None] * ray + np.sin(tilt)[:, None] * ortho
        rotated[along] = np.einsum("nde,nke->nkd", rotation_between(bone, target), rotated[along])
    points = rotated + root[:, None, :]
    kp25 = to_25d(points, cameras)
    return SyntheticHands(points, kp25[..., :2].copy(), kp25, cameras, sides, lengths, along)


# ---- the hand task's synthetic split -----------------------------------------------------------
def hand_sequences(num_sequences: int, frames_per_sequence: int, seed: int = 0, *, along_ray_fraction: float = 0.05,
                   prefix: str = "hands") -> list[HandSequence]:
    """GT sequences: per frame one camera and a right hand, plus a left hand in half of the frames."""
    rng = np.random.default_rng(seed)
    out = []
    for s in range(num_sequences):
        frame_cameras = random_cameras(rng, frames_per_sequence)
        frames = np.arange(frames_per_sequence)
        two = rng.random(frames_per_sequence) < 0.5
        frame_ids = np.concatenate([frames, frames[two]])
        sides = np.array(["right"] * frames_per_sequence + ["left"] * int(two.sum()), dtype="<U5")
        order = np.lexsort((sides, frame_ids))
        frame_ids, sides = frame_ids[order], sides[order]
        hands = generate_hands(len(frame_ids), rng, along_ray_fraction=along_ray_fraction,
                               cameras=frame_cameras[frame_ids], sides=sides)
        out.append(HandSequence(
            name=f"{prefix}_{s:04d}", source=f"synthetic seed {seed}", frame_list=frames,
            frame_cameras=frame_cameras, frame_ids=frame_ids, sides=sides, cameras=hands.cameras,
            keypoints_2d=hands.keypoints_2d, keypoints_3d=hands.keypoints_3d, keypoints_25d=hands.keypoints_25d,
        ))
    return out


def noisy_evidence(seq: HandSequence, rng: np.random.Generator, sigma_2d: float, sigma_z: float) -> HandSequence:
    """A 2.5D network's output simulated from GT: Gaussian noise on u, v (px) and z_rel; no 2D/3D fields."""
    noise = rng.normal(size=seq.keypoints_25d.shape) * np.array([sigma_2d, sigma_2d, sigma_z])
    nan2, nan3 = np.full_like(seq.keypoints_2d, np.nan), np.full_like(seq.keypoints_3d, np.nan)
    return HandSequence(seq.name, seq.source, seq.frame_list, seq.frame_cameras, seq.frame_ids, seq.sides,
                        seq.cameras, nan2, nan3, seq.keypoints_25d + noise)


def write_hand_split(out_dir: str | Path, *, num_sequences: int = 10, frames_per_sequence: int = 50, seed: int = 0,
                     sigma_2d: float = 3.0, sigma_z: float = 0.05) -> tuple[Path, Path]:
    """Write ``gt/`` (full GT) and ``evidence/`` (noisy 2.5D input of the baseline) under ``out_dir``."""
    out_dir = Path(out_dir)
    gt_dir, ev_dir = out_dir / "gt", out_dir / "evidence"
    gt_dir.mkdir(parents=True, exist_ok=True)
    ev_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed + 1)
    for seq in hand_sequences(num_sequences, frames_per_sequence, seed):
        write_hand3d(seq, gt_dir / f"{seq.name}.json")
        write_hand3d(noisy_evidence(seq, rng, sigma_2d, sigma_z), ev_dir / f"{seq.name}.json")
    return gt_dir, ev_dir
