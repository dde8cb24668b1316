"""Array-level 3D metrics: joint errors, root alignment, similarity Procrustes, PCK, AUC, EPE.

Inputs are poses ``(N, J, D)`` (N poses, J joints, D = 2 or 3 coordinates); every function is
vectorised over N. Results per pose and joint are plain ``(N, J)`` error arrays, which merge
across sequences by concatenation (means, medians, PCK and AUC are all functions of them).
"""

from __future__ import annotations

import numpy as np


def joint_errors(gt: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """Euclidean error per pose and joint: ``e[n, j] = ||pred[n, j] - gt[n, j]||_2``."""
    return np.linalg.norm(pred - gt, axis=-1)


def root_relative(poses: np.ndarray, root_weights: np.ndarray) -> np.ndarray:
    """Poses minus their root point ``r_n = sum_j w_j X[n, j]`` (one-hot w: a root joint)."""
    root = np.einsum("j,njd->nd", root_weights, poses)
    return poses - root[:, None, :]


def similarity_procrustes(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """``pred`` aligned to ``gt`` by the best similarity transform (Umeyama 1991), batched.

    For each pose, find s > 0, rotation R (det R = +1) and t minimising
    ``sum_j ||gt_j - (s R pred_j + t)||^2``. With centred points x_j = pred_j - mean(pred),
    y_j = gt_j - mean(gt) and ``M = sum_j y_j x_j^T = U S V^T``:
    ``R = U D V^T`` with ``D = diag(1, .., 1, sign det(U V^T))``,
    ``s = tr(S D) / sum_j ||x_j||^2``, ``t = mean(gt) - s R mean(pred)``.
    A degenerate prediction (all joints at one point) maps to the GT centroid.
    """
    mu_p = pred.mean(axis=1, keepdims=True)
    mu_g = gt.mean(axis=1, keepdims=True)
    x = pred - mu_p
    y = gt - mu_g
    m = np.einsum("njd,nje->nde", y, x)
    u, s, vt = np.linalg.svd(m)
    d = np.ones(s.shape)
    d[:, -1] = np.sign(np.linalg.det(u @ vt))
    d[d[:, -1] == 0, -1] = 1.0
    rotation = (u * d[:, None, :]) @ vt
    var_x = np.einsum("njd,njd->n", x, x)
    scale = np.divide((s * d).sum(axis=1), var_x, out=np.zeros_like(var_x), where=var_x > 0)
    return scale[:, None, None] * np.einsum("nde,nje->njd", rotation, x) + mu_g


def pck(errors: np.ndarray, threshold: float, axis=None) -> np.ndarray:
    """Percentage of correct keypoints: ``100 * mean(e <= threshold)``."""
    return 100.0 * np.mean(errors <= threshold, axis=axis)


def pck_curve(errors: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """PCK (percent) of all errors at each threshold."""
    flat = np.sort(np.ravel(errors))
    if flat.size == 0:
        return np.full(len(thresholds), np.nan)
    return 100.0 * np.searchsorted(flat, thresholds, side="right") / flat.size


def auc(errors: np.ndarray, low: float, high: float, axis=None) -> np.ndarray:
    """Normalised area under the continuous PCK curve on [low, high], a fraction in [0, 1].

    ``AUC = 1/(high - low) * integral_low^high F(t) dt`` with F the empirical CDF of the
    errors; exactly ``mean_i clip(high - max(e_i, low), 0, high - low) / (high - low)``
    (no threshold grid, so no discretisation error).
    """
    width = high - low
    share = np.clip(high - np.maximum(errors, low), 0.0, width) / width
    return np.mean(share, axis=axis)
