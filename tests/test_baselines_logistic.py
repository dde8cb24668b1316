"""The baselines' logistic regression: scikit-learn's optimum, computed without BLAS, so the
trained models are the same bits whichever OpenBLAS kernel the CPU selects."""

import os
import subprocess
import sys

import numpy as np
import pytest
from sklearn.linear_model import LogisticRegression

from baselines.logistic import fit_logistic_l2, linear_predictor


def _data(n=5000, k=6, seed=1):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, k))
    w = rng.normal(size=k)
    y = rng.random(n) < 1.0 / (1.0 + np.exp(-(x @ w - 0.4)))
    return x, y


@pytest.mark.parametrize("c", [0.01, 1.0, 100.0])
def test_fit_is_scikit_learns_optimum(c):
    x, y = _data()
    coef, intercept = fit_logistic_l2(x, y, c=c)
    ref = LogisticRegression(C=c, tol=1e-12, max_iter=100_000).fit(x, y)
    np.testing.assert_allclose(coef, ref.coef_[0], atol=1e-8)
    assert intercept == pytest.approx(ref.intercept_[0], abs=1e-8)


def test_separable_data_stays_finite_with_the_penalty():
    x = np.array([[-2.0], [-1.0], [1.0], [2.0]])
    y = np.array([False, False, True, True])
    coef, intercept = fit_logistic_l2(x, y, c=1.0)
    ref = LogisticRegression(C=1.0, tol=1e-12, max_iter=100_000).fit(x, y)
    np.testing.assert_allclose(coef, ref.coef_[0], atol=1e-8)
    assert intercept == pytest.approx(ref.intercept_[0], abs=1e-8)


def test_linear_predictor_is_the_matrix_product():
    x, _ = _data(n=100)
    w = np.arange(1.0, 7.0)
    np.testing.assert_allclose(linear_predictor(x, w, 0.5), x @ w + 0.5, rtol=1e-12, atol=1e-12)


_FIT = """
import sys, numpy as np
from baselines.logistic import fit_logistic_l2
rng = np.random.default_rng(3)
x = rng.normal(size=(20000, 12)); w = rng.normal(size=12)
y = rng.random(20000) < 1 / (1 + np.exp(-(x @ w)))
coef, b = fit_logistic_l2(x, y)
sys.stdout.write(np.append(coef, b).tobytes().hex())
"""


def test_fit_does_not_depend_on_the_openblas_kernel():
    """Before, scikit-learn's lbfgs gave coefficients ~4e-14 apart under these two kernels (on the
    `small` train split), which changed the spatio-temporal graph's val predictions."""
    out = {}
    for kernel in ("Haswell", "Prescott"):
        env = dict(os.environ, OPENBLAS_CORETYPE=kernel)
        out[kernel] = subprocess.run([sys.executable, "-c", _FIT], env=env, check=True,
                                     capture_output=True, text=True).stdout
    assert out["Haswell"] and out["Haswell"] == out["Prescott"]
