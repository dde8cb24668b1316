"""L-JPA (local joint-to-person association): formulations, constraints, decoding, argmax-only."""

from __future__ import annotations

import numpy as np
import pytest

import baselines.ljpa as ljpa_module
from baselines.ljpa import (
    LjpaProblem,
    argmax_pose,
    associate_box,
    branch_and_bound,
    cost_from_probability,
    flow_network,
    merge_by_joint,
    objective,
    oracle,
    select_in_box,
    solve_full,
    solve_reduced,
)
from baselines.ljpa import flow as ljpa_flow
from baselines.ljpa import search as ljpa_search
from baselines.ljpa import solve as ljpa_solve
from baselines.ljpa import sums as ljpa_sums
from baselines.pairwise import SPATIAL_DIM, TEMPORAL_DIM, PairwiseModels, SpatialLogistic
from evaluator.joints import JOINT_INDEX, NUM_JOINTS

# A standing person in units of its height, y down, origin at the body centre (internal joint order).
TEMPLATE = np.array([
    [-0.08, 0.50], [-0.08, 0.27], [-0.08, 0.03], [0.08, 0.03], [0.08, 0.27], [0.08, 0.50],
    [-0.20, 0.05], [-0.18, -0.12], [-0.12, -0.30], [0.12, -0.30], [0.18, -0.12], [0.20, 0.05],
    [0.00, -0.33], [0.00, -0.40], [0.00, -0.50],
])


def template_models(k: float = 200.0, bias: float = 3.0) -> PairwiseModels:
    """Hand-set models: spatial log-odds ``bias - k ||d - mu_ab||^2`` with mu_ab the template offset
    between joint types a < b (same type: mu = 0); unary p = detector score; temporal p from the cue."""
    coef = np.zeros((NUM_JOINTS, NUM_JOINTS, SPATIAL_DIM))
    intercept = np.zeros((NUM_JOINTS, NUM_JOINTS))
    for a in range(NUM_JOINTS):
        for b in range(a, NUM_JOINTS):
            if a == b:
                coef[a, b, 1] = -k  # r^2
                intercept[a, b] = bias
                continue
            mu = TEMPLATE[b] - TEMPLATE[a]
            # -k ||d - mu||^2 = -k (dx^2 + dy^2) + 2k mu.d - k |mu|^2
            coef[a, b, 0], coef[a, b, 1] = 2 * k * mu[0], 2 * k * mu[1]
            coef[a, b, 5] = coef[a, b, 6] = -k
            intercept[a, b] = bias - k * float(mu @ mu)
    unary_coef = np.zeros((NUM_JOINTS, 2))
    unary_coef[:, 0] = 1.0  # logit(p) = logit(score)
    temporal = np.zeros(TEMPORAL_DIM)
    temporal[0] = 10.0
    return PairwiseModels(unary_coef, np.zeros(NUM_JOINTS), SpatialLogistic(coef, intercept), temporal, -5.0,
                          {"hand": True})


def _person(center, height, score=0.9, rng=None, noise=0.0):
    xy = np.asarray(center) + TEMPLATE * height
    if rng is not None and noise:
        xy = xy + rng.normal(0, noise * height, xy.shape)
    return xy, np.arange(NUM_JOINTS, dtype=np.int8), np.full(NUM_JOINTS, score)


def _random_problem(n: int, seed: int) -> LjpaProblem:
    rng = np.random.default_rng(seed)
    member = rng.random(n) < 0.5
    unary = cost_from_probability(np.where(member, rng.uniform(0.5, 0.95, n), rng.uniform(0.1, 0.6, n)))
    same = member[:, None] & member[None, :]
    p = np.where(same, rng.uniform(0.4, 0.95, (n, n)), rng.uniform(0.05, 0.6, (n, n)))
    return LjpaProblem.complete(unary, cost_from_probability(np.triu(p, 1) + np.triu(p, 1).T))


