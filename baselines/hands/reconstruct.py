"""3D hand pose from 2.5D: exact root depth from a quadratic, back-projection, scale from bone lengths.

Input per keypoint k: pixels (u_k, v_k) and z_k = (Z_k - Z_root) / s, with s = ||P_5 - P_0|| the
length of the normalisation bone. Camera-normalised rays (x_k, y_k, 1) = K^-1 (u_k, v_k, 1), so
P_k = Z_k (x_k, y_k, 1). Writing zeta = Z_root / s, the scale-normalised hand is

    P_k / s = (zeta + z_k) (x_k, y_k, 1),

and ||P_n / s - P_r / s|| = 1 for the index MCP n = 5 and the root r = 0 gives a zeta^2 + b zeta + c = 0:

    a = (x_n - x_r)^2 + (y_n - y_r)^2
    b = 2 z_n (x_n (x_n - x_r) + y_n (y_n - y_r))
    c = z_n^2 (x_n^2 + y_n^2 + 1) - 1

(the thesis prints b without the factor 2 that its root formula -b +- sqrt(b^2 - 4ac) / 2a needs).
Both roots are computed in the cancellation-free form q = -(b + sign(b) sqrt(b^2 - 4ac)) / 2,
zeta in {q / a, c / q}. When c < 0 the roots have opposite signs and only one puts the hand in
front of the camera; when c > 0 (|z_n| large: the bone points nearly along the viewing ray)
both may. The scale s comes from bone lengths L_j by least squares over the 20 bones of the
kinematic tree, s = sum_j l_j L_j / sum_j l_j^2 with l_j the normalised lengths, and between two
valid roots the one whose normalised bone lengths fit L best (relative residual
min_s sum_j (s l_j - L_j)^2 / sum_j L_j^2) is chosen; with the hand's true lengths the right root
has residual 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from evaluator.pose3d.skeletons import HAND_BONES, HAND_NORMALISATION_KEYPOINT, HAND_PARENTS, HAND_ROOT

from .anatomy import MEAN_BONE_LENGTHS

RootChoice = Literal["prior", "plus"]


@dataclass(frozen=True, eq=False)
class Reconstruction:
    keypoints_3d: np.ndarray  # (N, 21, 3) mm, camera coordinates
    normalised_3d: np.ndarray  # (N, 21, 3) P / s
    scale: np.ndarray  # (N,) s in mm (fitted length of the normalisation bone)
    root_depth: np.ndarray  # (N,) zeta = Z_root / s of the chosen root
    candidates: np.ndarray  # (N, 2) the "+" root and the "-" root (NaN when complex)
    chose_plus: np.ndarray  # (N,) bool, chosen root is the "+" root
    ambiguous: np.ndarray  # (N,) bool, both roots put every keypoint in front of the camera
    residual: np.ndarray  # (N,) relative bone-length residual of the chosen root


def normalised_rays(uv: np.ndarray, cameras: np.ndarray) -> np.ndarray:
    """(N, K, 2) pixels -> camera-normalised (x, y) = ((u - cx) / fx, (v - cy) / fy)."""
    return (uv - cameras[:, None, 2:4]) / cameras[:, None, 0:2]


def quadratic_coefficients(rays: np.ndarray, z_rel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """a, b, c of a zeta^2 + b zeta + c = 0 (module docstring), each (N,)."""
    n, r = HAND_NORMALISATION_KEYPOINT, HAND_ROOT
    xn, yn = rays[:, n, 0], rays[:, n, 1]
    dx, dy = xn - rays[:, r, 0], yn - rays[:, r, 1]
    zn = z_rel[:, n] - z_rel[:, r]  # z_rel of the root is 0 by definition; kept general
    a = dx * dx + dy * dy
    b = 2.0 * zn * (xn * dx + yn * dy)
    c = zn * zn * (xn * xn + yn * yn + 1.0) - 1.0
    return a, b, c


def quadratic_roots(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(N, 2): the "+" root (-b + sqrt(D)) / 2a and the "-" root, cancellation-free.

    A slightly negative discriminant (noise) is clipped to 0 (double root); a = 0 leaves the
    single root -c / b in both places of the pair it belongs to.
    """
    disc = np.maximum(b * b - 4.0 * a * c, 0.0)
    sign_b = np.where(b >= 0, 1.0, -1.0)
    q = -0.5 * (b + sign_b * np.sqrt(disc))
    with np.errstate(divide="ignore", invalid="ignore"):
        r_q_over_a = q / a  # the root on the far side of -b/2a from q
        r_c_over_q = c / q
    # For b >= 0, q / a is the "-" root (a > 0); for b < 0 it is the "+" root.
    plus = np.where(sign_b > 0, r_c_over_q, r_q_over_a)
    minus = np.where(sign_b > 0, r_q_over_a, r_c_over_q)
    plus = np.where(np.isfinite(plus), plus, minus)
    minus = np.where(np.isfinite(minus), minus, plus)
    return np.stack([plus, minus], axis=1)


