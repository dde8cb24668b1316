"""Compiled roof-dual branch and bound for ``f(v) = c.v + sum_{d<d'} c_dd' v_d v_d'`` (min, v binary).

The second stage of :func:`baselines.ljpa.search.search`: boxes whose tree-bound search has not
finished within ``TREE_NODES`` (100) nodes are proved here, starting from that search's best
solution.

**Bound.** The roof dual of f: the LP relaxation of the reduced formulation (``y >= v_d + v_d' - 1``
where c_dd' > 0, ``y <= v_d, y <= v_d'`` where c_dd' < 0), computed as a maximum flow in the
implication network (Hammer, Hansen and Simeone 1984; Boros and Hammer 2002). Its nodes are the
literals ``x_d`` (node 2d) and ``not x_d`` (node 2d + 1) and ``S`` = the constant true, ``T`` =
its negation; each term ``a l l'`` of a posiform of f gives the arcs ``l -> not l'`` and
``l' -> not l`` of capacity a / 2. For any feasible flow of value F,

    f(x) = a0 + F + sum over residual arcs p -> q of r_pq [p] (1 - [q])      (all r_pq >= 0),

so ``a0 + F`` bounds every completion from below. Fixing a variable merges its literals into S and
T and keeps that identity, so a child resumes from its parent's flow and augments only what the
fixing has made possible, and stops as soon as its bound prunes it. There is one residual matrix:
merges and augmentations change it in place and record the old values on an undo trail, and a
child waiting on the stack holds the trail position of its parent's state (copying the matrix
for each child cost more than everything else at a node).

**Persistency.** At a maximum flow, every literal reachable from S in the symmetrised residual
(``r_pq + r_{not q, not p}``; a flow's mirror image is a flow too) is set true: no residual arc
leaves that set, so setting it true never increases f (an autarky) and some optimum of the node's
subproblem agrees with it.

**Branching** on the open pair that the still undecided ones both attract and repel the most
(:func:`_choose`), the keep child first.

On the boxes of the synthetic benchmark that need the most search, the roof dual is above the
tree bound at the root, and re-solved at every node it needs far fewer nodes
(``bench/ljpa_speed.py`` prints both counts for the hardest boxes: box 1010 of the ``small`` test
split 115 after the first stage's 100, against 13,711 for the tree-bound search alone). Flows use
Dinic's algorithm on the dense residual matrix with bitset adjacency rows, so a breadth-first
level costs O(m * m / 64).

Floating point: a node is pruned when its bound is within ``1e-9 (1 + |best|)`` of the best
solution, and a solution replaces the incumbent only when it is better by more than that.
"""

from __future__ import annotations

import numpy as np

from ..jit import jit
from .flow_network import EPS, _max_flow, _merge, _network, _set_bits, _undo
from .sums import fix_sums, init_sums

REL_TOL = 1e-9
TRAIL_SIZE = 1 << 22  # undo-trail entries (allocated lazily); a search that needs more gives up