def test_cost_from_probability_is_log_odds_against():
    assert cost_from_probability(np.array([0.5, 0.2, 0.8])) == pytest.approx([0.0, np.log(4.0), -np.log(4.0)])


def test_reduced_and_full_formulations_reach_the_same_optimum():
    for seed in range(6):
        problem = _random_problem(8, seed)
        v_reduced = solve_reduced(problem)
        v_full, _ = solve_full(problem)
        assert objective(problem, v_reduced) == pytest.approx(objective(problem, v_full), abs=1e-9)


def test_reduced_formulation_is_optimal_by_enumeration():
    problem = _random_problem(10, 11)
    best = min(objective(problem, np.array([(m >> i) & 1 for i in range(10)], bool)) for m in range(1 << 10))
    assert objective(problem, solve_reduced(problem)) == pytest.approx(best, abs=1e-9)


def test_full_solution_satisfies_transitivity_and_primary_person_rows():
    problem = _random_problem(9, 3)
    v, s = solve_full(problem)
    n = problem.size
    for a in range(n):
        for b in range(n):
            if a == b:
                continue
            assert s[a, b] == (v[a] and v[b])  # s <= v and v_a + v_b - 1 <= s
            for c in range(n):
                if len({a, b, c}) == 3:
                    assert s[a, b] + s[b, c] - 1 <= s[a, c]


def test_no_person_with_two_heads():
    # One person plus a second head_top candidate 0.4 heights to the right, equally confident.
    xy, joint, score = _person((500.0, 500.0), 200.0)
    xy = np.vstack([xy, [[580.0, 400.0]]])
    joint = np.r_[joint, JOINT_INDEX["head_top"]].astype(np.int8)
    score = np.r_[score, 0.9]
    box = np.array([400.0, 390.0, 600.0, 610.0])
    result = associate_box(xy, joint, score, box, template_models())
    kept_heads = result.kept[joint[result.kept] == JOINT_INDEX["head_top"]]
    assert kept_heads.tolist() == [JOINT_INDEX["head_top"]]
    assert result.pose.keypoints[JOINT_INDEX["head_top"]] == pytest.approx([500.0, 400.0])
    assert result.pose.num_joints == NUM_JOINTS


def test_ljpa_recovers_planted_person_among_distractors():
    rng = np.random.default_rng(0)
    xy, joint, score = _person((500.0, 500.0), 200.0, rng=rng, noise=0.01)
    # Clutter: 30 candidates of random types at random places in the box, scores 0.3-0.6.
    clutter_xy = rng.uniform([400, 400], [600, 600], (30, 2))
    clutter_joint = rng.integers(0, NUM_JOINTS, 30).astype(np.int8)
    clutter_score = rng.uniform(0.3, 0.6, 30)
    # A second, partly visible person overlapping the box: its legs, scores 0.6.
    other_xy, other_joint, _ = _person((590.0, 520.0), 200.0)
    legs = np.arange(6)
    all_xy = np.vstack([xy, clutter_xy, other_xy[legs]])
    all_joint = np.r_[joint, clutter_joint, other_joint[legs]].astype(np.int8)
    all_score = np.r_[score, clutter_score, np.full(legs.size, 0.6)]
    box = np.array([400.0, 390.0, 600.0, 610.0])
    result = associate_box(all_xy, all_joint, all_score, box, template_models())
    assert result.kept.tolist() == list(range(NUM_JOINTS))
    assert np.allclose(result.pose.keypoints, xy)


def test_candidates_below_tau_are_suppressed_and_at_most_five_per_joint_kept():
    xy = np.full((8, 2), 10.0)
    joint = np.zeros(8, dtype=np.int8)
    score = np.array([0.1, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.19])
    selected = select_in_box(xy, joint, score, np.array([0.0, 0.0, 20.0, 20.0]))
    assert selected.tolist() == [1, 2, 3, 4, 5]


