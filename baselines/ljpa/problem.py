"""The L-JPA problem: unary and pair costs of the candidates of one box, and its objective."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import fpmath

PROB_CLIP = 1e-6


def cost_from_probability(p: np.ndarray) -> np.ndarray:
    """``log((1 - p) / p)``, with p clipped to [1e-6, 1 - 1e-6] so costs stay finite."""
    p = np.clip(np.asarray(p, dtype=np.float64), PROB_CLIP, 1.0 - PROB_CLIP)
    return fpmath.log1p(-p) - fpmath.log(p)


@dataclass(frozen=True, eq=False)
class LjpaProblem:
    """Unary costs of n candidates and costs of the pairs ``(pair_i, pair_j)``, pair_i < pair_j.

    ``group`` (optional, (n,) integers): candidates the compiled search bounds together -- in a
    person box, the joint types. It changes the search, never the optimum.
    """

    unary: np.ndarray  # (n,)
    pair_i: np.ndarray  # (P,) intp
    pair_j: np.ndarray  # (P,) intp
    pair_cost: np.ndarray  # (P,)
    group: np.ndarray | None = None  # (n,) int

    @property
    def size(self) -> int:
        return int(self.unary.shape[0])

    @staticmethod
    def complete(unary: np.ndarray, pair_costs: np.ndarray, group: np.ndarray | None = None) -> LjpaProblem:
        """From a symmetric (n, n) matrix of pair costs (diagonal ignored)."""
        n = unary.shape[0]
        i, j = np.triu_indices(n, k=1)
        return LjpaProblem(np.asarray(unary, dtype=np.float64), i, j, np.asarray(pair_costs)[i, j], group)


def objective(problem: LjpaProblem, keep: np.ndarray) -> float:
    """``sum_d c_d v_d + sum_{d<d'} c_dd' v_d v_d'`` for a boolean selection."""
    v = np.asarray(keep, dtype=np.float64)
    return float(problem.unary @ v + problem.pair_cost @ (v[problem.pair_i] * v[problem.pair_j]))


def cost_matrix(problem: LjpaProblem) -> np.ndarray:
    """Symmetric (n, n) pair costs with a zero diagonal."""
    n = problem.size
    cost = np.zeros((n, n))
    cost[problem.pair_i, problem.pair_j] = problem.pair_cost
    return cost + cost.T


def fix_persistent(problem: LjpaProblem) -> np.ndarray:
    """(n,) int8: 1 / 0 for candidates whose value is the same in every optimum, -1 when open.

    With the others' values unknown, a candidate's marginal cost lies in
    ``[c_d + sum_d' min(0, c_dd'), c_d + sum_d' max(0, c_dd')]`` (sums over open or kept d').
    If the lower end is > 0, dropping d always lowers the cost: v_d = 0. If the upper end is < 0,
    keeping d always lowers it: v_d = 1. Fixing one candidate tightens the others' ranges, so the
    rules are applied until nothing changes. Exact: no optimum is cut off.
    """
    n = problem.size
    state = np.full(n, -1, dtype=np.int8)
    cost = cost_matrix(problem)
    while True:
        open_ = state == -1
        if not open_.any():
            return state
        active = state != 0  # open or kept: the candidates whose pairs can still count
        kept_part = cost[:, state == 1].sum(axis=1)
        open_cost = cost[:, open_]
        low = problem.unary + kept_part + np.minimum(open_cost, 0.0).sum(axis=1)
        high = problem.unary + kept_part + np.maximum(open_cost, 0.0).sum(axis=1)
        # A candidate's own (zero) diagonal entry adds nothing to either sum.
        drop = open_ & active & (low > 0)
        keep = open_ & (high < 0) & ~drop
        if not drop.any() and not keep.any():
            return state
        state[drop] = 0
        state[keep] = 1
