"""Compiled exact branch and bound for the L-JPA program ``min c.v + sum_{d<d'} c_dd' v_d v_d'``.

The search of :func:`baselines.ljpa.oracle.branch_and_bound` (depth first, keep-branch first, the
persistency rules at every node, the same branching rule), compiled with numba, with incremental
sums and two stronger bounds that use the candidates' **groups** (in L-JPA: the joint types, at
most 5 candidates each):

* **group bound**: with ``s_d = c_d + sum_{d' kept} c_dd' + 1/2 sum_{d' open, other group}
  min(0, c_dd')`` every completion costs at least
  ``cost(K) + sum_groups min_{S subset of the group's open candidates} val_g(S)``, where
  ``val_g(S) = sum_{d in S} s_d + sum_{d<d' in S} c_dd'`` (pairs inside a group exact, by
  enumerating its subsets; across groups negative costs split half to each end, positive ones
  dropped). It keeps "one head, not two far-apart heads" inside the bound; with singleton groups
  it is the numpy search's half-split bound.
* **tree bound**, evaluated only where the group bound does not prune: the same, except that the
  pairs between groups adjacent in a maximum spanning tree over the groups (edge weight: the total
  |c_dd'| between two groups, computed once at the root) are kept exact too, and minimised by
  dynamic programming over the tree (messages over the groups' subsets). It is never below the
  group bound: an exact pair term is never below its split. On the crowded boxes of the synthetic
  benchmark it cuts the search nodes 2-4x; e.g. the repulsion between one person's neck and
  another's head stays in the bound when neck and head are tree neighbours.

Each search node carries ``kept_part = C @ kept`` and the open candidates' negative / positive
pair sums (:mod:`baselines.ljpa.sums`), updated in O(n) per fixed candidate. Exact: it returns an optimum (ties between equal
costs keep the first found) or reports that the node limit was reached.

:func:`search` hands problems this search has not finished within ``TREE_NODES`` nodes to the
roof-dual search of :mod:`baselines.ljpa.flow` (the LP bound re-solved at every node by max flow),
which proves them in far fewer nodes.
"""

from __future__ import annotations

import numpy as np

from ..jit import jit
from . import flow
from .sums import fix_sums, init_sums

# Nodes of the tree-bound search before the roof-dual search takes over (see ``search``).
TREE_NODES = 100

# Groups are bounded by enumerating their open candidates' subsets up to this size; larger open
# groups are bounded candidate by candidate and never take part in the tree.
MAX_GROUP = 6


def _fix(unary, cost, neg, pos, state, kp, on, op, kc, f, d, value):  # pragma: no cover - compiled
    state[d] = value
    if value == 1:
        kc[f] += unary[d] + kp[d]
    fix_sums(cost, neg, pos, kp, on, op, d, value)


def _propagate(unary, cost, neg, pos, state, kp, on, op, kc, f):  # pragma: no cover - compiled
    """Drop d when even all attractive open partners cannot pay for it; keep d when even all
    repulsive open partners cannot make it a loss; until nothing changes."""
    n = unary.shape[0]
    changed = True
    while changed:
        changed = False
        for d in range(n):
            if state[d] != -1:
                continue
            base = unary[d] + kp[d]
            if base + on[d] > 0:
                _fix(unary, cost, neg, pos, state, kp, on, op, kc, f, d, 0)
                changed = True
            elif base + op[d] < 0:
                _fix(unary, cost, neg, pos, state, kp, on, op, kc, f, d, 1)
                changed = True


def _subset_values(cost, s, members, g, m, val):  # pragma: no cover - compiled
    """val[g, S] = sum_{a in S} s[a] + sum_{a<b in S} cost[members[g, a], members[g, b]]."""
    val[g, 0] = 0.0
    for mask in range(1, 1 << m):
        a = 0
        while not (mask >> a) & 1:
            a += 1
        rest = mask & (mask - 1)
        v = val[g, rest] + s[a]
        d = members[g, a]
        for b in range(a + 1, m):
            if (rest >> b) & 1:
                v += cost[d, members[g, b]]
        val[g, mask] = v


def _open_members(state, gorder, gstart, members, msize):  # pragma: no cover - compiled
    total = 0
    for g in range(gstart.shape[0] - 1):
        m = 0
        for k in range(gstart[g], gstart[g + 1]):
            d = gorder[k]
            if state[d] == -1:
                members[g, m] = d
                m += 1
        msize[g] = m
        total += m
    return total