def test_candidates_outside_the_box_are_not_considered():
    xy = np.array([[5.0, 5.0], [25.0, 5.0]])
    selected = select_in_box(xy, np.zeros(2, np.int8), np.array([0.9, 0.9]), np.array([0.0, 0.0, 20.0, 20.0]))
    assert selected.tolist() == [0]


def test_argmax_takes_the_best_candidate_of_each_joint_type():
    xy = np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]])
    joint = np.array([0, 0, 5], dtype=np.int8)
    score = np.array([0.4, 0.7, 0.3])
    pose = argmax_pose(xy, joint, score, np.arange(3))
    assert pose.keypoints[0].tolist() == [2.0, 2.0]
    assert pose.keypoints[5].tolist() == [3.0, 3.0]
    assert pose.scores[0] == 0.7
    assert pose.num_joints == 2


def test_same_type_detections_merge_by_confidence_weighted_mean():
    pose = merge_by_joint(np.array([3, 3]), np.array([[0.0, 0.0], [10.0, 20.0]]), np.array([0.75, 0.25]))
    assert pose.keypoints[3].tolist() == [2.5, 5.0]
    assert pose.scores[3] == 0.75
    assert np.isnan(pose.keypoints[4]).all()


def test_ljpa_decodes_the_most_confident_kept_detection_of_each_type():
    from baselines.ljpa import best_by_joint

    pose = best_by_joint(np.array([3, 3, 4]), np.array([[0.0, 0.0], [10.0, 20.0], [5.0, 5.0]]), np.array([0.25, 0.75, 0.5]))
    assert pose.keypoints[3].tolist() == [10.0, 20.0]
    assert pose.scores[3] == 0.75
    assert pose.num_joints == 2


def _enumerated_optimum(problem: LjpaProblem) -> np.ndarray:
    n = problem.size
    masks = ((np.arange(1 << n)[:, None] >> np.arange(n)) & 1).astype(np.float64)
    values = masks @ problem.unary + ((masks[:, problem.pair_i] * masks[:, problem.pair_j]) @ problem.pair_cost)
    return masks[int(np.argmin(values))] > 0.5


def test_branch_and_bound_finds_the_enumerated_optimum():
    for seed in range(5):
        problem = _random_problem(14, 100 + seed)
        assert branch_and_bound(problem).tolist() == _enumerated_optimum(problem).tolist()


def test_branch_and_bound_and_highs_select_the_same_candidates():
    for seed in range(4):
        problem = _random_problem(24, 200 + seed)
        expected = solve_reduced(problem, solver="highs").tolist()
        assert solve_reduced(problem, solver="bnb-numpy").tolist() == expected
        assert solve_reduced(problem, solver="bnb").tolist() == expected


def test_branch_and_bound_gives_up_beyond_its_node_limit_and_highs_takes_over(monkeypatch):
    problem = _random_problem(24, 201)
    assert branch_and_bound(problem, max_nodes=1) is None
    expected = solve_reduced(problem, solver="highs")
    monkeypatch.setattr(oracle, "BNB_MAX_NODES", 1)
    assert solve_reduced(problem, solver="bnb-numpy").tolist() == expected.tolist()


# --------------------------------------------------------------------------- compiled search


def _grouped(problem: LjpaProblem, group) -> LjpaProblem:
    return LjpaProblem(problem.unary, problem.pair_i, problem.pair_j, problem.pair_cost, np.asarray(group))


