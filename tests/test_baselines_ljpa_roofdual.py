"""The roof-dual branch and bound of L-JPA (baselines/ljpa/flow.py, flow_network.py): the bound is
the LP relaxation, the search finds the enumerated optimum, gives up within its limits, and its
undo trail, branching and bit tricks do what they say."""

from __future__ import annotations

import numpy as np
import pytest
from ljpa_builders import GROUPINGS, crowd_problem, enumerated_optimum, random_problem

import baselines.ljpa as ljpa_module
from baselines.ljpa import LjpaProblem, flow_network, objective, solve_reduced
from baselines.ljpa import flow as ljpa_flow
from baselines.ljpa import search as ljpa_search
from baselines.ljpa import sums as ljpa_sums


def _lp_relaxation(problem: LjpaProblem) -> float:
    """The reduced formulation's LP relaxation by HiGHS: the roof dual, without the max flow."""
    from scipy.optimize import linprog

    c, a, ub = ljpa_module.reduced_linearisation(problem)
    res = linprog(c, A_ub=a, b_ub=ub, bounds=(0, 1), method="highs")
    assert res.status == 0
    return float(res.fun)


def test_roof_dual_equals_the_lp_relaxation():
    # The max-flow bound is the LP optimum (the frustrated problems: half-integral, below the optimum).
    for seed in range(12):
        problem = random_problem(18, 400 + seed) if seed % 3 == 0 else crowd_problem(20, 400 + seed)
        cost = ljpa_module.cost_matrix(problem)
        bound = ljpa_flow.root_bound(cost, problem.unary)
        assert bound == pytest.approx(_lp_relaxation(problem), abs=1e-7)
        assert bound <= objective(problem, solve_reduced(problem, solver="highs")) + 1e-9


def test_roof_dual_on_a_hand_checked_problem():
    # f = -1 v0 - 1 v1 + 3 v0 v1 : optimum -1 (either alone); LP: v = 1/2, y = 0 -> -1 as well.
    # With a third candidate attracted to both, -1 v2 - 2 v0 v2 - 2 v1 v2: optimum -4 (v0, v2 or
    # v1, v2); LP v = (1/2, 1/2, 1), y01 = 0, y02 = y12 = 1/2 -> -1/2 - 1/2 - 1 - 1 - 1 = -4.
    cost = np.array([[0.0, 3.0, -2.0], [3.0, 0.0, -2.0], [-2.0, -2.0, 0.0]])
    unary = np.array([-1.0, -1.0, -1.0])
    assert ljpa_flow.root_bound(cost[:2, :2], unary[:2]) == pytest.approx(-1.0)
    assert ljpa_flow.root_bound(cost, unary) == pytest.approx(-4.0)
    # A frustrated triangle: three candidates, each pair repels; each alone worth -2 -> optimum -2,
    # LP v = 1/2 each with y = 0 -> -3 (the gap the search closes by branching).
    frustrated = np.full((3, 3), 5.0) - np.diag(np.full(3, 5.0))
    assert ljpa_flow.root_bound(frustrated, np.full(3, -2.0)) == pytest.approx(-3.0)
    chosen, nodes = ljpa_flow.search(frustrated, np.full(3, -2.0), 100)
    assert chosen.sum() == 1 and nodes > 1


@pytest.mark.parametrize("start", ["none", "optimum", "worst single"])
def test_roof_dual_search_finds_theenumerated_optimum(start):
    branched = 0
    for seed in range(60):
        problem = random_problem(13, 500 + seed) if seed % 4 == 0 else crowd_problem(14, 500 + seed)
        cost = ljpa_module.cost_matrix(problem)
        best = enumerated_optimum(problem)
        incumbent = {"none": None, "optimum": best,
                     "worst single": np.eye(problem.size, dtype=bool)[int(np.argmax(problem.unary))]}[start]
        chosen, nodes = ljpa_flow.search(cost, problem.unary, 10**6, incumbent)
        assert objective(problem, chosen) == pytest.approx(objective(problem, best), abs=1e-9), (start, seed)
        if start == "optimum":  # never replaced by an equal solution
            assert chosen.tolist() == best.tolist()
        branched += nodes > 1
    assert branched >= 10  # not all decided by the root bound and persistency


