"""GAEC + KLj of the MIT-licensed ``bioimage-cpp`` package (optional dependency)."""

from __future__ import annotations

import numpy as np

from .problem import MulticutProblem


def bioimage_available() -> bool:
    try:
        import bioimage_cpp.graph  # noqa: F401
    except ImportError:
        return False
    return True


def solve_bioimage(problem: MulticutProblem) -> np.ndarray:
    from bioimage_cpp import graph as bgraph
    from bioimage_cpp.graph import multicut as bmc

    g = bgraph.undirected_graph(problem.num_nodes)
    if problem.edges.shape[0]:
        g.insert_edges(problem.edges.astype(np.uint64))
    objective = bmc.MulticutObjective(g, problem.weights)
    # Pinned settings (no noise, fixed seed) so reference runs are reproducible.
    bmc.GreedyAdditiveMulticut(add_noise=False, seed=42).optimize(objective)
    labels = bmc.KernighanLinMulticut(number_of_outer_iterations=100).optimize(objective)
    return np.asarray(labels, dtype=np.int64)