GROUPINGS = {
    "singletons": lambda n, rng: np.arange(n),
    "joint types of <= 5": lambda n, rng: rng.integers(0, (n + 2) // 3, n),
    "one oversized group": lambda n, rng: np.where(np.arange(n) < 8, 0, 1 + np.arange(n) % 3),
    "all in one group": lambda n, rng: np.zeros(n, dtype=int),
}


def _crowd_problem(n: int, seed: int, people: int = 3) -> LjpaProblem:
    """Candidates of several people plus clutter: attractive within a person, repulsive across,
    so the first solution the search dives into is often not the optimum and a bound that
    over-estimates prunes it (this catches a wrong bound; 2-people problems rarely do)."""
    rng = np.random.default_rng(seed)
    person = rng.integers(0, people + 1, n)  # label ``people``: clutter
    real = person < people
    unary = cost_from_probability(np.where(real, rng.uniform(0.4, 0.95, n), rng.uniform(0.1, 0.5, n)))
    same = (person[:, None] == person[None, :]) & real[:, None]
    p = np.where(same, rng.uniform(0.5, 0.97, (n, n)), rng.uniform(0.03, 0.55, (n, n)))
    return LjpaProblem.complete(unary, cost_from_probability(np.triu(p, 1) + np.triu(p, 1).T))


@pytest.mark.parametrize("grouping", sorted(GROUPINGS))
def test_compiled_search_finds_the_enumerated_optimum_whatever_the_groups(grouping):
    # Groups only shape the bounds; the optimum must be the same for every grouping (oversized
    # groups take the per-candidate bound, the tree skips them).
    for seed in range(80):
        problem = _random_problem(13, 300 + seed) if seed % 4 == 0 else _crowd_problem(14, seed)
        group = GROUPINGS[grouping](problem.size, np.random.default_rng(seed))
        chosen, nodes = ljpa_search.search(ljpa_module.cost_matrix(problem), problem.unary, group, 10**6)
        best = _enumerated_optimum(problem)
        assert objective(problem, chosen) == pytest.approx(objective(problem, best), abs=1e-9), (grouping, seed)
        assert nodes >= 1


def test_compiled_search_handles_empty_and_decided_problems():
    empty = LjpaProblem.complete(np.zeros(0), np.zeros((0, 0)))
    assert solve_reduced(empty).tolist() == []
    # Two strongly attractive candidates and one hopeless one: persistency alone decides.
    cost = np.array([[0.0, -9.0, 5.0], [-9.0, 0.0, 5.0], [5.0, 5.0, 0.0]])
    problem = LjpaProblem.complete(np.array([-1.0, -1.0, 4.0]), cost, np.array([0, 1, 1]))
    chosen, nodes = ljpa_search.search(cost, problem.unary, problem.group, 10)
    assert chosen.tolist() == [True, True, False] and nodes == 1


def test_compiled_search_on_a_crowded_box_agrees_with_highs_and_the_numpy_search():
    # Four people overlapping in one box, each with duplicated joints: the frustrated instances
    # (every pair of people repels) on which the group and tree bounds matter.
    models = template_models()
    rng = np.random.default_rng(7)
    parts = [_person((100.0 + 12 * k, 200.0 + 6 * k), 120.0, 0.6 + 0.08 * k, rng, 0.02) for k in range(4)]
    xy = np.concatenate([p[0] for p in parts])
    joint = np.concatenate([p[1] for p in parts])
    score = np.concatenate([p[2] for p in parts])
    box = np.array([20.0, 100.0, 220.0, 300.0])
    sel = select_in_box(xy, joint, score, box)
    problem = ljpa_module.box_problem(xy[sel], joint[sel].astype(np.intp), models.box_unary_probability(
        joint[sel].astype(np.intp), score[sel]), box, models)
    assert problem.size >= 40 and problem.group is not None
    expected = solve_reduced(problem, solver="highs")
    for solver in ("bnb", "bnb-numpy"):
        assert objective(problem, solve_reduced(problem, solver=solver)) == pytest.approx(
            objective(problem, expected), abs=1e-6)


def test_compiled_search_gives_up_beyond_its_node_limit_and_highs_takes_over(monkeypatch):
    problem = _random_problem(24, 201)
    cost = ljpa_module.cost_matrix(problem)
    assert ljpa_search.search(cost, problem.unary, np.arange(24), 1)[0] is None
    expected = solve_reduced(problem, solver="highs")
    monkeypatch.setattr(ljpa_solve, "COMPILED_MAX_NODES", 1)
    assert solve_reduced(problem).tolist() == expected.tolist()


def test_unknown_ljpa_solver_is_rejected():
    with pytest.raises(ValueError, match="solver: found 'cplex'"):
        solve_reduced(_random_problem(4, 0), solver="cplex")


# --------------------------------------------------------------------------- roof-dual search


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
        problem = _random_problem(18, 400 + seed) if seed % 3 == 0 else _crowd_problem(20, 400 + seed)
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
def test_roof_dual_search_finds_the_enumerated_optimum(start):
    branched = 0
    for seed in range(60):
        problem = _random_problem(13, 500 + seed) if seed % 4 == 0 else _crowd_problem(14, 500 + seed)
        cost = ljpa_module.cost_matrix(problem)
        best = _enumerated_optimum(problem)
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
        problem = _crowd_problem(40, 600 + seed, people=4)
        cost = ljpa_module.cost_matrix(problem)
        chosen, _ = ljpa_flow.search(cost, problem.unary, 10**6)
        assert objective(problem, chosen) == pytest.approx(objective(problem, solve_reduced(problem, solver="highs")),
                                                           abs=1e-6)


def test_roof_dual_search_gives_up_beyond_its_node_limit():
    problem = _crowd_problem(30, 719, people=4)  # 33 nodes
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
        problem = _crowd_problem(14, 800 + seed)
        group = GROUPINGS["joint types of <= 5"](problem.size, np.random.default_rng(seed))
        chosen, _nodes = ljpa_search.search(ljpa_module.cost_matrix(problem), problem.unary, group, 10**6)
        best = _enumerated_optimum(problem)
        assert objective(problem, chosen) == pytest.approx(objective(problem, best), abs=1e-9), seed
    assert calls, "the second stage never ran"


def test_single_flips_only_improve_and_end_in_a_local_optimum():
    for seed in range(20):
        problem = _crowd_problem(16, 900 + seed)
        cost = ljpa_module.cost_matrix(problem)
        start = np.random.default_rng(seed).random(problem.size) < 0.5
        better = ljpa_search.improve_by_flips(cost, problem.unary, start)
        assert objective(problem, better) <= objective(problem, start) + 1e-12
        for d in range(problem.size):  # no single flip improves any more
            flipped = better.copy()
            flipped[d] = ~flipped[d]
            assert objective(problem, flipped) >= objective(problem, better) - 1e-9
    # An optimum is left as it is.
    problem = _crowd_problem(14, 950)
    best = _enumerated_optimum(problem)
    kept = ljpa_search.improve_by_flips(ljpa_module.cost_matrix(problem), problem.unary, best)
    assert kept.tolist() == best.tolist()


def test_roof_dual_search_gives_up_when_its_undo_trail_is_full_and_highs_takes_over(monkeypatch):
    problem = _crowd_problem(30, 719, people=4)  # 33 nodes with the full trail
    cost = ljpa_module.cost_matrix(problem)
    monkeypatch.setattr(ljpa_flow, "TRAIL_SIZE", 50)
    assert ljpa_flow.search(cost, problem.unary, 10**6)[0] is None
    monkeypatch.setattr(ljpa_search, "TREE_NODES", 1)
    expected = solve_reduced(problem, solver="highs")
    assert objective(problem, solve_reduced(problem)) == pytest.approx(objective(problem, expected), abs=1e-9)


def test_roof_dual_undo_trail_restores_the_residual_and_its_bitsets():
    # A flow and two merges, undone: the matrix and its bitset rows must be the network again.
    problem = _crowd_problem(20, 960, people=3)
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
    problem = _crowd_problem(20, 961, people=3)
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
        problem = _crowd_problem(14, 970 + seed)
        cost = ljpa_module.cost_matrix(problem)
        group = GROUPINGS["joint types of <= 5"](problem.size, np.random.default_rng(seed))
        chosen, _ = ljpa_search.search(cost, problem.unary, group, 10**6, tree_nodes=10**6)
        assert objective(problem, chosen) == pytest.approx(objective(problem, _enumerated_optimum(problem)), abs=1e-9)
