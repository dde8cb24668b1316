"""Exact multicut by a cutting-plane ILP (HiGHS via ``scipy.optimize.milp``), for small windows.

LP phase with shortest-path separation of violated cycle inequalities, then an integer phase
adding cycle inequalities violated by the integer solution. Used to report the heuristics'
optimality gap; too slow for thesis-size windows.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse.csgraph import connected_components, shortest_path

from .problem import MulticutProblem, energy, first_occurrence_ids


@dataclass(frozen=True)
class IlpResult:
    labels: np.ndarray  # best feasible labeling found (None-equivalent: empty when none)
    energy: float  # energy of ``labels``
    bound: float  # proven lower bound on the optimal energy
    optimal: bool
    seconds: float
    num_cycle_constraints: int
    rounds: int


def _cycle_rows(paths: list[list[int]], cut_edges: list[int], num_edges: int) -> sp.csr_matrix:
    """Rows ``sum_{f in path} x_f - x_e >= 0`` for cycles made of a path plus the edge e."""
    rows, cols, vals = [], [], []
    for r, (path, e) in enumerate(zip(paths, cut_edges)):
        rows.extend([r] * (len(path) + 1))
        cols.extend(path)
        cols.append(e)
        vals.extend([1.0] * len(path))
        vals.append(-1.0)
    return sp.csr_matrix((vals, (rows, cols)), shape=(len(paths), num_edges))


def _paths_from_predecessors(pred: np.ndarray, sources: np.ndarray, targets: np.ndarray, eid) -> list[list[int]]:
    paths = []
    for row, t in zip(range(len(sources)), targets):
        path = []
        node = int(t)
        while pred[row, node] >= 0:
            prev = int(pred[row, node])
            path.append(eid[(min(prev, node), max(prev, node))])
            node = prev
        paths.append(path)
    return paths


def solve_ilp(
    problem: MulticutProblem,
    *,
    time_limit: float = 60.0,
    lp_rounds: int = 30,
    tolerance: float = 1e-6,
) -> IlpResult:
    """Exact multicut by cutting planes: ``min sum_e w_e x_e`` s.t. cycle inequalities, x binary.

    Cycle inequality for a cycle C and e in C: ``x_e <= sum_{f in C minus e} x_f``. Phase 1 solves
    LP relaxations and adds, for every edge (u, v) whose shortest u-v path under lengths x is shorter
    than x_uv, the inequality of that path. Phase 2 solves the MILP (relative gap 0, so HiGHS stops
    on its absolute gap 1e-6: the relative gap is meaningless with the objective's constant offset),
    and adds the cycles closed by every cut edge inside a component of joined edges, until the integer
    solution is a valid multicut, which is then optimal. On time-out the bound is the best of the LP
    relaxations' optima and the last MILP's dual bound (each relaxes the full problem).
    """
    start = time.perf_counter()
    n, e, w = problem.num_nodes, problem.edges, problem.weights
    m = e.shape[0]
    if m == 0:
        labels = np.arange(n, dtype=np.int64)
        return IlpResult(labels, 0.0, 0.0, True, time.perf_counter() - start, 0, 0)
    eid = {(int(a), int(b)): i for i, (a, b) in enumerate(e.tolist())}
    blocks: list[sp.csr_matrix] = []
    bounds = Bounds(np.zeros(m), np.ones(m))

    def constraints():
        if not blocks:
            return []
        return [LinearConstraint(sp.vstack(blocks).tocsr(), lb=0.0, ub=np.inf)]

    rounds = 0
    lp_bound = -np.inf
    for _ in range(lp_rounds):
        rounds += 1
        res = milp(w, constraints=constraints(), bounds=bounds, integrality=np.zeros(m))
        if res.x is None:
            break
        # Any relaxation with a subset of the cycle rows bounds the optimum from below.
        lp_bound = max(lp_bound, float(res.fun))
        x = np.clip(res.x, 0.0, 1.0)
        # Shortest paths under lengths x (tiny epsilon keeps zero-length edges in the sparse graph).
        graph = sp.csr_matrix((x + 1e-12, (e[:, 0], e[:, 1])), shape=(n, n))
        active = np.flatnonzero(x > tolerance)
        if active.size == 0:
            break
        sources = np.unique(e[active, 0])
        dist, pred = shortest_path(graph, directed=False, indices=sources, return_predecessors=True)
        row_of = np.searchsorted(sources, e[active, 0])
        violated = active[dist[row_of, e[active, 1]] < x[active] - tolerance]
        if violated.size == 0:
            break
        rows = np.searchsorted(sources, e[violated, 0])
        paths = _paths_from_predecessors(pred[rows], sources[rows], e[violated, 1], eid)
        blocks.append(_cycle_rows(paths, violated.tolist(), m))
        if time.perf_counter() - start > time_limit:
            break

    bound = lp_bound
    best_labels = np.arange(n, dtype=np.int64)
    best_energy = energy(problem, best_labels)
    optimal = False
    while True:
        rounds += 1
        remaining = time_limit - (time.perf_counter() - start)
        if remaining <= 0:
            break
        res = milp(
            w,
            constraints=constraints(),
            bounds=bounds,
            integrality=np.ones(m),
            options={"mip_rel_gap": 0.0, "time_limit": remaining},
        )
        if res.x is None:
            break
        dual = getattr(res, "mip_dual_bound", None)
        if res.status == 0:
            bound = max(bound, float(res.fun))
        elif dual is not None and np.isfinite(dual):
            bound = max(bound, float(dual))
        x = np.round(res.x)
        joined = x < 0.5
        graph = sp.csr_matrix((np.ones(int(joined.sum())), (e[joined, 0], e[joined, 1])), shape=(n, n))
        _, comp = connected_components(graph, directed=False)
        labels = first_occurrence_ids(comp)
        candidate = energy(problem, labels)
        if candidate < best_energy:
            best_labels, best_energy = labels, candidate
        violated = np.flatnonzero(~joined & (comp[e[:, 0]] == comp[e[:, 1]]))
        if violated.size == 0:
            optimal = res.status == 0
            break
        sources = np.unique(e[violated, 0])
        _, pred = shortest_path(graph, directed=False, unweighted=True, indices=sources, return_predecessors=True)
        rows = np.searchsorted(sources, e[violated, 0])
        paths = _paths_from_predecessors(pred[rows], sources[rows], e[violated, 1], eid)
        blocks.append(_cycle_rows(paths, violated.tolist(), m))
    num_rows = int(sum(b.shape[0] for b in blocks))
    if optimal:
        bound = best_energy
    return IlpResult(best_labels, best_energy, bound, optimal, time.perf_counter() - start, num_rows, rounds)
