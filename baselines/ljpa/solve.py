"""Exact solution of one reduced L-JPA problem, by the solver a caller names."""

from __future__ import annotations

import numpy as np

from . import search
from .milp import solve_milp
from .oracle import branch_and_bound
from .problem import LjpaProblem, cost_matrix, fix_persistent

SOLVERS = ("bnb", "bnb-numpy", "highs")
# Compiled search: about 10 s of search on the crowded boxes measured in docs/baselines.md
# (the worst needs 1.4e4 nodes); beyond it HiGHS, which proves such boxes with cuts at its root.
COMPILED_MAX_NODES = 1_000_000


def solve_reduced(problem: LjpaProblem, *, solver: str = "bnb") -> np.ndarray:
    """Exact optimum of ``min c.v + sum c_dd' v_d v_d'``; returns the (n,) boolean selection v.

    ``"bnb"``: the compiled branch and bound of :mod:`baselines.ljpa.search` with the problem's
    groups (HiGHS beyond ``COMPILED_MAX_NODES`` nodes).
    ``"bnb-numpy"``: candidates fixed by :func:`fix_persistent` are removed (the kept ones' pair
    costs fold into the unary costs of the rest) and the rest is solved by
    :func:`~baselines.ljpa.oracle.branch_and_bound` (the numpy test oracle), falling back to HiGHS
    beyond ``oracle.BNB_MAX_NODES`` nodes. ``"highs"``:
    the same reduction, then HiGHS on the reduced linearisation. All are exact; they can differ only
    between optima whose costs differ by less than HiGHS's absolute gap (1e-6), or between exactly
    equal optima.
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver: found {solver!r}; expected one of {SOLVERS}")
    n = problem.size
    if n == 0:
        return np.zeros(0, dtype=bool)
    if solver == "bnb":
        group = problem.group if problem.group is not None else np.arange(n)
        chosen, _nodes = search.search(cost_matrix(problem), problem.unary, group, COMPILED_MAX_NODES)
        if chosen is not None:
            return chosen
        solver = "highs"
    state = fix_persistent(problem)
    if (state >= 0).all():
        return state == 1
    sub = problem
    if (state >= 0).any():
        rest = np.flatnonzero(state == -1)
        kept = state == 1
        cost = cost_matrix(problem)
        sub = LjpaProblem.complete(problem.unary[rest] + cost[np.ix_(rest, np.flatnonzero(kept))].sum(axis=1),
                                   cost[np.ix_(rest, rest)])
    chosen = branch_and_bound(sub) if solver != "highs" else None
    if chosen is None:
        chosen = solve_milp(sub)
    if sub is problem:
        return chosen
    out = kept.copy()
    out[rest] = chosen
    return out