def test_roof_dual_search_on_a_crowded_box_agrees_with_highs():
    for seed in range(3):
        problem = crowd_problem(40, 600 + seed, people=4)
        cost = ljpa_module.cost_matrix(problem)
        chosen, _ = ljpa_flow.search(cost, problem.unary, 10**6)
        assert objective(problem, chosen) == pytest.approx(objective(problem, solve_reduced(problem, solver="highs")),
                                                           abs=1e-6)


def test_roof_dual_search_gives_up_beyond_its_node_limit():
    problem = crowd_problem(30, 719, people=4)  # 33 nodes
    assert ljpa_flow.search(ljpa_module.cost_matrix(problem), problem.unary, 1)[0] is None


def test_the_tree_search_hands_over_to_the_roof_dual_search(monkeypatch):
    # With the first stage cut to one node every problem is proved by the second, from whatever
    # the first found; the optimum must not change.
    monkeypatch.setattr(ljpa_search, "TREE_NODES", 1)
    calls = []
    original = ljpa_flow.search

    def spy(*args, **kwargs):
        calls.append(args)
        return original(*args, **kwargs)

    monkeypatch.setattr(ljpa_search.flow, "search", spy)
    for seed in range(20):
        problem = crowd_problem(14, 800 + seed)
        group = GROUPINGS["joint types of <= 5"](problem.size, np.random.default_rng(seed))
        chosen, _nodes = ljpa_search.search(ljpa_module.cost_matrix(problem), problem.unary, group, 10**6)
        best = enumerated_optimum(problem)
        assert objective(problem, chosen) == pytest.approx(objective(problem, best), abs=1e-9), seed
    assert calls, "the second stage never ran"


def test_single_flips_only_improve_and_end_in_a_local_optimum():
    for seed in range(20):
        problem = crowd_problem(16, 900 + seed)
        cost = ljpa_module.cost_matrix(problem)
        start = np.random.default_rng(seed).random(problem.size) < 0.5
        better = ljpa_search.improve_by_flips(cost, problem.unary, start)
        assert objective(problem, better) <= objective(problem, start) + 1e-12
        for d in range(problem.size):  # no single flip improves any more
            flipped = better.copy()
            flipped[d] = ~flipped[d]
            assert objective(problem, flipped) >= objective(problem, better) - 1e-9
    # An optimum is left as it is.
    problem = crowd_problem(14, 950)
    best = enumerated_optimum(problem)
    kept = ljpa_search.improve_by_flips(ljpa_module.cost_matrix(problem), problem.unary, best)
    assert kept.tolist() == best.tolist()


def test_roof_dual_search_gives_up_when_its_undo_trail_is_full_and_highs_takes_over(monkeypatch):
    problem = crowd_problem(30, 719, people=4)  # 33 nodes with the full trail
    cost = ljpa_module.cost_matrix(problem)
    monkeypatch.setattr(ljpa_flow, "TRAIL_SIZE", 50)
    assert ljpa_flow.search(cost, problem.unary, 10**6)[0] is None
    monkeypatch.setattr(ljpa_search, "TREE_NODES", 1)
    expected = solve_reduced(problem, solver="highs")
    assert objective(problem, solve_reduced(problem)) == pytest.approx(objective(problem, expected), abs=1e-9)


def test_roof_dual_undo_trail_restores_the_residual_and_its_bitsets():
    # A flow and two merges, undone: the matrix and its bitset rows must be the network again.
    problem = crowd_problem(20, 960, people=3)
    cost = ljpa_module.cost_matrix(problem)
    n = problem.size
    V, W = 2 * n + 2, (2 * n + 2 + 63) // 64
    R = np.empty((V, V))
    A = np.empty((V, W), dtype=np.uint64)
    flow_network._network(problem.unary, cost, R)
    flow_network._set_bits(R, V, A)
    R0, A0 = R.copy(), A.copy()
    trail_at, trail_old, trail = np.empty(1 << 16, dtype=np.int64), np.empty(1 << 16), np.zeros(2, dtype=np.int64)
    work = [np.empty((V + 1, W), dtype=np.uint64), np.empty(V + 1, dtype=np.intp)] + [
        np.empty(W, dtype=np.uint64) for _ in range(3)]
    flow = flow_network._max_flow(R, V, np.inf, A, *work, trail_at, trail_old, trail)
    assert flow > 0
    middle = int(trail[0])
    flow_network._merge(R, A, V, 3, 1, trail_at, trail_old, trail)
    flow_network._merge(R, A, V, 7, 0, trail_at, trail_old, trail)
    flow_network._max_flow(R, V, np.inf, A, *work, trail_at, trail_old, trail)
    # Pair 3 kept: row 6 (its true literal) and column 7 empty; pair 7 dropped: row 15, column 14.
    assert not R[6].any() and not R[:, 7].any() and not R[15].any() and not R[:, 14].any()
    flow_network._undo(R, A, V, middle, trail_at, trail_old, trail)
    expected_bits = np.empty_like(A)
    flow_network._set_bits(R, V, expected_bits)
    assert np.array_equal(A, expected_bits)
    flow_network._undo(R, A, V, 0, trail_at, trail_old, trail)
    assert trail[1] == 0 and trail[0] == 0
    assert np.array_equal(R, R0) and np.array_equal(A, A0)


