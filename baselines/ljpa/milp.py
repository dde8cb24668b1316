"""The L-JPA formulations as mixed-integer programs for HiGHS (``scipy.optimize.milp``): the
reduced linearisation (a solver of last resort for boxes the searches give up on) and the full
formulation with transitivity (small instances only, to check that the optima agree)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.optimize import Bounds, LinearConstraint, milp

from .problem import LjpaProblem, cost_matrix


def _rows(num_rows: int, num_cols: int, entries: list[tuple[np.ndarray, np.ndarray, float]]) -> sp.csr_matrix:
    """Sparse matrix from (row ids, column ids, value) blocks."""
    rows = np.concatenate([r for r, _, _ in entries])
    cols = np.concatenate([c for _, c, _ in entries])
    vals = np.concatenate([np.full(r.size, v) for r, _, v in entries])
    return sp.csr_matrix((vals, (rows, cols)), shape=(num_rows, num_cols))


def reduced_linearisation(problem: LjpaProblem) -> tuple[np.ndarray, sp.csr_matrix, np.ndarray]:
    """``(c, A, ub)`` of the reduced formulation ``min c.[v, y]  s.t.  A [v, y] <= ub``, 0 <= v, y <= 1,
    over v (n) and one y per pair with non-zero cost: ``y >= v_i + v_j - 1`` where c_ij > 0,
    ``y <= v_i, y <= v_j`` where c_ij < 0. Its LP relaxation is the roof dual."""
    n = problem.size
    nonzero = problem.pair_cost != 0
    pi, pj, pc = problem.pair_i[nonzero], problem.pair_j[nonzero], problem.pair_cost[nonzero]
    p = pc.size
    y = n + np.arange(p)
    rep = np.flatnonzero(pc > 0)  # y >= v_i + v_j - 1   <=>  v_i + v_j - y <= 1
    att = np.flatnonzero(pc < 0)  # y <= v_i, y <= v_j   <=>  y - v_i <= 0, y - v_j <= 0
    r0 = np.arange(rep.size)
    r1 = rep.size + np.arange(att.size)
    r2 = rep.size + att.size + np.arange(att.size)
    num_rows = rep.size + 2 * att.size
    a = _rows(
        num_rows,
        n + p,
        [
            (r0, pi[rep], 1.0), (r0, pj[rep], 1.0), (r0, y[rep], -1.0),
            (r1, y[att], 1.0), (r1, pi[att], -1.0),
            (r2, y[att], 1.0), (r2, pj[att], -1.0),
        ],
    )
    ub = np.concatenate([np.ones(rep.size), np.zeros(2 * att.size)])
    return np.concatenate([problem.unary, pc]), a, ub


def solve_milp(problem: LjpaProblem) -> np.ndarray:
    n = problem.size
    if not (problem.pair_cost != 0).any():
        return problem.unary < 0
    c, a, ub = reduced_linearisation(problem)
    p = c.size - n
    # y needs no integrality: given binary v, its rows and objective sign force y = v_i v_j.
    integrality = np.concatenate([np.ones(n), np.zeros(p)])
    res = milp(
        c,
        constraints=[LinearConstraint(a, -np.inf, ub)],
        bounds=Bounds(0.0, 1.0),
        integrality=integrality,
        options={"mip_rel_gap": 0.0},
    )
    if res.x is None:
        raise RuntimeError(f"L-JPA reduced ILP: HiGHS returned no solution ({res.message})")
    return res.x[:n] > 0.5


def solve_full(problem: LjpaProblem) -> tuple[np.ndarray, np.ndarray]:
    """Exact optimum of the full formulation (all pairs, transitivity, primary person).

    Returns (v, s): the (n,) node selection and the (n, n) symmetric boolean pair matrix.
    Intended for small instances only: it has 3 * C(n, 3) transitivity rows.
    """
    n = problem.size
    cost = cost_matrix(problem)
    iu, ju = np.triu_indices(n, k=1)
    p = iu.size
    pair_id = np.full((n, n), -1, dtype=np.intp)
    pair_id[iu, ju] = np.arange(p)
    pair_id[ju, iu] = np.arange(p)
    s = n + np.arange(p)
    entries = []
    row = 0

    def block(count):
        nonlocal row
        ids = row + np.arange(count)
        row += count
        return ids

    ub_parts = []
    r = block(p)  # s - v_i <= 0
    entries += [(r, s, 1.0), (r, iu, -1.0)]
    ub_parts.append(np.zeros(p))
    r = block(p)  # s - v_j <= 0
    entries += [(r, s, 1.0), (r, ju, -1.0)]
    ub_parts.append(np.zeros(p))
    r = block(p)  # v_i + v_j - s <= 1
    entries += [(r, iu, 1.0), (r, ju, 1.0), (r, s, -1.0)]
    ub_parts.append(np.ones(p))
    if n >= 3:
        a, b, c = np.array(list(_triples(n))).T
        ab, bc, ac = n + pair_id[a, b], n + pair_id[b, c], n + pair_id[a, c]
        for x, y, z in ((ab, bc, ac), (ab, ac, bc), (ac, bc, ab)):  # x + y - z <= 1
            r = block(a.size)
            entries += [(r, x, 1.0), (r, y, 1.0), (r, z, -1.0)]
            ub_parts.append(np.ones(a.size))
    matrix = _rows(row, n + p, entries)
    res = milp(
        np.concatenate([problem.unary, cost[iu, ju]]),
        constraints=[LinearConstraint(matrix, -np.inf, np.concatenate(ub_parts))],
        bounds=Bounds(0.0, 1.0),
        integrality=np.ones(n + p),
        options={"mip_rel_gap": 0.0},
    )
    if res.x is None:
        raise RuntimeError(f"L-JPA full ILP: HiGHS returned no solution ({res.message})")
    v = res.x[:n] > 0.5
    pairs = np.zeros((n, n), dtype=bool)
    pairs[iu, ju] = res.x[n:] > 0.5
    pairs |= pairs.T
    return v, pairs


def _triples(n: int):
    for a in range(n):
        for b in range(a + 1, n):
            for c in range(b + 1, n):
                yield a, b, c
