"""L-JPA (local joint-to-person association): formulations, constraints, decoding, argmax-only."""

from __future__ import annotations

import numpy as np
import pytest
from ljpa_builders import GROUPINGS, crowd_problem, enumerated_optimum, random_problem

import baselines.ljpa as ljpa_module
from baselines.ljpa import (
    LjpaProblem,
    argmax_pose,
    associate_box,
    branch_and_bound,
    cost_from_probability,
    merge_by_joint,
    objective,
    oracle,
    select_in_box,
    solve_full,
    solve_reduced,
)
from baselines.ljpa import search as ljpa_search
from baselines.ljpa import solve as ljpa_solve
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


def test_cost_from_probability_is_log_odds_against():
    assert cost_from_probability(np.array([0.5, 0.2, 0.8])) == pytest.approx([0.0, np.log(4.0), -np.log(4.0)])


def test_reduced_and_full_formulations_reach_the_same_optimum():
    for seed in range(6):
        problem = random_problem(8, seed)
        v_reduced = solve_reduced(problem)
        v_full, _ = solve_full(problem)
        assert objective(problem, v_reduced) == pytest.approx(objective(problem, v_full), abs=1e-9)


def test_reduced_formulation_is_optimal_by_enumeration():
    problem = random_problem(10, 11)
    best = min(objective(problem, np.array([(m >> i) & 1 for i in range(10)], bool)) for m in range(1 << 10))
    assert objective(problem, solve_reduced(problem)) == pytest.approx(best, abs=1e-9)


def test_full_solution_satisfies_transitivity_and_primary_person_rows():
    problem = random_problem(9, 3)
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


def test_branch_and_bound_finds_theenumerated_optimum():
    for seed in range(5):
        problem = random_problem(14, 100 + seed)
        assert branch_and_bound(problem).tolist() == enumerated_optimum(problem).tolist()


def test_branch_and_bound_and_highs_select_the_same_candidates():
    for seed in range(4):
        problem = random_problem(24, 200 + seed)
        expected = solve_reduced(problem, solver="highs").tolist()
        assert solve_reduced(problem, solver="bnb-numpy").tolist() == expected
        assert solve_reduced(problem, solver="bnb").tolist() == expected


def test_branch_and_bound_gives_up_beyond_its_node_limit_and_highs_takes_over(monkeypatch):
    problem = random_problem(24, 201)
    assert branch_and_bound(problem, max_nodes=1) is None
    expected = solve_reduced(problem, solver="highs")
    monkeypatch.setattr(oracle, "BNB_MAX_NODES", 1)
    assert solve_reduced(problem, solver="bnb-numpy").tolist() == expected.tolist()


# --------------------------------------------------------------------------- compiled search


def _grouped(problem: LjpaProblem, group) -> LjpaProblem:
    return LjpaProblem(problem.unary, problem.pair_i, problem.pair_j, problem.pair_cost, np.asarray(group))




@pytest.mark.parametrize("grouping", sorted(GROUPINGS))
def test_compiled_search_finds_theenumerated_optimum_whatever_the_groups(grouping):
    # Groups only shape the bounds; the optimum must be the same for every grouping (oversized
    # groups take the per-candidate bound, the tree skips them).
    for seed in range(80):
        problem = random_problem(13, 300 + seed) if seed % 4 == 0 else crowd_problem(14, seed)
        group = GROUPINGS[grouping](problem.size, np.random.default_rng(seed))
        chosen, nodes = ljpa_search.search(ljpa_module.cost_matrix(problem), problem.unary, group, 10**6)
        best = enumerated_optimum(problem)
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
    problem = random_problem(24, 201)
    cost = ljpa_module.cost_matrix(problem)
    assert ljpa_search.search(cost, problem.unary, np.arange(24), 1)[0] is None
    expected = solve_reduced(problem, solver="highs")
    monkeypatch.setattr(ljpa_solve, "COMPILED_MAX_NODES", 1)
    assert solve_reduced(problem).tolist() == expected.tolist()


def test_unknown_ljpa_solver_is_rejected():
    with pytest.raises(ValueError, match="solver: found 'cplex'"):
        solve_reduced(random_problem(4, 0), solver="cplex")
