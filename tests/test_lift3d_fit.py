"""Batched camera and PCA pose fits of the lifter against known solutions and scipy's trust-region solver."""

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from baselines.lift3d.fit import fit_camera, fit_pose, pca_models, rodrigues
from baselines.lift3d.library import camera_rotation, normalise_poses
from baselines.lift3d.motions import synthetic_points, to_skeleton


def _scene(n=6, seed=0):
    rng = np.random.default_rng(seed)
    pose = normalise_poses(to_skeleton(synthetic_points("reach", n, seed=seed), "h36m17"), "h36m17")
    aligned = np.einsum("de,nje->njd", camera_rotation(10.0, 30.0), pose)  # what retrieval would return
    true_rot = Rotation.from_rotvec(rng.normal(size=(n, 3)) * 0.1).as_matrix()
    true_t = np.stack([rng.uniform(-200, 200, n), rng.uniform(-200, 200, n), rng.uniform(3500, 5000, n)], 1)
    intrinsics = np.tile([1100.0, 1100.0, 640.0, 360.0], (n, 1))
    cam = np.einsum("nde,nje->njd", true_rot, aligned) + true_t[:, None]
    uv = intrinsics[:, None, :2] * cam[..., :2] / cam[..., 2:] + intrinsics[:, None, 2:]
    return aligned, true_rot, true_t, intrinsics, uv, cam


def test_rodrigues_matches_scipy():
    w = np.random.default_rng(1).normal(size=(5, 3))
    np.testing.assert_allclose(rodrigues(w), Rotation.from_rotvec(w).as_matrix(), atol=1e-12)


def test_camera_fit_recovers_a_known_camera_from_the_exact_pose():
    aligned, true_rot, true_t, intrinsics, uv, _ = _scene()
    rot, t = fit_camera(aligned[:, None], uv, intrinsics, iterations=30)
    np.testing.assert_allclose(rot, true_rot, atol=1e-6)
    np.testing.assert_allclose(t, true_t, rtol=1e-6)


def test_camera_fit_reaches_the_same_minimum_as_scipy_trf_under_noise():
    aligned, _, _, intrinsics, uv, _ = _scene(seed=2)
    noisy = uv + np.random.default_rng(3).normal(size=uv.shape) * 8.0
    rot, t = fit_camera(aligned[:, None], noisy, intrinsics, iterations=40)

    def residual(params, i):
        cam = aligned[i] @ Rotation.from_rotvec(params[:3]).as_matrix().T + params[3:]
        return (intrinsics[i, :2] * cam[:, :2] / cam[:, 2:] + intrinsics[i, 2:] - noisy[i]).ravel()

    for i in range(len(uv)):
        ours = residual(np.concatenate([Rotation.from_matrix(rot[i]).as_rotvec(), t[i]]), i)
        ref = least_squares(residual, np.array([0, 0, 0, 0, 0, 4000.0]), args=(i,), method="trf", x_scale="jac")
        assert abs(np.sum(ours**2) - np.sum(ref.fun**2)) <= 1e-6 * np.sum(ref.fun**2)


def test_pca_keeps_the_fewest_components_explaining_80_percent():
    rng = np.random.default_rng(4)
    directions = np.linalg.qr(rng.normal(size=(51, 51)))[0][:, :4].T  # orthonormal rows
    # Variances 50 : 30 : 15 : 5 percent -> 2 components reach 80 %.
    coef = rng.normal(size=(2000, 4))
    coef = (coef - coef.mean(0)) / coef.std(0, ddof=1) * np.sqrt([50.0, 30.0, 15.0, 5.0])
    data = (coef @ directions).reshape(1, 2000, 17, 3)
    models = pca_models(data)
    assert models.kept.tolist() == [2]
    basis = models.basis.reshape(1, -1, 51)[0]
    np.testing.assert_allclose(basis @ basis.T, np.eye(2), atol=1e-9)
    np.testing.assert_allclose(models.variances[0], [50.0, 30.0], rtol=0.05)


def test_pose_fit_finds_an_exact_pose_inside_the_pca_span():
    aligned, _true_rot, _true_t, intrinsics, uv, cam = _scene(n=4, seed=5)
    rng = np.random.default_rng(6)
    direction = rng.normal(size=(4, 17, 3))
    direction /= np.linalg.norm(direction.reshape(4, -1), axis=1)[:, None, None]
    steps = np.array([-60.0, -20.0, 10.0, 40.0, 90.0])  # mean 12: the PCA mean is off the truth
    neighbours = aligned[:, None] + steps[None, :, None, None] * direction[:, None]
    models = pca_models(neighbours)
    assert models.kept.tolist() == [1, 1, 1, 1]
    rot, t = fit_camera(neighbours, uv, intrinsics)
    poses, _coef = fit_pose(models, rot, t, uv, intrinsics, alpha=1e-12, iterations=60)
    np.testing.assert_allclose(poses, cam, atol=1e-3)