def _persistent(R, m, state, setval, queue, mark):  # pragma: no cover - compiled
    """setval[k] = 1 / 0 for each open pair k (state[k] == -1) whose literal 2k / 2k + 1 is
    reachable from S in the symmetrised residual (and its negation is not), -1 elsewhere; returns
    how many open pairs are left."""
    S = m - 2
    for q in range(m):
        mark[q] = False
    mark[S] = True
    head = 0
    tail = 1
    queue[0] = S
    while head < tail:
        p = queue[head]
        head += 1
        pb = p ^ 1
        for q in range(m):
            if not mark[q] and R[p, q] + R[q ^ 1, pb] > EPS:
                mark[q] = True
                queue[tail] = q
                tail += 1
    open_pairs = 0
    for k in range(m // 2 - 1):
        setval[k] = -1
        if state[k] != -1:
            continue
        if mark[2 * k] and not mark[2 * k + 1]:
            setval[k] = 1
        elif mark[2 * k + 1] and not mark[2 * k]:
            setval[k] = 0
        else:
            open_pairs += 1
    return open_pairs


def _choose(unary, kp, on, op, state):  # pragma: no cover - compiled
    """The open pair maximising ``max(0, pull_k - max(0, m_k)) * max(0, push_k + min(0, m_k))``
    (ties: the lowest index). pull_k = -on[k] and push_k = op[k] are the sums of the negative (as
    magnitudes) and of the positive pair costs between k and the other open pairs; m_k =
    ``unary[k] + kp[k]``, k's cost given the kept pairs (:mod:`baselines.ljpa.sums`). A candidate
    attracted by what is undecided more than its own cost repels, and repelled more than its own
    gain attracts: either value moves the bound.

    Nodes to prove the known optimum of the 2,681 ``val``-size boxes that reach this search:
    41,547 in all and 949 on the hardest box, against 42,935 and 1,017 for ``pull_k * push_k``
    and 57,153 and 1,567 for the residual capacity leaving k's literals (the rule before; it is
    a static order: a flow takes from the arcs leaving a vertex what it gives to the reverse
    arcs of those entering it, and a merge moves entries within a row).
    """
    pick = -1
    best = -1.0
    for k in range(state.shape[0]):
        if state[k] == -1:
            m = unary[k] + kp[k]
            v = max(0.0, -on[k] - max(0.0, m)) * max(0.0, op[k] + min(0.0, m))
            if v > best:
                best = v
                pick = k
    return pick


def _value(unary, cost, state):  # pragma: no cover - compiled
    n = unary.shape[0]
    total = 0.0
    for d in range(n):
        if state[d] == 1:
            total += unary[d]
            for e in range(d + 1, n):
                if state[e] == 1:
                    total += cost[d, e]
    return total


def _residual(unary, cost):  # pragma: no cover - compiled
    """The implication network of f as a residual matrix R over its V = 2n + 2 nodes, with the
    bitset adjacency rows A (W words each); returns V, W, R, A and the posiform's constant a0."""
    n = unary.shape[0]
    V = 2 * n + 2
    W = (V + 63) // 64
    R = np.empty((V, V))
    A = np.empty((V, W), dtype=np.uint64)
    a0 = _network(unary, cost, R)
    _set_bits(R, V, A)
    return V, W, R, A, a0


def _root_bound(unary, cost):  # pragma: no cover - compiled
    V, W, R, A, a0 = _residual(unary, cost)
    L = np.empty((V + 1, W), dtype=np.uint64)
    trail = np.zeros(2, dtype=np.int64)  # nothing is undone here: a one-entry trail that overflows
    flow = _max_flow(R, V, np.inf, A, L, np.empty(V + 1, dtype=np.intp),
                     np.empty(W, dtype=np.uint64), np.empty(W, dtype=np.uint64), np.empty(W, dtype=np.uint64),
                     np.empty(1, dtype=np.int64), np.empty(1), trail)
    return a0 + flow


def _kernel(unary, cost, incumbent, incumbent_value, max_nodes, trail_size):  # pragma: no cover - compiled
    n = unary.shape[0]
    # One residual matrix, changed in place; every change is on the undo trail, and a stack entry
    # holds the trail position of its parent's state plus the one fix that makes it the child.
    V, W, R, A, root = _residual(unary, cost)
    trail_at = np.empty(trail_size, dtype=np.int64)
    trail_old = np.empty(trail_size)
    trail = np.zeros(2, dtype=np.int64)  # entries used, overflow flag
    cap = n + 2  # each branching adds one entry to the stack; depth <= n
    at = np.empty(cap, dtype=np.int64)
    lbs = np.empty(cap)
    fix_k = np.empty(cap, dtype=np.intp)
    fix_v = np.empty(cap, dtype=np.int8)
    states = np.empty((cap, n), dtype=np.int8)  # -1 open, 0 dropped, 1 kept
    at[0] = 0
    lbs[0] = root
    fix_k[0] = -1
    fix_v[0] = 0
    states[0, :] = -1
    neg = np.minimum(cost, 0.0)
    pos = np.maximum(cost, 0.0)
    kps = np.empty((cap, n))  # the sums of _choose at each stack entry's parent
    ons = np.empty((cap, n))
    ops = np.empty((cap, n))
    init_sums(neg, pos, kps[0], ons[0], ops[0])
    kp = np.empty(n)
    on = np.empty(n)
    op = np.empty(n)
    state = np.empty(n, dtype=np.int8)
    L = np.empty((V + 1, W), dtype=np.uint64)
    path = np.empty(V + 1, dtype=np.intp)
    seen = np.empty(W, dtype=np.uint64)
    front = np.empty(W, dtype=np.uint64)
    nxt = np.empty(W, dtype=np.uint64)
    queue = np.empty(V, dtype=np.intp)
    mark = np.empty(V, dtype=np.bool_)
    setval = np.empty(n, dtype=np.int8)
    best = incumbent_value
    best_state = incumbent.copy()
    top = 1
    visited = 0
    while top > 0:
        top -= 1
        f = top
        visited += 1
        if visited > max_nodes:
            return best_state, False, visited
        _undo(R, A, V, at[f], trail_at, trail_old, trail)
        state[:] = states[f]
        kp[:] = kps[f]
        on[:] = ons[f]
        op[:] = ops[f]
        lb = lbs[f]
        if fix_k[f] >= 0:
            _merge(R, A, V, fix_k[f], fix_v[f], trail_at, trail_old, trail)
            state[fix_k[f]] = fix_v[f]
        tol = REL_TOL * (1.0 + abs(best)) if best < np.inf else 0.0
        lb += _max_flow(R, V, best - tol - lb, A, L, path, seen, front, nxt, trail_at, trail_old, trail)
        if trail[1]:
            return best_state, False, visited  # out of trail: give up (the caller falls back)
        if lb >= best - tol:
            continue
        if fix_k[f] >= 0:  # the open sums matter from here on only
            fix_sums(cost, neg, pos, kp, on, op, fix_k[f], fix_v[f])
        open_pairs = _persistent(R, V, state, setval, queue, mark)
        for k in range(n):
            if setval[k] >= 0:
                _merge(R, A, V, k, setval[k], trail_at, trail_old, trail)
                state[k] = setval[k]
                fix_sums(cost, neg, pos, kp, on, op, k, setval[k])
        if open_pairs == 0:
            value = _value(unary, cost, state)
            if value < best - tol:
                best = value
                for d in range(n):
                    best_state[d] = state[d] == 1
            continue
        pick = _choose(unary, kp, on, op, state)
        # Drop child below, keep child on top (explored first); both start from this state.
        for slot, v in ((f, 0), (f + 1, 1)):
            at[slot] = trail[0]
            lbs[slot] = lb
            fix_k[slot] = pick
            fix_v[slot] = v
            states[slot, :] = state
            kps[slot, :] = kp
            ons[slot, :] = on
            ops[slot, :] = op
        top = f + 2
    return best_state, True, visited


_persistent = jit(_persistent)
_choose = jit(_choose)
_value = jit(_value)
_residual = jit(_residual)
_root_bound = jit(_root_bound)
_kernel = jit(_kernel)


def root_bound(cost: np.ndarray, unary: np.ndarray) -> float:
    """The roof dual of f: the optimum of its LP relaxation, by maximum flow."""
    return float(_root_bound(np.ascontiguousarray(unary, dtype=np.float64),
                             np.ascontiguousarray(cost, dtype=np.float64)))


def search(cost: np.ndarray, unary: np.ndarray, max_nodes: int, incumbent: np.ndarray | None = None,
           ) -> tuple[np.ndarray | None, int]:
    """Optimum as an (n,) boolean selection (None beyond ``max_nodes`` nodes) and the nodes visited.

    ``incumbent``: a known selection; it is returned unless one better by more than the
    tolerance is found, and its value prunes from the first node.
    """
    unary = np.ascontiguousarray(unary, dtype=np.float64)
    n = unary.shape[0]
    if 2 * n + 2 > 1 << 16:  # the undo trail packs a matrix entry's row and column in 16 bits each
        raise ValueError(f"unary: found {n} variables; the roof-dual search takes at most {(1 << 15) - 1}")
    if n == 0:
        return np.zeros(0, dtype=bool), 0
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    if incumbent is None:
        start, value = np.zeros(n, dtype=np.int8), np.inf
    else:
        start = np.asarray(incumbent, dtype=bool).astype(np.int8)
        value = float(_value(unary, cost, start))
    state, finished, visited = _kernel(unary, cost, start, value, int(max_nodes), TRAIL_SIZE)
    if not finished:
        return None, int(visited)
    return state.astype(bool), int(visited)
