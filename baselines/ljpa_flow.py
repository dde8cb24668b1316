"""Compiled roof-dual branch and bound for ``f(v) = c.v + sum_{d<d'} c_dd' v_d v_d'`` (min, v binary).

The second stage of :func:`baselines.ljpa_search.search`: boxes whose tree-bound search has not
finished within a few hundred nodes are proved here, starting from that search's best solution.

**Bound.** The roof dual of f: the LP relaxation of the reduced formulation (``y >= v_d + v_d' - 1``
where c_dd' > 0, ``y <= v_d, y <= v_d'`` where c_dd' < 0), computed as a maximum flow in the
implication network (Hammer, Hansen and Simeone 1984; Boros and Hammer 2002). Its nodes are the
literals ``x_d`` (node 2d) and ``not x_d`` (node 2d + 1) and ``S`` = the constant true, ``T`` =
its negation; each term ``a l l'`` of a posiform of f gives the arcs ``l -> not l'`` and
``l' -> not l`` of capacity a / 2. For any feasible flow of value F,

    f(x) = a0 + F + sum over residual arcs p -> q of r_pq [p] (1 - [q])      (all r_pq >= 0),

so ``a0 + F`` bounds every completion from below. Fixing a variable merges its literals into S and
T and keeps that identity, so a child resumes from its parent's flow and augments only what the
fixing has made possible, and stops as soon as its bound prunes it.

**Persistency.** At a maximum flow, every literal reachable from S in the symmetrised residual
(``r_pq + r_{not q, not p}``; a flow's mirror image is a flow too) is set true: no residual arc
leaves that set, so setting it true never increases f (an autarky) and some optimum of the node's
subproblem agrees with it.

On the boxes of the synthetic benchmark that need the most search, the roof dual is above the
tree bound at the root, and re-solved at every node it needs 40-90x fewer nodes (node counts in
docs/baselines.md). Flows use Dinic's algorithm on the dense residual matrix with bitset
adjacency rows, so a breadth-first level costs O(m * m / 64).

Floating point: a node is pruned when its bound is within ``1e-9 (1 + |best|)`` of the best
solution, and a solution replaces the incumbent only when it is better by more than that.
"""

from __future__ import annotations

import numpy as np

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a declared dependency; the numpy search remains
    njit = None

EPS = 1e-12  # residual capacities at or below this count as saturated
REL_TOL = 1e-9


def available() -> bool:
    return njit is not None


def _network(unary, cost, R):  # pragma: no cover - compiled
    """Fill R with the implication network of f; returns the constant a0 of the posiform."""
    n = unary.shape[0]
    S = 2 * n
    T = 2 * n + 1
    R[:, :] = 0.0
    a0 = 0.0
    lin = unary.copy()
    for i in range(n):
        for j in range(i + 1, n):
            c = cost[i, j]
            if c < 0:  # c x_i x_j = c x_i + |c| x_i (not x_j)
                lin[i] += c
                R[2 * i, 2 * j] += -0.5 * c
                R[2 * j + 1, 2 * i + 1] += -0.5 * c
            elif c > 0:  # c x_i x_j
                R[2 * i, 2 * j + 1] += 0.5 * c
                R[2 * j, 2 * i + 1] += 0.5 * c
    for i in range(n):
        a = lin[i]
        if a < 0:  # a x_i = a + |a| (not x_i)
            a0 += a
            R[2 * i + 1, T] += -0.5 * a
            R[S, 2 * i] += -0.5 * a
        elif a > 0:
            R[2 * i, T] += 0.5 * a
            R[S, 2 * i + 1] += 0.5 * a
    return a0


def _lowbit(x):  # pragma: no cover - compiled
    k = 0
    while (x & np.uint64(1)) == np.uint64(0):
        x >>= np.uint64(1)
        k += 1
    return k


def _set_bits(R, m, A):  # pragma: no cover - compiled
    W = A.shape[1]
    for p in range(m):
        for w in range(W):
            A[p, w] = np.uint64(0)
        for q in range(m):
            if R[p, q] > EPS:
                A[p, q >> 6] |= np.uint64(1) << np.uint64(q & 63)


