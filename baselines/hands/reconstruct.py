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
    root_depth: np.ndarray  # (N,) zeta = Z_root / s of the chosen root, after refinement
    candidates: np.ndarray  # (N, 2) the quadratic's "+" root and "-" root
    chose_plus: np.ndarray  # (N,) bool, chosen root is the "+" root
    ambiguous: np.ndarray  # (N,) bool, both quadratic roots put every keypoint in front of the camera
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
    """Least-squares s = sum l L / sum l^2 and the relative residual min_s ||s l - L||^2 / ||L||^2.

    The prior L broadcasts: (20,) for all hands or one row per hand.
    """
    ll = np.sum(normalised_lengths * normalised_lengths, axis=-1)
    scale = np.sum(normalised_lengths * prior, axis=-1) / ll
    residual = np.sum((scale[..., None] * normalised_lengths - prior) ** 2, axis=-1) / np.sum(prior * prior, axis=-1)
    return scale, residual


# Uncertainty of the normalisation-bone equation (rounding of the 2.5D input) and of the other
# bones' prior length ratios; only their ratio matters, and only when the prior is inconsistent.
_SIGMA_NORMALISATION_BONE = 1e-14
DEFAULT_PRIOR_SIGMA = 0.05  # relative spread of bone-length ratios around the mean prior


def refine_root_depths(rays: np.ndarray, z_rel: np.ndarray, zeta: np.ndarray, prior: np.ndarray,
                       prior_sigma: float = DEFAULT_PRIOR_SIGMA, iterations: int = 8) -> np.ndarray:
    """Gauss-Newton refinement of candidate root depths zeta (N, C) over all 20 bones.

    Bone j's normalised vector is v_j(zeta) = zeta (r_j - r_p) + (z_j r_j - z_p r_p), r = (x, y, 1);
    the residuals are ||v_j|| - L_j / L_5 (1 for bone 5, the quadratic's equation), weighted
    1 / 1e-14 for bone 5 (input rounding) and 1 / ``prior_sigma`` for the others. Where the
    quadratic is well conditioned bone 5 dominates and its root is kept; where the normalisation
    bone points along the viewing ray its equation flattens (exactly along the ray it reads 0 = 0
    and the 2.5D input leaves zeta free) and the other bones fix zeta. With the true lengths every residual vanishes at the true depth.
    """
    weights = np.full(20, 1.0 / prior_sigma)
    weights[HAND_NORMALISATION_KEYPOINT - 1] = 1.0 / _SIGMA_NORMALISATION_BONE
    w2 = weights**2
    target = np.broadcast_to(prior / prior[..., 4:5], zeta.shape + (20,))
    out = zeta.copy()
    dd, de, ee = _bone_polynomials(rays, z_rel)  # (N, 1, 20) each
    dd, de, ee = (np.broadcast_to(x, zeta.shape + (20,)) for x in (dd, de, ee))
    # Only where the other bones carry more than 1e-8 of bone 5's information can they move zeta
    # noticeably; elsewhere the quadratic's root stands (and the refinement is skipped for speed).
    finite = np.isfinite(zeta)
    z0 = np.where(finite, zeta, 0.0)
    slope = (dd * z0[..., None] + de) / np.sqrt(np.maximum(dd * z0[..., None] ** 2 + 2 * de * z0[..., None] + ee, 1e-300))
    info = w2 * slope * slope
    bone5 = HAND_NORMALISATION_KEYPOINT - 1
    todo = finite & (info.sum(axis=-1) - info[..., bone5] > 1e-8 * info[..., bone5])
    if not todo.any():
        return out
    z, a2, a1, a0, t = z0[todo], dd[todo], de[todo], ee[todo], target[todo]
    for _ in range(iterations):
        length = np.sqrt(np.maximum(a2 * z[:, None] ** 2 + 2 * a1 * z[:, None] + a0, 1e-300))
        residual = length - t
        slope = (a2 * z[:, None] + a1) / length
        z = z - np.sum(w2 * residual * slope, axis=-1) / np.maximum(np.sum(w2 * slope * slope, axis=-1), 1e-300)
    out[todo] = z
    return out


def _bone_polynomials(rays: np.ndarray, z_rel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """||v_j(zeta)||^2 = dd zeta^2 + 2 de zeta + ee for the 20 bones, each (N, 1, 20)."""
    r = np.concatenate([rays, np.ones(rays.shape[:2] + (1,))], axis=-1)  # (N, 21, 3)
    child, parent = HAND_BONES, HAND_PARENTS[HAND_BONES]
    d = r[:, child] - r[:, parent]
    e = z_rel[:, child, None] * r[:, child] - z_rel[:, parent, None] * r[:, parent]
    return tuple(np.einsum("njd,njd->nj", x, y)[:, None] for x, y in ((d, d), (d, e), (e, e)))


def reconstruct(
    keypoints_25d: np.ndarray,
    cameras: np.ndarray,
    bone_length_prior: np.ndarray | None = None,  # (20,) mm, or (N, 20) one prior per hand
    *,
    root_choice: RootChoice = "prior",
    prior_sigma: float = DEFAULT_PRIOR_SIGMA,
) -> Reconstruction:
    """Absolute 3D hands (N, 21, 3) mm from 2.5D keypoints (N, 21, 3) and intrinsics (N, 4).

    ``root_choice="prior"`` evaluates both roots and keeps the valid one with the smaller
    bone-length residual; ``"plus"`` always takes the "+" root, as the thesis does.
    ``prior_sigma`` is the relative uncertainty of the prior's length ratios; pass a tiny value
    (e.g. 1e-15) for a hand's true lengths, which makes the depth exact even when the
    normalisation bone points along the viewing ray.
    """
    prior = MEAN_BONE_LENGTHS if bone_length_prior is None else np.asarray(bone_length_prior, dtype=np.float64)
    rays = normalised_rays(keypoints_25d[..., :2], cameras)
    z_rel = keypoints_25d[..., 2]
    quadratic = quadratic_roots(*quadratic_coefficients(rays, z_rel))
    n = quadratic.shape[0]
    per_hand_prior = prior[:, None, :] if prior.ndim == 2 else prior
    roots = refine_root_depths(rays, z_rel, quadratic, per_hand_prior, prior_sigma)
    hands = np.stack([back_project(rays, z_rel, roots[:, i]) for i in range(2)], axis=1)  # (N, 2, 21, 3)
    in_front = (hands[..., 2] > 0).all(axis=-1)  # (N, 2)
    scale, residual = fit_scale(bone_lengths(hands.reshape(2 * n, 21, 3)).reshape(n, 2, 20), per_hand_prior)
    # Ambiguity is the quadratic's: both of its roots put every keypoint in front of the camera.
    quadratic_front = np.stack([(quadratic[:, i, None] + z_rel > 0).all(axis=1) for i in range(2)], axis=1)
    distinct = np.abs(quadratic[:, 0] - quadratic[:, 1]) > 1e-9 * np.abs(quadratic).max(axis=1)
    ambiguous = quadratic_front.all(axis=1) & distinct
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
        root_depth=roots[rows, pick], candidates=quadratic, chose_plus=pick == 0, ambiguous=ambiguous,
        residual=residual[rows, pick],
    )
