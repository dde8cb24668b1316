"""The implication network of the roof-dual search (:mod:`baselines.ljpa.flow`) and its maximum
flow: the residual matrix, bitset adjacency rows, the undo trail, merging a fixed variable's
literals into S and T, and Dinic's augmentation. Compiled with numba."""

from __future__ import annotations

import numpy as np

from ..jit import jit

try:  # LLVM's count-trailing-zeros instruction; a bit loop cost half of a search node's time
    from numba.cpython.unsafe.numbers import trailing_zeros as _trailing_zeros
except ImportError:  # pragma: no cover - an internal numba module; the multiply-and-look-up below
    _trailing_zeros = None

EPS = 1e-12  # residual capacities at or below this count as saturated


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


# De Bruijn sequence B(2, 6): the top six bits of (x & -x) * B name the lowest set bit of x.
_DE_BRUIJN = 0x03F79D71B4CB0A89
_DE_BRUIJN_BIT = np.zeros(64, dtype=np.intp)
_DE_BRUIJN_BIT[[((_DE_BRUIJN << i) & 0xFFFFFFFFFFFFFFFF) >> 58 for i in range(64)]] = np.arange(64)


def _lowbit_de_bruijn(x):  # pragma: no cover - compiled
    """Index of the lowest set bit of the uint64 x (x != 0)."""
    return _DE_BRUIJN_BIT[((x & (~x + np.uint64(1))) * np.uint64(_DE_BRUIJN)) >> np.uint64(58)]


def _lowbit_intrinsic(x):  # pragma: no cover - compiled
    return _trailing_zeros(x)


def _set_bits(R, m, A):  # pragma: no cover - compiled
    W = A.shape[1]
    for p in range(m):
        for w in range(W):
            A[p, w] = np.uint64(0)
        for q in range(m):
            if R[p, q] > EPS:
                A[p, q >> 6] |= np.uint64(1) << np.uint64(q & 63)


def _record(R, m, p, q, trail_at, trail_old, trail):  # pragma: no cover - compiled
    """Put R[p, q]'s value on the undo trail before it changes."""
    t = trail[0]
    if t < trail_at.shape[0]:
        trail_at[t] = (p << 16) | q  # m < 2 ** 16 (search() checks)
        trail_old[t] = R[p, q]
        trail[0] = t + 1
    else:
        trail[1] = 1


def _undo(R, A, m, mark, trail_at, trail_old, trail):  # pragma: no cover - compiled
    """Restore R (and A's bits of the restored entries) to the trail position ``mark``."""
    one = np.uint64(1)
    for t in range(trail[0] - 1, mark - 1, -1):
        idx = trail_at[t]
        p = idx >> 16
        q = idx & 0xFFFF
        R[p, q] = trail_old[t]
        if R[p, q] > EPS:
            A[p, q >> 6] |= one << np.uint64(q & 63)
        else:
            A[p, q >> 6] &= ~(one << np.uint64(q & 63))
    trail[0] = mark


def _merge(R, A, m, k, value, trail_at, trail_old, trail):  # pragma: no cover - compiled
    """Fix pair k: its true literal joins S (its row moves to S's row), its false one T (its
    column moves to T's column), in place and on the trail.

    The true literal's column (arcs into it) and the false literal's row (arcs out of it) stay
    as they are, off the trail: the true literal is left with no arc out and the false one with
    none in, so no augmenting path passes either of them, and through them the persistency
    search reaches only the true literal, whose pair it does not set. (Moving those two as well
    made a merge and its undo twice the work.)
    """
    S = m - 2
    T = m - 1
    one = np.uint64(1)
    lt = 2 * k if value == 1 else 2 * k + 1
    lf = lt ^ 1
    for q in range(m):
        r = R[lt, q]
        if r != 0.0:
            _record(R, m, S, q, trail_at, trail_old, trail)
            _record(R, m, lt, q, trail_at, trail_old, trail)
            R[S, q] += r
            R[lt, q] = 0.0
            if R[S, q] > EPS:
                A[S, q >> 6] |= one << np.uint64(q & 63)
            else:
                A[S, q >> 6] &= ~(one << np.uint64(q & 63))
    for w in range(A.shape[1]):
        A[lt, w] = np.uint64(0)
    for p in range(m):
        r = R[p, lf]
        if r != 0.0:
            _record(R, m, p, T, trail_at, trail_old, trail)
            _record(R, m, p, lf, trail_at, trail_old, trail)
            R[p, T] += r
            R[p, lf] = 0.0
            if R[p, T] > EPS:
                A[p, T >> 6] |= one << np.uint64(T & 63)
            else:
                A[p, T >> 6] &= ~(one << np.uint64(T & 63))
            A[p, lf >> 6] &= ~(one << np.uint64(lf & 63))
    for d in (S, T):  # arcs between the true literal and S, the false one and T: now loops
        if R[d, d] != 0.0:
            _record(R, m, d, d, trail_at, trail_old, trail)
            R[d, d] = 0.0
            A[d, d >> 6] &= ~(one << np.uint64(d & 63))


def _max_flow(R, m, need, A, L, path, seen, front, nxt, trail_at, trail_old,
              trail):  # pragma: no cover - compiled
    """Augment S -> T (S = m - 2, T = m - 1) in the residual R until no path is left or ``need``
    has been pushed (the caller prunes then); A holds R > EPS as bitset rows and is kept in step.
    Every entry of R it changes is first recorded on the undo trail (``trail[0]`` entries used;
    ``trail[1]`` set when it is full: the caller must give up)."""
    S = m - 2
    T = m - 1
    W = A.shape[1]
    one = np.uint64(1)
    total = R[S, T]
    _record(R, m, S, T, trail_at, trail_old, trail)
    _record(R, m, T, S, trail_at, trail_old, trail)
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
        # Blocking flow: depth-first along admissible arcs A[p] & L[level p + 1]; dead ends leave
        # their level set; after an augmentation the search resumes at the first saturated arc.
        # Every arc taken climbs one level, so the vertex at path position k is on level k.
        k = 0
        path[0] = S
        while total < need:
            reached = False
            while True:
                p = path[k]
                if p == T:
                    reached = True
                    break
                q = -1
                for w in range(W):
                    x = A[p, w] & L[k + 1, w]
                    if x != np.uint64(0):
                        q = (w << 6) + _lowbit(x)
                        break
                if q >= 0:
                    k += 1
                    path[k] = q
                else:
                    if k == 0:
                        break
                    L[k, p >> 6] &= ~(one << np.uint64(p & 63))
                    k -= 1
            if not reached:
                break
            push = np.inf
            for j in range(k):
                push = min(push, R[path[j], path[j + 1]])
            first = k
            for j in range(k):
                p = path[j]
                q = path[j + 1]
                _record(R, m, p, q, trail_at, trail_old, trail)
                _record(R, m, q, p, trail_at, trail_old, trail)
                R[p, q] -= push
                R[q, p] += push
                if R[p, q] <= EPS:
                    A[p, q >> 6] &= ~(one << np.uint64(q & 63))
                    if j < first:
                        first = j
                if R[q, p] > EPS:
                    A[q, p >> 6] |= one << np.uint64(p & 63)
            k = first
            total += push
    return total


_network = jit(_network)
_record = jit(inline="always")(_record)
_undo = jit(_undo)
_merge = jit(_merge)
_lowbit = jit(inline="always")(_lowbit_intrinsic if _trailing_zeros is not None else _lowbit_de_bruijn)
_set_bits = jit(_set_bits)
_max_flow = jit(_max_flow)