def _max_flow(R, m, need, A, L, level, path, seen, front, nxt):  # pragma: no cover - compiled
    """Augment S -> T (S = m - 2, T = m - 1) in the residual R until no path is left or ``need``
    has been pushed (the caller prunes then); A holds R > EPS as bitset rows and is kept in step."""
    S = m - 2
    T = m - 1
    W = A.shape[1]
    one = np.uint64(1)
    total = R[S, T]
    R[T, S] += R[S, T]
    R[S, T] = 0.0
    A[S, T >> 6] &= ~(one << np.uint64(T & 63))
    if R[T, S] > EPS:
        A[T, S >> 6] |= one << np.uint64(S & 63)
    t_word = T >> 6
    t_bit = one << np.uint64(T & 63)
    while total < need:
        # Levels by breadth-first search over the bitset rows.
        for w in range(W):
            seen[w] = np.uint64(0)
            front[w] = np.uint64(0)
        seen[S >> 6] |= one << np.uint64(S & 63)
        front[S >> 6] |= one << np.uint64(S & 63)
        for w in range(W):
            L[0, w] = front[w]
        depth = 0
        reached = False
        while True:
            for w in range(W):
                nxt[w] = np.uint64(0)
            for w in range(W):
                x = front[w]
                while x != np.uint64(0):
                    p = (w << 6) + _lowbit(x)
                    x &= x - one
                    for v in range(W):
                        nxt[v] |= A[p, v]
            empty = True
            for w in range(W):
                nxt[w] &= ~seen[w]
                if nxt[w] != np.uint64(0):
                    empty = False
            if empty:
                break
            depth += 1
            for w in range(W):
                seen[w] |= nxt[w]
                front[w] = nxt[w]
                L[depth, w] = nxt[w]
            if nxt[t_word] & t_bit:
                reached = True
                break
        if not reached:
            break
        for w in range(W):
            L[depth, w] = np.uint64(0)
        L[depth, t_word] = t_bit
        for q in range(m):
            level[q] = -1
        for d in range(depth + 1):
            for w in range(W):
                x = L[d, w]
                while x != np.uint64(0):
                    level[(w << 6) + _lowbit(x)] = d
                    x &= x - one
        # Blocking flow: depth-first along admissible arcs A[p] & L[level p + 1]; dead ends leave
        # their level set.
        while total < need:
            k = 0
            path[0] = S
            reached = False
            while True:
                p = path[k]
                if p == T:
                    reached = True
                    break
                q = -1
                lp = level[p] + 1
                for w in range(W):
                    x = A[p, w] & L[lp, w]
                    if x != np.uint64(0):
                        q = (w << 6) + _lowbit(x)
                        break
                if q >= 0:
                    k += 1
                    path[k] = q
                else:
                    if k == 0:
                        break
                    L[level[p], p >> 6] &= ~(one << np.uint64(p & 63))
                    k -= 1
            if not reached:
                break
            push = np.inf
            for j in range(k):
                push = min(push, R[path[j], path[j + 1]])
            for j in range(k):
                p = path[j]
                q = path[j + 1]
                R[p, q] -= push
                R[q, p] += push
                if R[p, q] <= EPS:
                    A[p, q >> 6] &= ~(one << np.uint64(q & 63))
                if R[q, p] > EPS:
                    A[q, p >> 6] |= one << np.uint64(p & 63)
            total += push
    return total


def _persistent(R, m, setval, queue, mark):  # pragma: no cover - compiled
    """setval[k] = 1 / 0 where literal 2k / 2k + 1 is reachable from S in the symmetrised
    residual (and its negation is not), -1 elsewhere; returns how many pairs are open."""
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
        if mark[2 * k] and not mark[2 * k + 1]:
            setval[k] = 1
        elif mark[2 * k + 1] and not mark[2 * k]:
            setval[k] = 0
        else:
            setval[k] = -1
            open_pairs += 1
    return open_pairs


