"""L-JPA: local joint-to-person association inside one person box (thesis ch. 4), and argmax-only.

Candidates d of all joint types inside the box (score >= tau = 0.2, at most N = 5 per joint type)
get node variables v_d and pair variables s_dd'. With unary costs ``c_d = log((1 - p_d) / p_d)`` and
pairwise costs ``c_dd' = log((1 - p_dd') / p_dd')`` (p_dd': same-person probability) the **full**
formulation is

    min  sum_d c_d v_d + sum_{d<d'} c_dd' s_dd'
    s.t. s_dd' <= v_d,  s_dd' <= v_d'                          (pairs only between kept detections)
         s_dd' + s_d'd'' - 1 <= s_dd''  (all three rotations)   (transitivity)
         v_d + v_d' - 1 <= s_dd'                               (all kept detections: primary person)
         v, s binary.

The primary-person rows force ``s_dd' = v_d * v_d'``, which makes transitivity redundant: the
problem is the quadratic pseudo-boolean program ``min c.v + sum c_dd' v_d v_d'``. The **reduced**
formulation linearises it with y_dd' = v_d v_d' and keeps only the rows that can bind:
``y >= v_d + v_d' - 1`` where c_dd' > 0 and ``y <= v_d, y <= v_d'`` where c_dd' < 0 (pairs with
c_dd' = 0 are dropped). The reduced program is solved exactly by a compiled branch and bound
(:mod:`baselines.ljpa_search`, the default), by its numpy version below (the dependency-free
fallback and test oracle) or by HiGHS (``scipy.optimize.milp``); the full formulation only for
small instances (its transitivity rows grow as n^3) to check that the optima agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import Bounds, LinearConstraint, milp

from evaluator.joints import NUM_JOINTS

from . import ljpa_search

TAU = 0.2  # candidates below this detector score are suppressed
MAX_PER_JOINT = 5  # at most N candidates per joint type and box
PROB_CLIP = 1e-6


def cost_from_probability(p: np.ndarray) -> np.ndarray:
    """``log((1 - p) / p)``, with p clipped to [1e-6, 1 - 1e-6] so costs stay finite."""
    p = np.clip(np.asarray(p, dtype=np.float64), PROB_CLIP, 1.0 - PROB_CLIP)
    return np.log1p(-p) - np.log(p)


@dataclass(frozen=True, eq=False)
class LjpaProblem:
    """Unary costs of n candidates and costs of the pairs ``(pair_i, pair_j)``, pair_i < pair_j.

    ``group`` (optional, (n,) integers): candidates the compiled search bounds together -- in a
    person box, the joint types. It changes the search, never the optimum.
    """

    unary: np.ndarray  # (n,)
    pair_i: np.ndarray  # (P,) intp
    pair_j: np.ndarray  # (P,) intp
    pair_cost: np.ndarray  # (P,)
    group: np.ndarray | None = None  # (n,) int

    @property
    def size(self) -> int:
        return int(self.unary.shape[0])

    @staticmethod
    def complete(unary: np.ndarray, pair_costs: np.ndarray, group: np.ndarray | None = None) -> LjpaProblem:
        """From a symmetric (n, n) matrix of pair costs (diagonal ignored)."""
        n = unary.shape[0]
        i, j = np.triu_indices(n, k=1)
        return LjpaProblem(np.asarray(unary, dtype=np.float64), i, j, np.asarray(pair_costs)[i, j], group)


def objective(problem: LjpaProblem, keep: np.ndarray) -> float:
    """``sum_d c_d v_d + sum_{d<d'} c_dd' v_d v_d'`` for a boolean selection."""
    v = np.asarray(keep, dtype=np.float64)
    return float(problem.unary @ v + problem.pair_cost @ (v[problem.pair_i] * v[problem.pair_j]))


def _rows(num_rows: int, num_cols: int, entries: list[tuple[np.ndarray, np.ndarray, float]]) -> sp.csr_matrix:
    """Sparse matrix from (row ids, column ids, value) blocks."""
    rows = np.concatenate([r for r, _, _ in entries])
    cols = np.concatenate([c for _, c, _ in entries])
    vals = np.concatenate([np.full(r.size, v) for r, _, v in entries])
    return sp.csr_matrix((vals, (rows, cols)), shape=(num_rows, num_cols))


def fix_persistent(problem: LjpaProblem) -> np.ndarray:
    """(n,) int8: 1 / 0 for candidates whose value is the same in every optimum, -1 when open.

    With the others' values unknown, a candidate's marginal cost lies in
    ``[c_d + sum_d' min(0, c_dd'), c_d + sum_d' max(0, c_dd')]`` (sums over open or kept d').
    If the lower end is > 0, dropping d always lowers the cost: v_d = 0. If the upper end is < 0,
    keeping d always lowers it: v_d = 1. Fixing one candidate tightens the others' ranges, so the
    rules are applied until nothing changes. Exact: no optimum is cut off.
    """
    n = problem.size
    state = np.full(n, -1, dtype=np.int8)
    cost = _cost_matrix(problem)
    while True:
        open_ = state == -1
        if not open_.any():
            return state
        active = state != 0  # open or kept: the candidates whose pairs can still count
        kept_part = cost[:, state == 1].sum(axis=1)
        open_cost = cost[:, open_]
        low = problem.unary + kept_part + np.minimum(open_cost, 0.0).sum(axis=1)
        high = problem.unary + kept_part + np.maximum(open_cost, 0.0).sum(axis=1)
        # A candidate's own (zero) diagonal entry adds nothing to either sum.
        drop = open_ & active & (low > 0)
        keep = open_ & (high < 0) & ~drop
        if not drop.any() and not keep.any():
            return state
        state[drop] = 0
        state[keep] = 1


SOLVERS = ("bnb", "bnb-numpy", "highs")
BNB_MAX_NODES = 20000  # numpy search: beyond this many nodes the instance goes to HiGHS instead
# Compiled search: about 10 s of search on the crowded boxes measured in docs/baselines.md
# (the worst needs 1.4e4 nodes); beyond it HiGHS, which proves such boxes with cuts at its root.
COMPILED_MAX_NODES = 1_000_000


def solve_reduced(problem: LjpaProblem, *, solver: str = "bnb") -> np.ndarray:
    """Exact optimum of ``min c.v + sum c_dd' v_d v_d'``; returns the (n,) boolean selection v.

    ``"bnb"``: the compiled branch and bound of :mod:`baselines.ljpa_search` with the problem's
    groups (HiGHS beyond ``COMPILED_MAX_NODES`` nodes; the numpy search when numba is missing).
    ``"bnb-numpy"``: candidates fixed by :func:`fix_persistent` are removed (the kept ones' pair
    costs fold into the unary costs of the rest) and the rest is solved by
    :func:`branch_and_bound`, falling back to HiGHS beyond ``BNB_MAX_NODES`` nodes. ``"highs"``:
    the same reduction, then HiGHS on the reduced linearisation. All are exact; they can differ only
    between optima whose costs differ by less than HiGHS's absolute gap (1e-6), or between exactly
    equal optima.
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver: found {solver!r}; expected one of {SOLVERS}")
    n = problem.size
    if n == 0:
        return np.zeros(0, dtype=bool)
    if solver == "bnb" and ljpa_search.available():
        group = problem.group if problem.group is not None else np.arange(n)
        chosen, _nodes = ljpa_search.search(_cost_matrix(problem), problem.unary, group, COMPILED_MAX_NODES)
        if chosen is not None:
            return chosen
        solver = "highs"
    state = fix_persistent(problem)
    if (state >= 0).all():
        return state == 1
    sub = problem
    if (state >= 0).any():
        rest = np.flatnonzero(state == -1)
        kept = state == 1
        cost = _cost_matrix(problem)
        sub = LjpaProblem.complete(problem.unary[rest] + cost[np.ix_(rest, np.flatnonzero(kept))].sum(axis=1),
                                   cost[np.ix_(rest, rest)])
    chosen = branch_and_bound(sub) if solver != "highs" else None
    if chosen is None:
        chosen = _solve_milp(sub)
    if sub is problem:
        return chosen
    out = kept.copy()
    out[rest] = chosen
    return out


def _cost_matrix(problem: LjpaProblem) -> np.ndarray:
    """Symmetric (n, n) pair costs with a zero diagonal."""
    n = problem.size
    cost = np.zeros((n, n))
    cost[problem.pair_i, problem.pair_j] = problem.pair_cost
    return cost + cost.T


def branch_and_bound(problem: LjpaProblem, *, max_nodes: int | None = None) -> np.ndarray | None:
    """Exact depth-first branch and bound; None when it needs more than ``max_nodes`` nodes
    (default ``BNB_MAX_NODES``).

    A node is a partial assignment (kept set K, dropped set, open set O). With
    ``m_d = c_d + sum_{d' in K} c_dd'`` and ``N_d = sum_{d' in O} min(0, c_dd')``, every completion
    costs at least

        cost(K) + sum_{d in O} min(0, m_d + N_d / 2)

    (each open pair's negative cost split half to each end; positive pair costs dropped), and
    the node is pruned when this bound is not below the best complete cost found. Each node first
    applies the persistency rules of :func:`fix_persistent` under its assignment. Branching: the
    open candidate maximising ``min(-s_d, sum_{d' in O, s_d' < 0} max(0, c_dd'))`` with
    ``s = m + N / 2`` -- one that is attractive on its own but repels other attractive ones, so
    both branches move the bound -- kept-branch first. Ties between equal costs keep the first
    complete assignment found.
    """
    max_nodes = BNB_MAX_NODES if max_nodes is None else max_nodes
    n = problem.size
    cost = _cost_matrix(problem)
    unary = problem.unary
    neg, pos = np.minimum(cost, 0.0), np.maximum(cost, 0.0)
    root = np.full(n, -1, dtype=np.int8)
    _propagate(unary, cost, neg, pos, root)
    best_state, best = None, np.inf
    stack = [root]
    visited = 0
    while stack:
        state = stack.pop()
        visited += 1
        if visited > max_nodes:
            return None
        open_ = state == -1
        kept = (state == 1).astype(np.float64)
        kept_part = cost @ kept
        kept_cost = float(unary @ kept + 0.5 * (kept_part @ kept))
        if not open_.any():
            if kept_cost < best:
                best, best_state = kept_cost, state
            continue
        open_ids = np.flatnonzero(open_)
        score = (unary + kept_part + 0.5 * (neg @ open_.astype(np.float64)))[open_ids]
        if kept_cost + float(np.minimum(score, 0.0).sum()) >= best:
            continue
        conflict = pos[np.ix_(open_ids, open_ids)] @ (score < 0)
        d = open_ids[np.argmax(np.minimum(-score, conflict))]
        for value in (0, 1):  # the last pushed (keep) is explored first
            child = state.copy()
            child[d] = value
            _propagate(unary, cost, neg, pos, child)
            stack.append(child)
    return best_state == 1


def _propagate(unary: np.ndarray, cost: np.ndarray, neg: np.ndarray, pos: np.ndarray, state: np.ndarray) -> None:
    """The persistency rules of :func:`fix_persistent` under a partial assignment, in place."""
    while True:
        open_ = state == -1
        if not open_.any():
            return
        open_f = open_.astype(np.float64)
        base = unary + cost @ (state == 1).astype(np.float64)
        drop = open_ & (base + neg @ open_f > 0)
        keep = open_ & (base + pos @ open_f < 0) & ~drop
        if not (drop.any() or keep.any()):
            return
        state[drop] = 0
        state[keep] = 1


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


def _solve_milp(problem: LjpaProblem) -> np.ndarray:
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
    cost = _cost_matrix(problem)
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


# --------------------------------------------------------------------------- decoding


@dataclass(frozen=True, eq=False)
class PersonPose:
    """One decoded person: per joint a position (NaN when absent) and a confidence."""

    keypoints: np.ndarray  # (15, 2) float64, NaN where absent
    scores: np.ndarray  # (15,) float64, NaN where absent

    @property
    def num_joints(self) -> int:
        return int(np.isfinite(self.scores).sum())

    @property
    def score(self) -> float:
        """Person confidence: the mean confidence of its joints (0 when it has none)."""
        finite = self.scores[np.isfinite(self.scores)]
        return float(finite.mean()) if finite.size else 0.0


def merge_by_joint(joint: np.ndarray, xy: np.ndarray, score: np.ndarray) -> PersonPose:
    """Same-type detections of one person merged by confidence-weighted mean.

    ``x_j = sum_d p_d x_d / sum_d p_d`` over kept detections d of type j; the joint's confidence is
    the largest p_d among them.
    """
    weights = np.bincount(joint, weights=score, minlength=NUM_JOINTS)
    sx = np.bincount(joint, weights=score * xy[:, 0], minlength=NUM_JOINTS)
    sy = np.bincount(joint, weights=score * xy[:, 1], minlength=NUM_JOINTS)
    best = np.full(NUM_JOINTS, -np.inf)
    np.maximum.at(best, joint, score)
    present = weights > 0
    keypoints = np.full((NUM_JOINTS, 2), np.nan)
    keypoints[present, 0] = sx[present] / weights[present]
    keypoints[present, 1] = sy[present] / weights[present]
    scores = np.where(present, best, np.nan)
    return PersonPose(keypoints, scores)


def best_by_joint(joint: np.ndarray, xy: np.ndarray, score: np.ndarray) -> PersonPose:
    """Per joint type, the most confident detection (ties: the first)."""
    keypoints = np.full((NUM_JOINTS, 2), np.nan)
    scores = np.full(NUM_JOINTS, np.nan)
    if joint.size == 0:
        return PersonPose(keypoints, scores)
    order = np.lexsort((np.arange(joint.size), -score, joint))
    first = np.r_[True, joint[order][1:] != joint[order][:-1]]
    best = order[first]
    keypoints[joint[best]] = xy[best]
    scores[joint[best]] = score[best]
    return PersonPose(keypoints, scores)


def select_in_box(
    cand_xy: np.ndarray,
    cand_joint: np.ndarray,
    cand_score: np.ndarray,
    box_xyxy: np.ndarray,
    *,
    tau: float = TAU,
    max_per_joint: int = MAX_PER_JOINT,
) -> np.ndarray:
    """Indices of the candidates inside the box, score >= tau, best ``max_per_joint`` per type.

    Ties in score keep the lower index (stable sort), so the selection is deterministic.
    """
    x1, y1, x2, y2 = box_xyxy
    inside = (
        (cand_xy[:, 0] >= x1) & (cand_xy[:, 0] <= x2) & (cand_xy[:, 1] >= y1) & (cand_xy[:, 1] <= y2)
    )
    idx = np.flatnonzero(inside & (cand_score >= tau))
    if idx.size == 0:
        return idx
    # Sort by joint, then score descending; keep the first max_per_joint of each joint.
    order = np.lexsort((-cand_score[idx], cand_joint[idx]))
    idx = idx[order]
    joints = cand_joint[idx]
    first = np.searchsorted(joints, joints, side="left")
    rank = np.arange(idx.size) - first
    return np.sort(idx[rank < max_per_joint])


def argmax_pose(cand_xy: np.ndarray, cand_joint: np.ndarray, cand_score: np.ndarray, selected: np.ndarray) -> PersonPose:
    """Argmax-only baseline: the highest-scoring selected candidate of each joint type."""
    keypoints = np.full((NUM_JOINTS, 2), np.nan)
    scores = np.full(NUM_JOINTS, np.nan)
    if selected.size == 0:
        return PersonPose(keypoints, scores)
    order = selected[np.lexsort((-cand_score[selected], cand_joint[selected]))]
    joints = cand_joint[order]
    first = np.r_[True, joints[1:] != joints[:-1]]
    best = order[first]
    keypoints[cand_joint[best]] = cand_xy[best]
    scores[cand_joint[best]] = cand_score[best]
    return PersonPose(keypoints, scores)


# --------------------------------------------------------------------------- one person box


@dataclass(frozen=True, eq=False)
class BoxAssociation:
    """L-JPA result for one box: the decoded person, the candidates considered and those kept."""

    pose: PersonPose
    candidates: np.ndarray  # indices into the frame's candidate arrays
    kept: np.ndarray  # subset of ``candidates``


def box_problem(xy: np.ndarray, joint: np.ndarray, unary_p: np.ndarray, box_xyxy: np.ndarray, models) -> LjpaProblem:
    """Costs of one box's candidates: unary from the calibrated probability, pairs from the
    spatial model with the box height as the scale and the in-box prior; groups: the joint types."""
    n = xy.shape[0]
    i, j = np.triu_indices(n, k=1)
    height = max(float(box_xyxy[3] - box_xyxy[1]), 1.0)
    p = models.box_spatial_probability(joint[i], xy[i], joint[j], xy[j], np.full(i.size, height))
    return LjpaProblem(cost_from_probability(unary_p), i, j, cost_from_probability(p), np.asarray(joint))


def associate_box(
    xy: np.ndarray,
    joint: np.ndarray,
    score: np.ndarray,
    box_xyxy: np.ndarray,
    models,
    *,
    tau: float = TAU,
    max_per_joint: int = MAX_PER_JOINT,
    solver: str = "bnb",
) -> BoxAssociation:
    """L-JPA in one box: select candidates, solve the reduced problem exactly (``solver`` as in
    :func:`solve_reduced`), decode the person.

    Joint positions: the most confident kept detection of each type; confidences: the calibrated
    (in-box) unary probabilities.
    """
    selected = select_in_box(xy, joint, score, box_xyxy, tau=tau, max_per_joint=max_per_joint)
    if selected.size == 0:
        empty = PersonPose(np.full((NUM_JOINTS, 2), np.nan), np.full(NUM_JOINTS, np.nan))
        return BoxAssociation(empty, selected, selected)
    sel_joint = joint[selected].astype(np.intp)
    unary_p = models.box_unary_probability(sel_joint, score[selected])
    problem = box_problem(xy[selected], sel_joint, unary_p, box_xyxy, models)
    keep = solve_reduced(problem, solver=solver)
    kept = selected[keep]
    # The person's joint is its most confident kept detection of that type. (The weighted mean of
    # all kept same-type detections, as stgraph merges, was measured worse on tiny val: mAP 43.7
    # against 49.5, because the detector's duplicates are spread around the joint.)
    pose = best_by_joint(sel_joint[keep], xy[kept], unary_p[keep])
    return BoxAssociation(pose, selected, kept)
