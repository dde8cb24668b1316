"""Minimum cost multicut (correlation clustering) on an undirected graph with edge weights.

Convention (see :mod:`.problem`): weights are attractive, ``w_e = log(p_e / (1 - p_e))``, and a
labeling's energy is ``sum_{e cut} w_e`` (minimised).

Modules:
  * :mod:`.problem` -- :class:`MulticutProblem`, :func:`energy`, :func:`join_cost`,
    :func:`connected_relabel`, :func:`first_occurrence_ids`, fixed-cluster contraction;
  * :mod:`.gaec_numpy` -- greedy additive edge contraction, dependency-free (heapq + numpy rows,
    dicts for sparse windows), pinned tie-breaking (largest weight first, then smallest (u, v));
  * :mod:`.kl_numpy` -- Kernighan-Lin style improvement: node-move passes keeping the best prefix,
    alternated with joins of clusters with positive connecting weight (KLj, Keuper et al. 2015);
  * :mod:`.compiled` -- the same GAEC and Kernighan-Lin compiled with numba, bit-identical labels
    (kernels in :mod:`.numba_kernels`, imported on first use; the numpy modules are their test
    oracle and the fallback without numba);
  * :mod:`.bioimage` -- GAEC + KLj from the MIT-licensed ``bioimage-cpp`` package;
  * :mod:`.ilp` -- exact cutting-plane ILP with HiGHS for small windows.

Solvers of :func:`solve`: ``"numba"`` (default; the numpy code when numba is not importable),
``"numpy"`` and ``"bioimage"``.
"""

from __future__ import annotations

import numpy as np

from . import compiled
from .bioimage import bioimage_available, solve_bioimage
from .gaec_numpy import gaec
from .kl_numpy import kernighan_lin
from .problem import (
    Contraction,
    MulticutProblem,
    connected_relabel,
    contract_fixed,
    energy,
    first_occurrence_ids,
    join_cost,
)

SOLVERS = ("numba", "numpy", "bioimage")
DEFAULT_SOLVER = "numba"

__all__ = [
    "DEFAULT_SOLVER", "SOLVERS", "Contraction",
    "MulticutProblem", "bioimage_available", "compiled", "connected_relabel", "contract_fixed", "energy",
    "first_occurrence_ids", "gaec", "join_cost", "kernighan_lin", "solve", "solve_bioimage",
]


def solve(
    problem: MulticutProblem,
    *,
    solver: str = DEFAULT_SOLVER,
    fixed_labels: np.ndarray | None = None,
) -> np.ndarray:
    """Heuristic multicut: GAEC then Kernighan-Lin, with fixed clusters contracted first.

    ``fixed_labels`` (n,) holds a cluster id >= 0 for nodes decided earlier and -1 for free nodes;
    a node keeps the cluster of the fixed node it joins, two fixed clusters never merge. Returns
    (n,) labels: for a node joined to fixed cluster f the label is f; other clusters get ids
    ``max(fixed) + 1, ...`` in order of first node. ``"numba"`` and ``"numpy"`` return identical
    labels.
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver: found {solver!r}; expected one of {SOLVERS}")
    contraction = contract_fixed(problem, fixed_labels)
    small = contraction.problem
    if small.num_nodes == 0:
        return np.zeros(0, dtype=np.int64)
    if solver == "bioimage":
        if not bioimage_available():
            raise RuntimeError("solver 'bioimage' needs the bioimage-cpp package (pip install bioimage-cpp)")
        labels = connected_relabel(small, solve_bioimage(small))
    elif solver == "numba" and compiled.available():
        labels = compiled.kernighan_lin(small, compiled.gaec(small))
    else:
        labels = kernighan_lin(small, gaec(small))
    labels = first_occurrence_ids(labels[contraction.node_map])
    return _assign_ids(labels, contraction.fixed_id[contraction.node_map])


def _assign_ids(labels: np.ndarray, fixed_of_node: np.ndarray) -> np.ndarray:
    """Map cluster labels to output ids: the fixed id of the cluster's fixed member, else fresh ids."""
    out = np.full(labels.size, -1, dtype=np.int64)
    has_fixed = fixed_of_node >= 0
    k = int(labels.max()) + 1 if labels.size else 0
    cluster_fixed = np.full(k, -1, dtype=np.int64)
    cluster_fixed[labels[has_fixed]] = fixed_of_node[has_fixed]
    free_clusters = np.flatnonzero(cluster_fixed < 0)
    start = int(fixed_of_node.max()) + 1 if has_fixed.any() else 0
    # Fresh ids follow the clusters' first node (labels are already in first-node order).
    cluster_fixed[free_clusters] = start + np.arange(free_clusters.size)
    out[:] = cluster_fixed[labels]
    return out