def _contract(R, m, setval, Rd, Ad, keep):  # pragma: no cover - compiled
    """Rd = R with the literals of every pair k with setval[k] >= 0 merged into S (true) or T
    (false) and the open pairs renumbered in order; Ad its bitset rows. Returns the new size."""
    npairs = m // 2 - 1
    S = m - 2
    T = m - 1
    W = Ad.shape[1]
    one = np.uint64(1)
    md = 0
    for k in range(npairs):
        if setval[k] < 0:
            keep[md] = 2 * k
            keep[md + 1] = 2 * k + 1
            md += 2
    sd = md
    td = md + 1
    # The open block is a gather copy (no merging inside it), its bitset rows built on the way.
    for a in range(md):
        row = R[keep[a]]
        for w in range(W):
            Ad[a, w] = np.uint64(0)
        for b in range(md):
            r = row[keep[b]]
            Rd[a, b] = r
            if r > EPS:
                Ad[a, b >> 6] |= one << np.uint64(b & 63)
        Rd[a, sd] = row[S]
        Rd[a, td] = row[T]
    for b in range(md):
        Rd[sd, b] = R[S, keep[b]]
        Rd[td, b] = R[T, keep[b]]
    Rd[sd, sd] = 0.0
    Rd[td, td] = 0.0
    Rd[sd, td] = R[S, T]
    Rd[td, sd] = R[T, S]
    # Merged literals: a true one joins S, a false one joins T (rows and columns).
    for k in range(npairs):
        if setval[k] < 0:
            continue
        for lit in (2 * k, 2 * k + 1):
            to = sd if (lit == 2 * k) == (setval[k] == 1) else td
            for b in range(md):
                Rd[to, b] += R[lit, keep[b]]
                Rd[b, to] += R[keep[b], lit]
            Rd[to, sd] += R[lit, S]
            Rd[to, td] += R[lit, T]
            Rd[sd, to] += R[S, lit]
            Rd[td, to] += R[T, lit]
    for k in range(npairs):  # arcs between two merged literals
        if setval[k] < 0:
            continue
        for lit in (2 * k, 2 * k + 1):
            to = sd if (lit == 2 * k) == (setval[k] == 1) else td
            for h in range(npairs):
                if setval[h] < 0:
                    continue
                for other in (2 * h, 2 * h + 1):
                    into = sd if (other == 2 * h) == (setval[h] == 1) else td
                    Rd[to, into] += R[lit, other]
    Rd[sd, sd] = 0.0
    Rd[td, td] = 0.0
    for a in range(md):  # the bits of the S and T columns
        for c in (sd, td):
            if Rd[a, c] > EPS:
                Ad[a, c >> 6] |= one << np.uint64(c & 63)
    for c in (sd, td):
        for w in range(W):
            Ad[c, w] = np.uint64(0)
        for b in range(md + 2):
            if Rd[c, b] > EPS:
                Ad[c, b >> 6] |= one << np.uint64(b & 63)
    return md + 2


