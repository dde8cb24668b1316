"""L2-penalised logistic regression whose result does not depend on the BLAS library.

scikit-learn's ``LogisticRegression`` (lbfgs) computes its products with BLAS, and OpenBLAS picks
its kernel by CPU: on the `small` train split the Haswell and Sandybridge kernels gave
coefficients ~4e-14 apart, enough to change the spatio-temporal graph's predictions on all 8 val
sequences. Here every product is an elementwise multiply followed by numpy's pairwise sum (one
fixed order, no BLAS), the Newton system is solved by a Cholesky factorisation written out in
Python (at most ~20 unknowns), and Newton's method runs to convergence, so the fit is the
optimum to rounding, computed in the same order on every machine.
"""

from __future__ import annotations

import math

import numpy as np

from . import fpmath

MAX_NEWTON_STEPS = 100
STEP_TOL = 1e-12  # stop when no parameter moves by more than this (relative to 1 + |value|)


def linear_predictor(x: np.ndarray, coef: np.ndarray, intercept: float) -> np.ndarray:
    """``intercept + x @ coef`` without BLAS: one column at a time, in column order."""
    z = np.full(x.shape[0], float(intercept))
    for j in range(x.shape[1]):
        z += x[:, j] * coef[j]
    return z


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * z))


def _objective(z: np.ndarray, y: np.ndarray, coef: np.ndarray, c: float) -> float:
    # log(1 + exp(-t z)) with t = +-1, written to not overflow; the penalty excludes the intercept.
    t = np.where(y, z, -z)
    loss = np.maximum(-t, 0.0) + fpmath.log1p(fpmath.exp(-np.abs(t)))
    return c * float(np.sum(loss)) + 0.5 * float(np.sum(coef * coef))


def _cholesky_solve(h: list[list[float]], g: list[float]) -> list[float]:
    """Solve ``h x = g`` for a symmetric positive definite h (a few dozen unknowns at most)."""
    n = len(g)
    low = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = h[i][j] - math.fsum(low[i][k] * low[j][k] for k in range(j))
            if i == j:
                if s <= 0.0:
                    raise ValueError("logistic regression: the Newton system is not positive definite")
                low[i][i] = math.sqrt(s)
            else:
                low[i][j] = s / low[j][j]
    u = [0.0] * n
    for i in range(n):
        u[i] = (g[i] - math.fsum(low[i][k] * u[k] for k in range(i))) / low[i][i]
    x = [0.0] * n
    for i in reversed(range(n)):
        x[i] = (u[i] - math.fsum(low[k][i] * x[k] for k in range(i + 1, n))) / low[i][i]
    return x


def fit_logistic_l2(x: np.ndarray, y: np.ndarray, c: float = 1.0) -> tuple[np.ndarray, float]:
    """Minimise ``c * sum_i logloss(y_i, b + x_i . w) + |w|^2 / 2`` (scikit-learn's objective
    for ``LogisticRegression(C=c)``; the intercept b is not penalised) by damped Newton steps.

    Returns ``(w, b)``. ``x`` should be standardised (the caller folds the scaling back).
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=bool)
    n, k = x.shape
    cols = [np.ascontiguousarray(x[:, j]) for j in range(k)]
    coef = np.zeros(k)
    intercept = 0.0
    z = linear_predictor(x, coef, intercept)
    value = _objective(z, y, coef, c)
    for _ in range(MAX_NEWTON_STEPS):
        p = _sigmoid(z)
        r = c * (p - y)
        s = c * p * (1.0 - p)
        # Unknowns ordered (w_0 .. w_{k-1}, b); gradient and Hessian by pairwise sums.
        grad = [float(np.sum(cols[j] * r)) + coef[j] for j in range(k)] + [float(np.sum(r))]
        sx = [cols[j] * s for j in range(k)]
        hess = [[0.0] * (k + 1) for _ in range(k + 1)]
        for i in range(k):
            for j in range(i + 1):
                hess[i][j] = hess[j][i] = float(np.sum(sx[i] * cols[j])) + (1.0 if i == j else 0.0)
            hess[k][i] = hess[i][k] = float(np.sum(sx[i]))
        hess[k][k] = float(np.sum(s))
        step = _cholesky_solve(hess, grad)
        # Halve the step until the objective does not increase (plain Newton can overshoot early).
        t = 1.0
        while True:
            new_coef = coef - t * np.array(step[:k])
            new_intercept = intercept - t * step[k]
            new_z = linear_predictor(x, new_coef, new_intercept)
            new_value = _objective(new_z, y, new_coef, c)
            if new_value <= value or t < 1e-10:
                break
            t *= 0.5
        moved = max(abs(t * v) / (1.0 + abs(w)) for v, w in zip(step, [*coef.tolist(), intercept]))
        coef, intercept, z, value = new_coef, new_intercept, new_z, new_value
        if moved <= STEP_TOL:
            return coef, float(intercept)
    raise ValueError(f"logistic regression: no convergence in {MAX_NEWTON_STEPS} Newton steps on {n} samples")
