"""The multicut problem: graph and weights, energies, relabelling, fixed-cluster contraction.

Convention: weights are *attractive*, ``w_e = log(p_e / (1 - p_e))`` for the probability p_e that the
two endpoints belong together. A labeling cuts edge e when its endpoints get different labels and

    energy(labels) = sum_{e cut} w_e                                   (minimised)
    edge term of the thesis ILP = sum_e c_e s_e with c_e = -w_e, s_e = 1 - x_e
                                 = energy(labels) - sum_e w_e           (same minimiser; constant offset)

Fixed nodes (labels decided in an earlier window) are handled by contracting each fixed cluster to
one node first and forbidding joins between different fixed clusters with a weight below minus the
total absolute weight, so no solver ever profits from merging them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

_DENSE_PAIR_NODES = 1024  # from_pairs bins keys in an n^2 table up to here (8 MB)


@dataclass(frozen=True, eq=False)
class MulticutProblem:
    """Graph with ``num_nodes`` nodes, edges ``(u, v)`` with u < v (unique) and attractive weights."""

    num_nodes: int
    edges: np.ndarray  # (E, 2) intp
    weights: np.ndarray  # (E,) float64

    def __post_init__(self) -> None:
        edges = np.asarray(self.edges)
        weights = np.asarray(self.weights)
        if edges.ndim != 2 or edges.shape[1] != 2:
            raise ValueError(f"edges: found shape {edges.shape}; expected (E, 2)")
        if weights.shape != (edges.shape[0],):
            raise ValueError(f"weights: found shape {weights.shape}; expected ({edges.shape[0]},)")
        if edges.size and (edges.min() < 0 or edges.max() >= self.num_nodes):
            raise ValueError(f"edges: found node ids outside 0..{self.num_nodes - 1}")
        if edges.size and np.any(edges[:, 0] >= edges[:, 1]):
            raise ValueError("edges: found (u, v) with u >= v; expected u < v")
        if not np.all(np.isfinite(weights)):
            raise ValueError("weights: found non-finite values; expected finite weights")

    @staticmethod
    def from_pairs(num_nodes: int, u: np.ndarray, v: np.ndarray, w: np.ndarray) -> MulticutProblem:
        """Build from arbitrary pairs: orders each pair, sums parallel edges, drops self loops."""
        u = np.asarray(u, dtype=np.intp)
        v = np.asarray(v, dtype=np.intp)
        w = np.asarray(w, dtype=np.float64)
        keep = u != v
        lo, hi, w = np.minimum(u, v)[keep], np.maximum(u, v)[keep], w[keep]
        key = lo.astype(np.int64) * num_nodes + hi
        if num_nodes <= _DENSE_PAIR_NODES:
            # Bin per (lo, hi) key without sorting; bincount adds in input order either way, so the
            # sums are bit-identical to the np.unique path.
            counts = np.bincount(key, minlength=num_nodes * num_nodes)
            uniq = np.flatnonzero(counts)
            summed = np.bincount(key, weights=w, minlength=num_nodes * num_nodes)[uniq]
        else:
            uniq, inverse = np.unique(key, return_inverse=True)
            summed = np.bincount(inverse, weights=w, minlength=uniq.size)
        edges = np.stack([uniq // num_nodes, uniq % num_nodes], axis=1).astype(np.intp)
        return MulticutProblem(num_nodes, edges, summed)


def energy(problem: MulticutProblem, labels: np.ndarray) -> float:
    """``sum_{e cut} w_e`` (lower is better)."""
    labels = np.asarray(labels)
    cut = labels[problem.edges[:, 0]] != labels[problem.edges[:, 1]]
    return float(problem.weights[cut].sum())


def join_cost(problem: MulticutProblem, labels: np.ndarray) -> float:
    """Edge term of the thesis ILP, ``sum_{e joined} c_e`` with ``c_e = -w_e`` (lower is better)."""
    return energy(problem, labels) - float(problem.weights.sum())


def connected_relabel(problem: MulticutProblem, labels: np.ndarray) -> np.ndarray:
    """Split labels into connected components of joined edges; ids 0.. in order of first node.

    Solvers may return a label whose nodes are not connected by joined edges; as a multicut that
    label is several clusters (no edge between the parts, so the energy is unchanged).
    """
    labels = np.asarray(labels)
    n = problem.num_nodes
    e = problem.edges
    joined = labels[e[:, 0]] == labels[e[:, 1]]
    graph = sp.csr_matrix(
        (np.ones(int(joined.sum())), (e[joined, 0], e[joined, 1])), shape=(n, n)
    )
    _, comp = connected_components(graph, directed=False)
    return first_occurrence_ids(comp)


def first_occurrence_ids(labels: np.ndarray) -> np.ndarray:
    """Ids 0.. in order of each label's first occurrence (the canonical form every solver returns)."""
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.empty(first.size, dtype=np.intp)
    rank[np.argsort(first, kind="stable")] = np.arange(first.size)
    return rank[inverse.ravel()]


# --------------------------------------------------------------------------- fixed clusters


@dataclass(frozen=True, eq=False)
class Contraction:
    """A problem with every fixed cluster contracted to one node."""

    problem: MulticutProblem
    node_map: np.ndarray  # (n,) original node -> contracted node
    fixed_id: np.ndarray  # (m,) fixed cluster id of each contracted node, -1 when free


def contract_fixed(problem: MulticutProblem, fixed_labels: np.ndarray | None) -> Contraction:
    """Contract fixed clusters (``fixed_labels >= 0``) and forbid joins between two of them.

    Forbidden pairs get weight ``-(1 + sum |w|)``: joining them costs more than any labeling gains.
    """
    n = problem.num_nodes
    if fixed_labels is None or not np.any(np.asarray(fixed_labels) >= 0):
        return Contraction(problem, np.arange(n, dtype=np.intp), np.full(n, -1, dtype=np.int64))
    fixed_labels = np.asarray(fixed_labels, dtype=np.int64)
    if fixed_labels.shape != (n,):
        raise ValueError(f"fixed_labels: found shape {fixed_labels.shape}; expected ({n},)")
    fixed_ids = np.unique(fixed_labels[fixed_labels >= 0])
    free = np.flatnonzero(fixed_labels < 0)
    node_map = np.empty(n, dtype=np.intp)
    node_map[fixed_labels >= 0] = np.searchsorted(fixed_ids, fixed_labels[fixed_labels >= 0])
    node_map[free] = fixed_ids.size + np.arange(free.size)
    m = fixed_ids.size + free.size
    u, v = node_map[problem.edges[:, 0]], node_map[problem.edges[:, 1]]
    big = 1.0 + float(np.abs(problem.weights).sum())
    fu, fv = np.triu_indices(fixed_ids.size, k=1)
    contracted = MulticutProblem.from_pairs(
        m,
        np.concatenate([u, fu]),
        np.concatenate([v, fv]),
        np.concatenate([problem.weights, np.zeros(fu.size)]),
    )
    weights = contracted.weights.copy()
    both_fixed = (contracted.edges[:, 0] < fixed_ids.size) & (contracted.edges[:, 1] < fixed_ids.size)
    weights[both_fixed] = -big
    fixed_id = np.concatenate([fixed_ids, np.full(free.size, -1, dtype=np.int64)])
    return Contraction(MulticutProblem(m, contracted.edges, weights), node_map, fixed_id)