def test_lowest_set_bit_by_intrinsic_and_by_de_bruijn_look_up():
    numba = pytest.importorskip("numba")
    de_bruijn = numba.njit(flow_network._lowbit_de_bruijn)  # the fallback when the intrinsic is missing
    rng = np.random.default_rng(5)
    words = [np.uint64(1) << np.uint64(b) for b in range(64)]
    words += [np.uint64(w) | np.uint64(1 << 63) for w in rng.integers(1, 2**62, 200)]
    for x in words:
        expected = (int(x) & -int(x)).bit_length() - 1
        assert de_bruijn(x) == expected
        assert flow_network._lowbit(x) == expected  # whichever the compiled search uses


def test_branching_takes_the_open_pair_most_pulled_and_pushed_beyond_its_own_cost():
    problem = crowd_problem(20, 961, people=3)
    cost = ljpa_module.cost_matrix(problem)
    n = problem.size
    neg, pos = np.minimum(cost, 0.0), np.maximum(cost, 0.0)
    kp, on, op = np.empty(n), np.empty(n), np.empty(n)
    ljpa_sums.init_sums(neg, pos, kp, on, op)
    state = np.full(n, -1, dtype=np.int8)
    rng = np.random.default_rng(2)
    for k in rng.permutation(n)[: n - 2]:
        state[k] = rng.integers(0, 2)
        ljpa_sums.fix_sums(cost, neg, pos, kp, on, op, k, state[k])
        open_ = state == -1
        # The sums over the pairs still open, whichever value the fixed ones took, and the costs
        # to the kept ones.
        np.testing.assert_allclose(-on[open_], -neg[np.ix_(open_, open_)].sum(axis=1), atol=1e-9)
        np.testing.assert_allclose(op[open_], pos[np.ix_(open_, open_)].sum(axis=1), atol=1e-9)
        np.testing.assert_allclose(kp, cost[:, state == 1].sum(axis=1), atol=1e-9)
        m = problem.unary + kp
        score = np.maximum(0, -on - np.maximum(0, m)) * np.maximum(0, op + np.minimum(0, m))
        assert ljpa_flow._choose(problem.unary, kp, on, op, state) == int(np.argmax(np.where(open_, score, -np.inf)))
    assert ljpa_flow._choose(problem.unary, kp, on, op, np.zeros(n, dtype=np.int8)) == -1  # nothing open


def test_roof_dual_search_rejects_more_variables_than_its_trail_can_name():
    with pytest.raises(ValueError, match=r"found 32768 variables.*at most 32767"):
        ljpa_flow.search(np.zeros((1, 1)), np.zeros(32768), 10)


def test_tree_nodes_equal_to_the_node_limit_keeps_the_tree_bound_search_alone(monkeypatch):
    monkeypatch.setattr(ljpa_search.flow, "search", None)  # must not be called
    for seed in range(10):
        problem = crowd_problem(14, 970 + seed)
        cost = ljpa_module.cost_matrix(problem)
        group = GROUPINGS["joint types of <= 5"](problem.size, np.random.default_rng(seed))
        chosen, _ = ljpa_search.search(cost, problem.unary, group, 10**6, tree_nodes=10**6)
        assert objective(problem, chosen) == pytest.approx(objective(problem, enumerated_optimum(problem)), abs=1e-9)