def _candidate_bounds(unary, kp, on, members, g, m):  # pragma: no cover - compiled
    """A group too large to enumerate, bounded candidate by candidate (the half-split bound)."""
    total = 0.0
    for a in range(m):
        d = members[g, a]
        total += min(0.0, unary[d] + kp[d] + 0.5 * on[d])
    return total


def _group_bound(cost, neg, unary, kp, on, kc, members, msize, s, val):  # pragma: no cover - compiled
    bound = kc
    for g in range(msize.shape[0]):
        m = msize[g]
        if m == 0:
            continue
        if m > MAX_GROUP:
            bound += _candidate_bounds(unary, kp, on, members, g, m)
            continue
        for a in range(m):
            d = members[g, a]
            same = 0.0
            for b in range(m):
                same += neg[d, members[g, b]]
            s[a] = unary[d] + kp[d] + 0.5 * (on[d] - same)
        _subset_values(cost, s, members, g, m, val)
        low = 0.0
        for mask in range(1, 1 << m):
            low = min(low, val[g, mask])
        bound += low
    return bound


def _tree_bound(cost, neg, unary, kp, on, kc, members, msize, adj, parent, order, s, val, pair, rows,
                lowbit):  # pragma: no cover - compiled
    num_groups = msize.shape[0]
    bound = kc
    # Groups too large to enumerate leave the tree: their candidates are bounded one by one.
    in_tree = np.empty(num_groups, dtype=np.bool_)
    for g in range(num_groups):
        in_tree[g] = msize[g] <= MAX_GROUP
    for g in range(num_groups):
        m = msize[g]
        if m == 0:
            val[g, 0] = 0.0
            continue
        if not in_tree[g]:
            bound += _candidate_bounds(unary, kp, on, members, g, m)
            continue
        for a in range(m):
            d = members[g, a]
            exact = 0.0  # negative pair sums to open partners handled exactly (own group, tree)
            for b in range(m):
                exact += neg[d, members[g, b]]
            for h in range(num_groups):
                if adj[g, h] and in_tree[h]:
                    for b in range(msize[h]):
                        exact += neg[d, members[h, b]]
            s[a] = unary[d] + kp[d] + 0.5 * (on[d] - exact)
        _subset_values(cost, s, members, g, m, val)
    for idx in range(num_groups - 1, -1, -1):  # leaves first
        h = order[idx]
        if not in_tree[h]:
            continue
        g = parent[h]
        mh = msize[h]
        if g < 0 or not in_tree[g]:
            low = np.inf
            for t in range(1 << mh):
                low = min(low, val[h, t])
            bound += low
            continue
        mg = msize[g]
        # rows[S, b] = sum_{a in S} c(members[g, a], members[h, b]); pair[T] = sum_{b in T} rows[S, b]
        for b in range(mh):
            rows[0, b] = 0.0
        for mask in range(1, 1 << mg):
            d = members[g, lowbit[mask]]
            rest = mask & (mask - 1)
            for b in range(mh):
                rows[mask, b] = rows[rest, b] + cost[d, members[h, b]]
        for mask in range(1 << mg):
            pair[0] = 0.0
            best = val[h, 0]
            for t in range(1, 1 << mh):
                pair[t] = pair[t & (t - 1)] + rows[mask, lowbit[t]]
                best = min(best, pair[t] + val[h, t])
            val[g, mask] += best
    return bound


def _spanning_tree(cost, group_of, num_groups, adj, parent, order):  # pragma: no cover - compiled
    """Maximum spanning forest (Prim) of the groups, edge weight sum |c_dd'| between two groups;
    fills the adjacency, each group's parent (-1: a root) and a parents-first order."""
    n = cost.shape[0]
    weight = np.zeros((num_groups, num_groups))
    for d in range(n):
        for e in range(n):
            if group_of[d] != group_of[e]:
                weight[group_of[d], group_of[e]] += abs(cost[d, e])
    done = np.zeros(num_groups, dtype=np.bool_)
    link = np.full(num_groups, -1, dtype=np.intp)
    best = np.full(num_groups, -1.0)
    adj[:, :] = False
    for count in range(num_groups):
        g = -1
        for h in range(num_groups):
            if not done[h] and (g < 0 or best[h] > best[g]):
                g = h
        done[g] = True
        order[count] = g
        if best[g] > 0.0:
            parent[g] = link[g]
            adj[g, link[g]] = True
            adj[link[g], g] = True
        else:
            parent[g] = -1  # nothing links it to the groups taken so far: a new root
        for h in range(num_groups):
            if not done[h] and weight[g, h] > best[h]:
                best[h] = weight[g, h]
                link[h] = g