def back_project(rays: np.ndarray, z_rel: np.ndarray, zeta: np.ndarray) -> np.ndarray:
    """P / s = (zeta + z_k) (x_k, y_k, 1) for every keypoint, (N, 21, 3)."""
    depth = zeta[:, None] + z_rel
    return depth[..., None] * np.concatenate([rays, np.ones(rays.shape[:2] + (1,))], axis=-1)


def bone_lengths(points: np.ndarray) -> np.ndarray:
    """(N, 21, 3) -> (N, 20) lengths of bones 1..20 (child keypoint j to HAND_PARENTS[j])."""
    return np.linalg.norm(points[:, HAND_BONES] - points[:, HAND_PARENTS[HAND_BONES]], axis=-1)


def fit_scale(normalised_lengths: np.ndarray, prior: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares s = sum l L / sum l^2 (prior L broadcasts: (20,) or per hand) and the relative residual min_s ||s l - L||^2 / ||L||^2."""
    ll = np.sum(normalised_lengths * normalised_lengths, axis=-1)
    scale = np.sum(normalised_lengths * prior, axis=-1) / ll
    residual = np.sum((scale[..., None] * normalised_lengths - prior) ** 2, axis=-1) / np.sum(prior * prior, axis=-1)
    return scale, residual


def reconstruct(
    keypoints_25d: np.ndarray,
    cameras: np.ndarray,
    bone_length_prior: np.ndarray | None = None,  # (20,) mm, or (N, 20) one prior per hand
    *,
    root_choice: RootChoice = "prior",
) -> Reconstruction:
    """Absolute 3D hands (N, 21, 3) mm from 2.5D keypoints (N, 21, 3) and intrinsics (N, 4).

    ``root_choice="prior"`` evaluates both roots and keeps the valid one with the smaller
    bone-length residual; ``"plus"`` always takes the "+" root, as the thesis does.
    """
    prior = MEAN_BONE_LENGTHS if bone_length_prior is None else np.asarray(bone_length_prior, dtype=np.float64)
    rays = normalised_rays(keypoints_25d[..., :2], cameras)
    z_rel = keypoints_25d[..., 2]
    roots = quadratic_roots(*quadratic_coefficients(rays, z_rel))
    n = roots.shape[0]
    hands = np.stack([back_project(rays, z_rel, roots[:, i]) for i in range(2)], axis=1)  # (N, 2, 21, 3)
    in_front = (hands[..., 2] > 0).all(axis=-1)  # (N, 2)
    per_hand_prior = prior[:, None, :] if prior.ndim == 2 else prior
    scale, residual = fit_scale(bone_lengths(hands.reshape(2 * n, 21, 3)).reshape(n, 2, 20), per_hand_prior)
    distinct = np.abs(roots[:, 0] - roots[:, 1]) > 0
    ambiguous = in_front.all(axis=1) & distinct
    if root_choice == "plus":
        pick = np.zeros(n, dtype=np.intp)
    elif root_choice == "prior":
        # Invalid roots (behind the camera) lose; among valid ones the smaller residual wins, and
        # ties go to the "+" root.
        score = np.where(in_front, residual, np.inf)
        pick = np.where(score[:, 1] < score[:, 0], 1, 0).astype(np.intp)
    else:
        raise ValueError(f"root_choice must be 'prior' or 'plus', not {root_choice!r}")
    rows = np.arange(n)
    normalised = hands[rows, pick]
    s = scale[rows, pick]
    return Reconstruction(
        keypoints_3d=normalised * s[:, None, None], normalised_3d=normalised, scale=s,
        root_depth=roots[rows, pick], candidates=roots, chose_plus=pick == 0, ambiguous=ambiguous,
        residual=residual[rows, pick],
    )
