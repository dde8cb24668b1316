"""Array-level 3D metrics: Procrustes, root alignment, PCK and AUC (formulas in evaluator.pose3d.metrics)."""

import numpy as np
import pytest

from evaluator.pose3d.metrics import auc, joint_errors, pck, pck_curve, root_relative, similarity_procrustes


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def test_procrustes_undoes_known_rotations_scales_and_translations():
    rng = np.random.default_rng(0)
    gt = rng.normal(size=(5, 17, 3)) * 300
    transforms = [(_rotation([1, 2, 3], 0.7), 1.5, [10, -20, 3000]), (_rotation([0, 0, 1], np.pi), 0.25, [0, 0, 0]),
                  (_rotation([1, 0, 0], -2.0), 3.0, [5, 5, 5]), (np.eye(3), 1.0, [100, 0, 0]),
                  (_rotation([-1, 1, 0.2], 3.1), 0.9, [-400, 200, 1000])]
    pred = np.stack([s * g @ r.T + t for g, (r, s, t) in zip(gt, transforms)])
    aligned = similarity_procrustes(pred, gt)
    assert joint_errors(gt, aligned).max() < 1e-9


def test_procrustes_does_not_reflect():
    gt = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]], float) * 100
    mirrored = gt * np.array([-1, 1, 1])
    err = joint_errors(gt, similarity_procrustes(mirrored, gt))
    # The best proper rotation of a mirrored tetrahedron cannot be exact.
    assert err.mean() > 10


def test_procrustes_of_a_collapsed_prediction_is_the_gt_centroid():
    gt = np.array([[[0, 0, 0], [2, 0, 0], [0, 4, 0]]], float)
    pred = np.ones((1, 3, 3))
    np.testing.assert_allclose(similarity_procrustes(pred, gt)[0], np.tile([2 / 3, 4 / 3, 0], (3, 1)))


def test_root_relative_with_hip_midpoint_weights():
    poses = np.array([[[0, 0, 0], [2, 0, 0], [4, 4, 4]]], float)
    out = root_relative(poses, np.array([0.5, 0.5, 0.0]))
    np.testing.assert_allclose(out[0], [[-1, 0, 0], [1, 0, 0], [3, 4, 4]])


def test_pck_counts_errors_at_the_threshold_as_correct():
    errors = np.array([[0.0, 150.0, 150.0001, 400.0]])
    assert pck(errors, 150.0) == 50.0


def test_auc_hand_computed_case():
    # On [20, 50]: e=10 is correct over the whole range (1), e=30 over [30, 50] (2/3), e=200 never.
    errors = np.array([10.0, 30.0, 200.0])
    assert auc(errors, 20.0, 50.0) == pytest.approx(5 / 9, abs=1e-15)


def test_auc_equals_the_limit_of_fine_threshold_means():
    errors = np.array([3.0, 17.5, 42.0, 149.0, 151.0])
    grid = np.linspace(0, 150, 150001)
    riemann = np.mean([(errors <= t).mean() for t in grid[::100]])
    assert auc(errors, 0.0, 150.0) == pytest.approx((0.98 + 0.8833333333 + 0.72 + 0.0066666667 + 0) / 5, abs=1e-9)
    assert auc(errors, 0.0, 150.0) == pytest.approx(riemann, abs=2e-3)


def test_pck_curve_at_thresholds():
    errors = np.array([[1.0, 5.0], [10.0, 100.0]])
    np.testing.assert_allclose(pck_curve(errors, np.array([0.0, 5.0, 10.0, 50.0])), [0.0, 50.0, 75.0, 75.0])
