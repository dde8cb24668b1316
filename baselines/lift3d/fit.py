"""Camera and pose fitting for lifting by retrieval, batched over poses.

Both fits minimise reprojection errors through a pinhole camera with known intrinsics,
``pi(P) = (fx X / Z + cx, fy Y / Z + cy)``, divided by h, half the height of the query's 2D
bounding box, so residuals are in the library's normalised 2D units.

* Camera: rotation R and translation t minimising sum_k sum_j ||pi(R Y_kj + t) - x_j||^2 / h^2
  over the K retrieved poses Y_k (rotated into their virtual cameras, so R starts at I).
* Pose: with the retrieved poses' PCA (mean mu, principal directions b_i with variances
  lambda_i, keeping the fewest components that explain 80 % of the variance), the pose
  Y(c) = mu + sum_i c_i b_i and the camera minimise
  sum_j ||pi(R Y_j(c) + t) - x_j||^2 / h^2 + alpha sum_i c_i^2 / lambda_i  (alpha = 1).

The solver is Levenberg-Marquardt, a trust-region method (the damping lambda plays the role of
the inverse radius), run for all poses at once: each pose has its own damping and acceptance,
so the batch gives each pose the iterates it would get alone. Rotations are updated on the
manifold, R <- exp([dw]_x) R, with dP/dw = -[R Y]_x.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def rodrigues(w: np.ndarray) -> np.ndarray:
    """(B, 3) rotation vectors -> (B, 3, 3) rotations exp([w]_x)."""
    angle = np.linalg.norm(w, axis=1)
    small = angle < 1e-12
    k = np.where(small[:, None], 0.0, w / np.where(small, 1.0, angle)[:, None])
    zero = np.zeros_like(angle)
    kx = np.stack([np.stack([zero, -k[:, 2], k[:, 1]], -1), np.stack([k[:, 2], zero, -k[:, 0]], -1),
                   np.stack([-k[:, 1], k[:, 0], zero], -1)], axis=1)
    s, c = np.sin(angle)[:, None, None], (1 - np.cos(angle))[:, None, None]
    return np.eye(3) + s * kx + c * (kx @ kx)


def _reprojection(points: np.ndarray, targets: np.ndarray, intrinsics: np.ndarray, scale: np.ndarray):
    """Residuals (B, M, 2) of camera-frame points (B, M, 3) against targets, their derivative
    with respect to the points (B, M, 2, 3), and whether every point is in front (B,)."""
    fx, fy, cx, cy = (intrinsics[:, i, None] for i in range(4))
    z = points[..., 2]
    valid = (z > 1e-6).all(axis=1)
    z = np.where(z > 1e-6, z, 1e-6)
    inv = 1.0 / z
    h = scale[:, None]
    u = fx * points[..., 0] * inv + cx
    v = fy * points[..., 1] * inv + cy
    residual = np.stack([(u - targets[..., 0]) / h, (v - targets[..., 1]) / h], axis=-1)
    d = np.zeros(points.shape[:2] + (2, 3))
    d[..., 0, 0] = fx * inv / h
    d[..., 0, 2] = -fx * points[..., 0] * inv * inv / h
    d[..., 1, 1] = fy * inv / h
    d[..., 1, 2] = -fy * points[..., 1] * inv * inv / h
    return residual, d, valid


def _lm(state: tuple, evaluate, apply, iterations: int) -> tuple:
    """Batched Levenberg-Marquardt. ``evaluate(state) -> (residuals (B, M), jacobian (B, M, P) or None,
    valid (B,))``; ``apply(state, delta (B, P)) -> state``."""
    residual, jac, valid = evaluate(state, True)
    cost = np.where(valid, np.sum(residual**2, axis=1), np.inf)
    damping = np.full(cost.shape, 1e-3)
    for _ in range(iterations):
        jac_t = np.swapaxes(jac, 1, 2)  # batched BLAS products: einsum here is 20x slower
        hessian = jac_t @ jac
        gradient = (jac_t @ residual[..., None])[..., 0]
        diag = np.einsum("bpp->bp", hessian)
        system = hessian + (damping[:, None] * diag + 1e-12)[:, :, None] * np.eye(hessian.shape[1])
        delta = -np.linalg.solve(system, gradient[..., None])[..., 0]
        candidate = apply(state, delta)
        new_residual, new_jac, new_valid = evaluate(candidate, True)
        new_cost = np.where(new_valid, np.sum(new_residual**2, axis=1), np.inf)
        better = new_cost < cost
        state = tuple(_select(better, n, o) for n, o in zip(candidate, state))
        residual = _select(better, new_residual, residual)
        jac = _select(better, new_jac, jac)
        cost = np.where(better, new_cost, cost)
        damping = np.where(better, damping / 3, damping * 4)
        if np.all(damping > 1e8):
            break
    return state


def _select(mask: np.ndarray, new: np.ndarray, old: np.ndarray) -> np.ndarray:
    return np.where(mask.reshape(mask.shape + (1,) * (new.ndim - 1)), new, old)


def initial_translation(pose: np.ndarray, points_2d: np.ndarray, intrinsics: np.ndarray) -> np.ndarray:
    """t putting a camera-aligned pose (B, J, 3) at the depth where its height matches the 2D height,
    with its bounding-box centre on the 2D one."""
    height_3d = np.ptp(pose[..., 1], axis=1)
    height_2d = np.maximum(np.ptp(points_2d[..., 1], axis=1), 1e-6)
    tz = intrinsics[:, 1] * height_3d / height_2d
    centre_2d = (points_2d.min(axis=1) + points_2d.max(axis=1)) / 2
    centre_3d = (pose.min(axis=1) + pose.max(axis=1)) / 2
    tx = (centre_2d[:, 0] - intrinsics[:, 2]) / intrinsics[:, 0] * tz - centre_3d[:, 0]
    ty = (centre_2d[:, 1] - intrinsics[:, 3]) / intrinsics[:, 1] * tz - centre_3d[:, 1]
    return np.stack([tx, ty, tz - centre_3d[:, 2]], axis=1)


def half_heights(points_2d: np.ndarray) -> np.ndarray:
    return np.maximum(np.ptp(points_2d[..., 1], axis=1) / 2, 1e-6)


def fit_camera(neighbours: np.ndarray, points_2d: np.ndarray, intrinsics: np.ndarray, *, iterations: int = 15,
               use_mean: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """R (B, 3, 3), t (B, 3) fitting the K retrieved poses (B, K, J, 3) to the 2D poses (B, J, 2).

    With ``use_mean`` the K poses are replaced by their mean, at 1/K of the cost: as
    sum_k (P_k - mean) = 0, the K-pose objective is K times the mean pose's plus a constant to
    first order in the neighbours' spread. That spread is not small (on CMU the two cameras differ
    by a median 4 deg), but the joint pose + camera fit that follows absorbs the difference: the
    final errors agree to within 1 mm (bench/lift3d_speed.py).
    """
    if use_mean:
        neighbours = neighbours.mean(axis=1, keepdims=True)
    b, k, j, _ = neighbours.shape
    ys = neighbours.reshape(b, k * j, 3)
    targets = np.broadcast_to(points_2d[:, None], (b, k, j, 2)).reshape(b, k * j, 2)
    scale = half_heights(points_2d) * np.sqrt(k)  # mean over neighbours, not sum

    def evaluate(state, with_jacobian):
        rotation, translation = state
        rotated = np.einsum("bde,bme->bmd", rotation, ys)
        residual, d, valid = _reprojection(rotated + translation[:, None], targets, intrinsics, scale)
        jw = np.cross(rotated[:, :, None, :], d)  # rows: (R Y) x a = -a [R Y]_x
        jac = np.concatenate([jw, d], axis=-1).reshape(b, k * j * 2, 6)
        return residual.reshape(b, -1), jac, valid

    def apply(state, delta):
        rotation, translation = state
        return rodrigues(delta[:, :3]) @ rotation, translation + delta[:, 3:]

    rotation0 = np.broadcast_to(np.eye(3), (b, 3, 3)).copy()
    translation0 = initial_translation(neighbours.mean(axis=1), points_2d, intrinsics)
    return _lm((rotation0, translation0), evaluate, apply, iterations)


@dataclass(frozen=True, eq=False)
class PcaModels:
    mean: np.ndarray  # (B, J, 3)
    basis: np.ndarray  # (B, D, J, 3) unit principal directions, zero beyond each pose's kept count
    variances: np.ndarray  # (B, D), 1 beyond the kept count
    kept: np.ndarray  # (B,) components kept


def pca_models(neighbours: np.ndarray, keep_variance: float = 0.8) -> PcaModels:
    """Per query, the PCA of its K retrieved poses keeping ``keep_variance`` of the variance."""
    b, k, j, _ = neighbours.shape
    flat = neighbours.reshape(b, k, j * 3)
    mean = flat.mean(axis=1)
    centred = flat - mean[:, None]
    # Eigen-decomposition of the (3J x 3J) covariance: cheaper than an SVD of the K x 3J data.
    eigenvalues, eigenvectors = np.linalg.eigh(np.swapaxes(centred, 1, 2) @ centred / max(k - 1, 1))
    variances = np.maximum(eigenvalues[:, ::-1], 0.0)
    vt = np.swapaxes(eigenvectors[:, :, ::-1], 1, 2)
    share = np.cumsum(variances, axis=1) / np.maximum(variances.sum(axis=1, keepdims=True), 1e-30)
    kept = np.minimum((share < keep_variance - 1e-12).sum(axis=1) + 1, variances.shape[1])
    d = int(kept.max())
    mask = np.arange(d)[None, :] < kept[:, None]
    basis = np.where(mask[..., None], vt[:, :d], 0.0).reshape(b, d, j, 3)
    return PcaModels(mean.reshape(b, j, 3), basis, np.where(mask, np.maximum(variances[:, :d], 1e-12), 1.0), kept)


def fit_pose(models: PcaModels, rotation: np.ndarray, translation: np.ndarray, points_2d: np.ndarray,
             intrinsics: np.ndarray, *, alpha: float = 1.0, iterations: int = 15) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame poses (B, J, 3) mm and PCA coefficients (B, D), fitting pose and camera jointly."""
    b, d, j, _ = models.basis.shape
    scale = half_heights(points_2d)
    prior = np.sqrt(alpha / models.variances)  # (B, D)

    def evaluate(state, with_jacobian):
        rot, trans, coef = state
        pose = models.mean + np.einsum("bi,bijd->bjd", coef, models.basis)
        rotated = np.einsum("bde,bje->bjd", rot, pose)
        residual, dp, valid = _reprojection(rotated + trans[:, None], points_2d, intrinsics, scale)
        jw = np.cross(rotated[:, :, None, :], dp)
        rotated_basis = np.einsum("bde,bije->bjdi", rot, models.basis)  # (B, J, 3, D)
        jc = dp @ rotated_basis  # (B, J, 2, D)
        top = np.concatenate([jw, dp, jc], axis=-1).reshape(b, j * 2, 6 + d)
        bottom = np.concatenate([np.zeros((b, d, 6)), prior[:, :, None] * np.eye(d)], axis=-1)
        residuals = np.concatenate([residual.reshape(b, -1), prior * coef], axis=1)
        return residuals, np.concatenate([top, bottom], axis=1), valid

    def apply(state, delta):
        rot, trans, coef = state
        return rodrigues(delta[:, :3]) @ rot, trans + delta[:, 3:6], coef + delta[:, 6:]

    rot, trans, coef = _lm((rotation, translation, np.zeros((b, d))), evaluate, apply, iterations)
    pose = models.mean + np.einsum("bi,bijd->bjd", coef, models.basis)
    return np.einsum("bde,bje->bjd", rot, pose) + trans[:, None], coef
