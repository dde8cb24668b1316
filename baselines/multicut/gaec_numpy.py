"""Greedy additive edge contraction (GAEC) in numpy and dicts: the dependency-free solver and oracle.

Pinned tie-breaking (largest weight first, then smallest (u, v); the cluster with more neighbours
keeps its id), so every implementation -- these two and the compiled one in
:mod:`baselines.multicut.compiled` -- contracts the same edges in the same order.
"""

from __future__ import annotations

import heapq

import numpy as np

from .problem import MulticutProblem, first_occurrence_ids

# Dense bookkeeping holds an (m, m) float64 matrix over the m nodes with a positive edge; above
# this many such nodes (72 MB) the dict-of-dicts contraction is used instead (same result).
GAEC_DENSE_MAX_NODES = 3000
# Dicts cost a Python step per edge (set-up) and per neighbour of each contracted node; rows cost
# O(n) numpy work per contracted node. Measured on the `small` test windows, rows win from about
# 40 edges per contractible node (2.0x at 73, 1.2x at 47) and lose below (1.4x slower at 17); the
# cluster graphs of the Kernighan-Lin join passes (few contractible nodes) are far above.
GAEC_DENSE_MIN_EDGES_PER_NODE = 40.0


def gaec(problem: MulticutProblem) -> np.ndarray:
    """Greedy additive edge contraction: contract the heaviest positive edge until none is left.

    After contracting (a, b), parallel edges are summed: ``w(ab, x) = w(a, x) + w(b, x)``.
    Ties are broken by the smaller (u, v) pair (heap order), so runs are reproducible; the cluster
    with more neighbours keeps its id (ties: u). Returns labels 0.. in order of each cluster's
    first node. Two exact implementations of the same contraction sequence: numpy rows
    (:func:`_gaec_dense`) for graphs with many edges per contractible node (at least
    ``GAEC_DENSE_MIN_EDGES_PER_NODE``) and at most ``GAEC_DENSE_MAX_NODES`` contractible nodes,
    dicts (:func:`_gaec_dict`) otherwise.
    """
    n = problem.num_nodes
    positive = problem.weights > 0
    contractible = np.unique(problem.edges[positive])
    edges_per_node = problem.edges.shape[0] / max(contractible.size, 1)
    if contractible.size <= GAEC_DENSE_MAX_NODES and edges_per_node >= GAEC_DENSE_MIN_EDGES_PER_NODE:
        parent = _gaec_dense(problem, contractible)
    else:
        parent = _gaec_dict(problem)
    roots = np.asarray(parent, dtype=np.intp) if n else np.zeros(0, dtype=np.intp)
    # Path compression, vectorised: repeat until every node points at a root.
    while True:
        nxt = roots[roots]
        if np.array_equal(nxt, roots):
            break
        roots = nxt
    return first_occurrence_ids(roots)


def _positive_heap(problem: MulticutProblem) -> list[tuple[float, int, int]]:
    """Heap entries ``(-w, u, v)`` of the positive edges, sorted (a sorted list is a heap)."""
    positive = problem.weights > 0
    u, v, w = problem.edges[positive, 0], problem.edges[positive, 1], problem.weights[positive]
    order = np.lexsort((v, u, -w))
    return list(zip((-w[order]).tolist(), u[order].tolist(), v[order].tolist()))


def _gaec_dict(problem: MulticutProblem) -> list[int]:
    """GAEC with one dict of neighbour weights per node; returns the parent of every node."""
    n = problem.num_nodes
    adjacency: list[dict[int, float]] = [dict() for _ in range(n)]
    for u, v, w in zip(problem.edges[:, 0].tolist(), problem.edges[:, 1].tolist(), problem.weights.tolist()):
        adjacency[u][v] = w
        adjacency[v][u] = w
    heap = _positive_heap(problem)
    parent = list(range(n))
    while heap:
        neg_w, u, v = heapq.heappop(heap)
        # Stale entries: an endpoint was merged away or the weight changed since the push.
        if parent[u] != u or parent[v] != v or adjacency[u].get(v) != -neg_w:
            continue
        # Merge the smaller adjacency into the larger one.
        keep, gone = (u, v) if len(adjacency[u]) >= len(adjacency[v]) else (v, u)
        parent[gone] = keep
        keep_adj = adjacency[keep]
        del keep_adj[gone]
        gone_adj = adjacency[gone]
        del gone_adj[keep]
        for x, w in gone_adj.items():
            x_adj = adjacency[x]
            del x_adj[gone]
            merged = keep_adj.get(x, 0.0) + w
            keep_adj[x] = merged
            x_adj[keep] = merged
            if merged > 0:
                heapq.heappush(heap, (-merged, min(keep, x), max(keep, x)))
        adjacency[gone] = {}
    return parent


def _gaec_dense(problem: MulticutProblem, contractible: np.ndarray) -> list[int]:
    """GAEC with numpy rows: the same contraction sequence and sums as :func:`_gaec_dict`.

    Only the m nodes with a positive edge can ever be contracted (a summed weight is positive
    only if one of its terms is), so weights live in an (m, m) matrix; absent edges hold 0.0,
    which leaves every sum ``w(a, x) + w(b, x)`` bit-identical to the dict version. Neighbour
    sets are an (m, n) boolean matrix, because the keep rule counts all neighbours.
    """
    n, m = problem.num_nodes, contractible.size
    e, w = problem.edges, problem.weights
    local = np.full(n, -1, dtype=np.intp)
    local[contractible] = np.arange(m)
    lu, lv = local[e[:, 0]], local[e[:, 1]]
    both = (lu >= 0) & (lv >= 0)
    weight = np.zeros((m, m))
    weight[lu[both], lv[both]] = w[both]
    weight[lv[both], lu[both]] = w[both]
    linked = np.zeros((m, n), dtype=bool)
    linked[lu[lu >= 0], e[lu >= 0, 1]] = True
    linked[lv[lv >= 0], e[lv >= 0, 0]] = True
    degree = np.bincount(e.ravel(), minlength=n)
    heap = _positive_heap(problem)
    parent = list(range(n))
    while heap:
        neg_w, u, v = heapq.heappop(heap)
        if parent[u] != u or parent[v] != v:
            continue
        iu, iv = local[u], local[v]
        if not linked[iu, v] or weight[iu, iv] != -neg_w:
            continue  # stale: the weight changed since the push
        keep, gone, ik, ig = (u, v, iu, iv) if degree[u] >= degree[v] else (v, u, iv, iu)
        parent[gone] = keep
        keep_links, gone_links = linked[ik], linked[ig]
        keep_links[gone] = False
        gone_links[keep] = False
        # A common neighbour loses its edge to gone; the others now see keep instead of gone.
        degree[keep_links & gone_links] -= 1
        keep_links |= gone_links
        degree[keep] = np.count_nonzero(keep_links)
        rows = local[np.flatnonzero(gone_links)]
        rows = rows[rows >= 0]
        linked[rows, gone] = False
        linked[rows, keep] = True
        gone_links[:] = False
        keep_weights = weight[ik]
        keep_weights += weight[ig]
        keep_weights[ik] = 0.0
        keep_weights[ig] = 0.0
        weight[rows, ik] = keep_weights[rows]
        weight[ig, :] = 0.0
        weight[rows, ig] = 0.0
        rows = rows[keep_weights[rows] > 0]
        if rows.size:
            xs = contractible[rows]
            for item in zip((-keep_weights[rows]).tolist(), np.minimum(xs, keep).tolist(),
                            np.maximum(xs, keep).tolist()):
                heapq.heappush(heap, item)
    return parent