def _kernel(unary, cost, group_of, gorder, gstart, max_nodes):  # pragma: no cover - compiled below
    n = unary.shape[0]
    num_groups = gstart.shape[0] - 1
    neg = np.minimum(cost, 0.0)
    pos = np.maximum(cost, 0.0)
    cap = 2 * n + 2
    st = np.empty((cap, n), dtype=np.int8)
    kp = np.empty((cap, n))  # sum of pair costs to kept candidates
    on = np.empty((cap, n))  # sum of negative pair costs to open candidates
    op = np.empty((cap, n))  # sum of positive pair costs to open candidates
    kc = np.empty(cap)  # cost of the kept set
    st[0, :] = -1
    init_sums(neg, pos, kp[0], on[0], op[0])
    kc[0] = 0.0
    _propagate(unary, cost, neg, pos, st[0], kp[0], on[0], op[0], kc, 0)
    best_state = st[0].copy()
    width = 0
    for g in range(num_groups):
        width = max(width, gstart[g + 1] - gstart[g])
    members = np.empty((num_groups, max(width, 1)), dtype=np.intp)
    msize = np.empty(num_groups, dtype=np.intp)
    if _open_members(st[0], gorder, gstart, members, msize) == 0:
        return best_state, True, 1, 0.0  # decided by persistency alone (value unused)
    adj = np.zeros((num_groups, num_groups), dtype=np.bool_)
    parent = np.empty(num_groups, dtype=np.intp)
    order = np.empty(num_groups, dtype=np.intp)
    _spanning_tree(cost, group_of, num_groups, adj, parent, order)
    s = np.empty(max(width, 1))
    val = np.empty((num_groups, 1 << MAX_GROUP))
    pair = np.empty(1 << MAX_GROUP)
    rows = np.empty((1 << MAX_GROUP, MAX_GROUP))
    lowbit = np.zeros(1 << MAX_GROUP, dtype=np.intp)
    for mask in range(1, 1 << MAX_GROUP):
        while not (mask >> lowbit[mask]) & 1:
            lowbit[mask] += 1
    tree_gain = np.inf  # largest tree - group bound difference seen so far (inf: not yet measured)
    score = np.empty(n)
    open_ids = np.empty(n, dtype=np.intp)
    top = 1
    best = np.inf
    visited = 0
    while top > 0:
        top -= 1
        f = top
        visited += 1
        if visited > max_nodes:
            return best_state, False, visited, best
        state = st[f]
        if _open_members(state, gorder, gstart, members, msize) == 0:
            if kc[f] < best:
                best = kc[f]
                best_state[:] = state
            continue
        group_bound = _group_bound(cost, neg, unary, kp[f], on[f], kc[f], members, msize, s, val)
        if group_bound >= best:
            continue
        # The tree bound costs ~3x the group bound; skip it where it has not been seen to close
        # so large a gap (skipping only prunes less: the search stays exact).
        if group_bound + 2.0 * tree_gain >= best:
            tree = _tree_bound(cost, neg, unary, kp[f], on[f], kc[f], members, msize, adj, parent, order, s,
                               val, pair, rows, lowbit)
            tree_gain = max(tree_gain, tree - group_bound)
            if tree >= best:
                continue
        # Branch on the open candidate that is attractive on its own but repels other attractive
        # ones (both branches then move the bound): the max of min(-score_d, conflict_d).
        k = 0
        for d in range(n):
            if state[d] == -1:
                open_ids[k] = d
                score[k] = unary[d] + kp[f, d] + 0.5 * on[f, d]
                k += 1
        pick = -1
        pick_val = -np.inf
        for a in range(k):
            d = open_ids[a]
            conflict = 0.0
            for b in range(k):
                if score[b] < 0:
                    conflict += pos[d, open_ids[b]]
            v = min(-score[a], conflict)
            if v > pick_val:
                pick_val = v
                pick = d
        # Children: drop at slot f, keep at slot f + 1 (explored first).
        st[f + 1] = st[f]
        kp[f + 1] = kp[f]
        on[f + 1] = on[f]
        op[f + 1] = op[f]
        kc[f + 1] = kc[f]
        _fix(unary, cost, neg, pos, st[f], kp[f], on[f], op[f], kc, f, pick, 0)
        _propagate(unary, cost, neg, pos, st[f], kp[f], on[f], op[f], kc, f)
        _fix(unary, cost, neg, pos, st[f + 1], kp[f + 1], on[f + 1], op[f + 1], kc, f + 1, pick, 1)
        _propagate(unary, cost, neg, pos, st[f + 1], kp[f + 1], on[f + 1], op[f + 1], kc, f + 1)
        top = f + 2
    return best_state, True, visited, best


