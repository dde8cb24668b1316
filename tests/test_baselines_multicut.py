"""Multicut solvers: GAEC, Kernighan-Lin, fixed clusters, exact cutting-plane ILP."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.multicut import (
    MulticutProblem,
    connected_relabel,
    energy,
    gaec,
    join_cost,
    kernighan_lin,
    solve,
)
from baselines.multicut.ilp import solve_ilp


def _random_problem(seed: int, n: int = 14, density: float = 0.6) -> MulticutProblem:
    rng = np.random.default_rng(seed)
    truth = rng.integers(0, 3, n)
    iu, ju = np.triu_indices(n, 1)
    keep = rng.random(iu.size) < density
    iu, ju = iu[keep], ju[keep]
    same = truth[iu] == truth[ju]
    p = np.clip(np.where(same, rng.beta(3, 2, iu.size), rng.beta(2, 3, iu.size)), 1e-3, 1 - 1e-3)
    return MulticutProblem.from_pairs(n, iu, ju, np.log(p / (1 - p)))


def _partitions(items):
    if not items:
        yield []
        return
    first, rest = items[0], items[1:]
    for part in _partitions(rest):
        for i in range(len(part)):
            yield part[:i] + [[first] + part[i]] + part[i + 1 :]
        yield [[first]] + part


def _brute_force_energy(problem: MulticutProblem) -> float:
    best = np.inf
    for part in _partitions(list(range(problem.num_nodes))):
        labels = np.empty(problem.num_nodes, dtype=np.intp)
        for k, block in enumerate(part):
            labels[block] = k
        best = min(best, energy(problem, labels))
    return best


def test_gaec_joins_positive_triangle_and_cuts_negative_edge():
    # 0-1-2 attract each other, 3 repels 2 and has no other edge.
    problem = MulticutProblem(4, np.array([[0, 1], [1, 2], [0, 2], [2, 3]]), np.array([2.0, 1.0, 0.5, -1.0]))
    assert gaec(problem).tolist() == [0, 0, 0, 1]
    assert energy(problem, gaec(problem)) == -1.0
    assert join_cost(problem, gaec(problem)) == -3.5


def test_gaec_sums_parallel_edges_after_contraction():
    # 0-1 joins first (3.0); then the cluster {0,1} sees 2 with -1 + 2 = 1 > 0 and absorbs it.
    problem = MulticutProblem(3, np.array([[0, 1], [0, 2], [1, 2]]), np.array([3.0, -1.0, 2.0]))
    assert gaec(problem).tolist() == [0, 0, 0]


def test_gaec_tie_breaking_is_smallest_pair_first():
    # Equal weights on 0-1 and 1-2, and 0-2 repels strongly: whichever joins first wins; (0, 1) does.
    problem = MulticutProblem(3, np.array([[0, 1], [1, 2], [0, 2]]), np.array([1.0, 1.0, -5.0]))
    assert gaec(problem).tolist() == [0, 0, 1]


def test_kernighan_lin_never_increases_energy_and_fixes_a_gaec_mistake():
    improved = 0
    for seed in range(12):
        problem = _random_problem(seed)
        start = gaec(problem)
        better = kernighan_lin(problem, start)
        assert energy(problem, better) <= energy(problem, start) + 1e-12
        improved += energy(problem, better) < energy(problem, start) - 1e-9
    assert improved >= 1


def test_ilp_matches_brute_force_on_seven_nodes():
    for seed in range(4):
        problem = _random_problem(seed, n=7, density=0.8)
        result = solve_ilp(problem, time_limit=30)
        assert result.optimal
        assert result.energy == pytest.approx(_brute_force_energy(problem), abs=1e-9)
        assert result.bound == pytest.approx(result.energy, abs=1e-9)


def test_ilp_result_is_a_valid_multicut_with_transitivity():
    problem = _random_problem(3, n=14)
    labels = solve_ilp(problem, time_limit=30).labels
    # Transitivity: every joined pair is in one connected component of joined edges.
    assert np.array_equal(connected_relabel(problem, labels), labels)


def test_fixed_clusters_never_merge_even_when_attracted():
    # Nodes 0 and 1 are fixed in different clusters (7 and 9); a free node 2 attracts both.
    problem = MulticutProblem(3, np.array([[0, 1], [0, 2], [1, 2]]), np.array([10.0, 4.0, 3.0]))
    labels = solve(problem, fixed_labels=np.array([7, 9, -1]))
    assert labels.tolist() == [7, 9, 7]


def test_fixed_cluster_is_kept_together_and_new_clusters_get_fresh_ids():
    # 0 and 1 fixed together although they repel; 2-3 is a new cluster after the largest fixed id.
    problem = MulticutProblem(4, np.array([[0, 1], [2, 3], [1, 2]]), np.array([-5.0, 2.0, -1.0]))
    labels = solve(problem, fixed_labels=np.array([4, 4, -1, -1]))
    assert labels.tolist() == [4, 4, 5, 5]


def test_connected_relabel_splits_a_disconnected_label():
    problem = MulticutProblem(4, np.array([[0, 1], [2, 3]]), np.array([1.0, 1.0]))
    assert connected_relabel(problem, np.array([0, 0, 0, 0])).tolist() == [0, 0, 1, 1]


def test_bioimage_solver_agrees_with_numpy_on_easy_graph():
    problem = _random_problem(5)
    numpy_labels = solve(problem, solver="numpy")
    bio_labels = solve(problem, solver="bioimage")
    assert energy(problem, bio_labels) == pytest.approx(energy(problem, numpy_labels), abs=1e-9)


def test_problem_rejects_unordered_edges():
    with pytest.raises(ValueError, match="u >= v"):
        MulticutProblem(2, np.array([[1, 0]]), np.array([1.0]))


def test_heuristic_reaches_the_ilp_optimum_on_planted_clusters():
    # Three planted groups of five: +2 inside, -2 across, with a few noisy flips of +-0.5.
    rng = np.random.default_rng(0)
    truth = np.repeat(np.arange(3), 5)
    iu, ju = np.triu_indices(15, 1)
    w = np.where(truth[iu] == truth[ju], 2.0, -2.0) + rng.choice([-0.5, 0.0, 0.5], iu.size)
    problem = MulticutProblem.from_pairs(15, iu, ju, w)
    exact = solve_ilp(problem, time_limit=30)
    assert exact.optimal
    assert energy(problem, solve(problem)) == pytest.approx(exact.energy, abs=1e-9)
    assert solve(problem).tolist() == truth.tolist()


def test_dense_and_dict_gaec_contract_identically(monkeypatch):
    import baselines.multicut.gaec_numpy as multicut_module

    problems = [_random_problem(seed, n=40, density=0.5) for seed in range(4)]
    rng = np.random.default_rng(7)
    # Integer weights: many equal weights and exact sums, so every tie-breaking rule is exercised.
    iu, ju = np.triu_indices(30, 1)
    problems.append(MulticutProblem.from_pairs(30, iu, ju, rng.integers(-3, 4, iu.size).astype(float)))
    monkeypatch.setattr(multicut_module, "GAEC_DENSE_MIN_EDGES_PER_NODE", 0.0)
    dense = [gaec(p) for p in problems]
    monkeypatch.setattr(multicut_module, "GAEC_DENSE_MAX_NODES", -1)
    for problem, labels in zip(problems, dense):
        assert gaec(problem).tolist() == labels.tolist()


def test_from_pairs_binned_and_sorted_paths_agree(monkeypatch):
    import baselines.multicut.problem as multicut_module

    rng = np.random.default_rng(3)
    u, v, w = rng.integers(0, 20, 300), rng.integers(0, 20, 300), rng.normal(size=300)
    binned = MulticutProblem.from_pairs(20, u, v, w)
    monkeypatch.setattr(multicut_module, "_DENSE_PAIR_NODES", 0)
    sorted_ = MulticutProblem.from_pairs(20, u, v, w)
    assert binned.edges.tolist() == sorted_.edges.tolist()
    assert binned.weights.tolist() == sorted_.weights.tolist()
