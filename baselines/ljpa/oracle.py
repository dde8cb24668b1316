"""The numpy branch and bound of the reduced L-JPA problem: the test oracle of the compiled
search (:mod:`baselines.ljpa.search` returns the same optima), and the ``bnb-numpy`` solver.

Slow (Python per node) but short and readable; ``tests/test_baselines_ljpa.py`` checks the
compiled searches and HiGHS against it.
"""

from __future__ import annotations

import numpy as np

from .problem import LjpaProblem, cost_matrix

BNB_MAX_NODES = 20000  # numpy search: beyond this many nodes the instance goes to HiGHS instead


def branch_and_bound(problem: LjpaProblem, *, max_nodes: int | None = None) -> np.ndarray | None:
    """Exact depth-first branch and bound; None when it needs more than ``max_nodes`` nodes
    (default ``BNB_MAX_NODES``).

    A node is a partial assignment (kept set K, dropped set, open set O). With
    ``m_d = c_d + sum_{d' in K} c_dd'`` and ``N_d = sum_{d' in O} min(0, c_dd')``, every completion
    costs at least

        cost(K) + sum_{d in O} min(0, m_d + N_d / 2)

    (each open pair's negative cost split half to each end; positive pair costs dropped), and
    the node is pruned when this bound is not below the best complete cost found. Each node first
    applies the persistency rules of :func:`fix_persistent` under its assignment. Branching: the
    open candidate maximising ``min(-s_d, sum_{d' in O, s_d' < 0} max(0, c_dd'))`` with
    ``s = m + N / 2`` -- one that is attractive on its own but repels other attractive ones, so
    both branches move the bound -- kept-branch first. Ties between equal costs keep the first
    complete assignment found.
    """
    max_nodes = BNB_MAX_NODES if max_nodes is None else max_nodes
    n = problem.size
    cost = cost_matrix(problem)
    unary = problem.unary
    neg, pos = np.minimum(cost, 0.0), np.maximum(cost, 0.0)
    root = np.full(n, -1, dtype=np.int8)
    _propagate(unary, cost, neg, pos, root)
    best_state, best = None, np.inf
    stack = [root]
    visited = 0
    while stack:
        state = stack.pop()
        visited += 1
        if visited > max_nodes:
            return None
        open_ = state == -1
        kept = (state == 1).astype(np.float64)
        kept_part = cost @ kept
        kept_cost = float(unary @ kept + 0.5 * (kept_part @ kept))
        if not open_.any():
            if kept_cost < best:
                best, best_state = kept_cost, state
            continue
        open_ids = np.flatnonzero(open_)
        score = (unary + kept_part + 0.5 * (neg @ open_.astype(np.float64)))[open_ids]
        if kept_cost + float(np.minimum(score, 0.0).sum()) >= best:
            continue
        conflict = pos[np.ix_(open_ids, open_ids)] @ (score < 0)
        d = open_ids[np.argmax(np.minimum(-score, conflict))]
        for value in (0, 1):  # the last pushed (keep) is explored first
            child = state.copy()
            child[d] = value
            _propagate(unary, cost, neg, pos, child)
            stack.append(child)
    return best_state == 1


def _propagate(unary: np.ndarray, cost: np.ndarray, neg: np.ndarray, pos: np.ndarray, state: np.ndarray) -> None:
    """The persistency rules of :func:`fix_persistent` under a partial assignment, in place."""
    while True:
        open_ = state == -1
        if not open_.any():
            return
        open_f = open_.astype(np.float64)
        base = unary + cost @ (state == 1).astype(np.float64)
        drop = open_ & (base + neg @ open_f > 0)
        keep = open_ & (base + pos @ open_f < 0) & ~drop
        if not (drop.any() or keep.any()):
            return
        state[drop] = 0
        state[keep] = 1