def _choose(R, m, setval):  # pragma: no cover - compiled
    """The open pair with the most residual capacity leaving its two literals (the mirror image
    of a flow is a flow, so this also measures the capacity entering them)."""
    pick = -1
    best = -1.0
    for k in range(m // 2 - 1):
        if setval[k] < 0:
            v = 0.0
            for q in range(m):
                v += R[2 * k, q] + R[2 * k + 1, q]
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


def _root_bound(unary, cost):  # pragma: no cover - compiled
    n = unary.shape[0]
    V = 2 * n + 2
    W = (V + 63) // 64
    R = np.empty((V, V))
    A = np.empty((V, W), dtype=np.uint64)
    a0 = _network(unary, cost, R)
    _set_bits(R, V, A)
    L = np.empty((V + 1, W), dtype=np.uint64)
    flow = _max_flow(R, V, np.inf, A, L, np.empty(V, dtype=np.intp), np.empty(V + 1, dtype=np.intp),
                     np.empty(W, dtype=np.uint64), np.empty(W, dtype=np.uint64), np.empty(W, dtype=np.uint64))
    return a0 + flow


def _kernel(unary, cost, incumbent, incumbent_value, max_nodes):  # pragma: no cover - compiled
    n = unary.shape[0]
    V = 2 * n + 2
    W = (V + 63) // 64
    cap = n + 2  # each branching adds one open node to the stack; depth <= n
    Rb = np.empty((cap + 1, V, V))  # one matrix per stack slot plus a spare
    Ab = np.empty((cap + 1, V, W), dtype=np.uint64)
    buf = np.arange(cap + 1)
    spare = cap
    size = np.empty(cap, dtype=np.intp)
    var = np.empty((cap, n), dtype=np.intp)  # var[f, k]: the candidate of pair k in slot f
    st = np.empty((cap, n), dtype=np.int8)  # -1 open, 0 dropped, 1 kept
    lb = np.empty(cap)
    lb[0] = _network(unary, cost, Rb[buf[0]])
    _set_bits(Rb[buf[0]], V, Ab[buf[0]])
    size[0] = V
    st[0, :] = -1
    for i in range(n):
        var[0, i] = i
    L = np.empty((V + 1, W), dtype=np.uint64)
    level = np.empty(V, dtype=np.intp)
    path = np.empty(V + 1, dtype=np.intp)
    seen = np.empty(W, dtype=np.uint64)
    front = np.empty(W, dtype=np.uint64)
    nxt = np.empty(W, dtype=np.uint64)
    queue = np.empty(V, dtype=np.intp)
    mark = np.empty(V, dtype=np.bool_)
    setval = np.empty(n, dtype=np.int8)
    keep = np.empty(V, dtype=np.intp)
    best = incumbent_value
    best_state = incumbent.copy()
    top = 1
    visited = 0
    while top > 0:
        top -= 1
        f = top
        visited += 1
        if visited > max_nodes:
            return best_state, best, False, visited
        b = buf[f]
        m = size[f]
        tol = REL_TOL * (1.0 + abs(best)) if best < np.inf else 0.0
        lb[f] += _max_flow(Rb[b], m, best - tol - lb[f], Ab[b], L, level, path, seen, front, nxt)
        if lb[f] >= best - tol:
            continue
        open_pairs = _persistent(Rb[b], m, setval, queue, mark)
        for k in range(m // 2 - 1):
            if setval[k] >= 0:
                st[f, var[f, k]] = setval[k]
        if open_pairs == 0:
            value = _value(unary, cost, st[f])
            if value < best - tol:
                best = value
                for d in range(n):
                    best_state[d] = st[f, d] == 1
            continue
        pick = _choose(Rb[b], m, setval)
        i = var[f, pick]
        # Keep child at f + 1 (explored first), drop child at f; both read the parent's matrix.
        setval[pick] = 1
        c = buf[f + 1]
        size[f + 1] = _contract(Rb[b], m, setval, Rb[c], Ab[c], keep)
        setval[pick] = 0
        size[f] = _contract(Rb[b], m, setval, Rb[spare], Ab[spare], keep)
        buf[f] = spare
        spare = b
        j = 0
        for k in range(m // 2 - 1):
            if setval[k] < 0:
                var[f, j] = var[f, k]
                j += 1
        var[f + 1, :j] = var[f, :j]
        st[f, i] = 0
        st[f + 1, :] = st[f, :]
        st[f + 1, i] = 1
        lb[f + 1] = lb[f]
        top = f + 2
    return best_state, best, True, visited


if njit is not None:
    _network = njit(cache=True)(_network)
    _lowbit = njit(cache=True, inline="always")(_lowbit)
    _set_bits = njit(cache=True)(_set_bits)
    _max_flow = njit(cache=True)(_max_flow)
    _persistent = njit(cache=True)(_persistent)
    _contract = njit(cache=True)(_contract)
    _choose = njit(cache=True)(_choose)
    _value = njit(cache=True)(_value)
    _root_bound = njit(cache=True)(_root_bound)
    _kernel = njit(cache=True)(_kernel)


def root_bound(cost: np.ndarray, unary: np.ndarray) -> float:
    """The roof dual of f: the optimum of its LP relaxation, by maximum flow."""
    if njit is None:
        raise RuntimeError("the roof-dual search needs numba (pip install numba)")
    return float(_root_bound(np.ascontiguousarray(unary, dtype=np.float64),
                             np.ascontiguousarray(cost, dtype=np.float64)))


def search(cost: np.ndarray, unary: np.ndarray, max_nodes: int, incumbent: np.ndarray | None = None,
           ) -> tuple[np.ndarray | None, int]:
    """Optimum as an (n,) boolean selection (None beyond ``max_nodes`` nodes) and the nodes visited.

    ``incumbent``: a known selection; it is returned unless one better by more than the
    tolerance is found, and its value prunes from the first node.
    """
    if njit is None:
        raise RuntimeError("the roof-dual search needs numba (pip install numba)")
    unary = np.ascontiguousarray(unary, dtype=np.float64)
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    n = unary.shape[0]
    if n == 0:
        return np.zeros(0, dtype=bool), 0
    if incumbent is None:
        start, value = np.zeros(n, dtype=np.int8), np.inf
    else:
        start = np.asarray(incumbent, dtype=bool).astype(np.int8)
        value = float(unary @ start + 0.5 * start @ cost @ start)
    state, _best, finished, visited = _kernel(unary, cost, start, value, int(max_nodes))
    if not finished:
        return None, int(visited)
    return state.astype(bool), int(visited)