_fix = jit(_fix)
_propagate = jit(_propagate)
_subset_values = jit(_subset_values)
_candidate_bounds = jit(_candidate_bounds)
_open_members = jit(_open_members)
_group_bound = jit(_group_bound)
_tree_bound = jit(_tree_bound)
_spanning_tree = jit(_spanning_tree)
_kernel = jit(_kernel)


def improve_by_flips(cost: np.ndarray, unary: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Steepest descent over single-candidate flips from ``keep``; a flip is taken only when it
    improves the objective by more than the roof-dual search's tolerance (so ties stay put).
    A better starting point saves the second stage up to half its nodes."""
    x = np.asarray(keep, dtype=np.float64).copy()
    # Row sums instead of BLAS products (whose rounding depends on the CPU's kernel).
    field = unary + np.sum(cost * x[None, :], axis=1)  # cost of keeping d given the others: c_d + sum_e c_de x_e
    value = float(np.sum(unary * x) + 0.5 * np.sum((field - unary) * x))
    for _ in range(x.shape[0] * 4):
        gain = (1.0 - 2.0 * x) * field
        d = int(np.argmin(gain))
        if gain[d] >= -flow.REL_TOL * (1.0 + abs(value)):
            break
        step = 1.0 - 2.0 * x[d]
        x[d] += step
        field += step * cost[:, d]
        value += float(gain[d])
    return x > 0.5


def search(cost: np.ndarray, unary: np.ndarray, group: np.ndarray, max_nodes: int, *,
           tree_nodes: int | None = None) -> tuple[np.ndarray | None, int]:
    """Exact optimum as an (n,) boolean selection, or None beyond ``max_nodes`` search nodes;
    plus the number of nodes visited (both stages). ``cost``: symmetric (n, n) pair costs, zero
    diagonal; ``group``: (n,) group labels (any integers; candidates bounded together).

    The tree-bound search runs first; a problem it has not finished within ``tree_nodes``
    (default ``TREE_NODES``; ``max_nodes``: the tree-bound search alone) nodes is proved by the roof-dual search of :mod:`baselines.ljpa.flow`, which starts from the best
    solution found so far, improved by single flips (its bound costs several times more per node
    and needs far fewer nodes on such problems: ``bench/ljpa_speed.py`` prints both searches'
    node counts on the hardest boxes and how many boxes reach the second stage)."""
    n = int(np.asarray(unary).shape[0])
    if n == 0:
        return np.zeros(0, dtype=bool), 0
    unary = np.ascontiguousarray(unary, dtype=np.float64)
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    _, group_of = np.unique(np.asarray(group), return_inverse=True)
    group_of = group_of.astype(np.intp).ravel()
    gorder = np.argsort(group_of, kind="stable").astype(np.intp)
    gstart = np.searchsorted(group_of[gorder], np.arange(group_of.max() + 2)).astype(np.intp)
    first = min(int(max_nodes), TREE_NODES if tree_nodes is None else int(tree_nodes))
    state, finished, visited, best = _kernel(unary, cost, group_of, gorder, gstart, first)
    if finished:
        return state == 1, int(visited)
    visited = min(int(visited), first)  # the node over the limit was not searched
    incumbent = improve_by_flips(cost, unary, state == 1) if np.isfinite(best) else None
    chosen, more = flow.search(cost, unary, int(max_nodes) - visited, incumbent)
    return chosen, visited + more
