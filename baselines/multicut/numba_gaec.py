"""The numba GAEC of :mod:`baselines.multicut.compiled` (with the union-find and relabelling helpers
the Kernighan-Lin kernels share); a port of :mod:`baselines.multicut.gaec_numpy`, its test oracle."""

from __future__ import annotations

import numpy as np

from ..jit import jit

# --------------------------------------------------------------------------- helpers


@jit
def _first_occurrence(labels):
    """Ids 0.. in order of first occurrence (labels >= 0)."""
    n = labels.shape[0]
    out = np.empty(n, np.int64)
    if n == 0:
        return out
    ids = np.full(labels.max() + 1, -1, np.int64)
    nxt = 0
    for i in range(n):
        lab = labels[i]
        if ids[lab] < 0:
            ids[lab] = nxt
            nxt += 1
        out[i] = ids[lab]
    return out


@jit(inline="always")
def _find(parent, x):
    root = x
    while parent[root] != root:
        root = parent[root]
    while parent[x] != root:  # path compression
        parent[x], x = root, parent[x]
    return root


@jit
def _connected_relabel(n, eu, ev, labels):
    """Components of joined edges, ids in order of first node (as ``connected_relabel``)."""
    parent = np.arange(n)
    for e in range(eu.shape[0]):
        if labels[eu[e]] == labels[ev[e]]:
            ru, rv = _find(parent, eu[e]), _find(parent, ev[e])
            if ru != rv:
                parent[max(ru, rv)] = min(ru, rv)
    roots = np.empty(n, np.int64)
    for i in range(n):
        roots[i] = _find(parent, i)
    return _first_occurrence(roots)


# --------------------------------------------------------------------------- GAEC


@jit(inline="always")
def _before(hw, hk, i, j):
    """Heap order: larger weight first, then smaller (u, v) -- heapq's order on (-w, u, v).

    ``hk = u * n + v`` with u < v < n orders as (u, v) does.
    """
    if hw[i] != hw[j]:
        return hw[i] > hw[j]
    return hk[i] < hk[j]


@jit(inline="always")
def _swap(hw, hk, he, hs, i, j):
    hw[i], hw[j] = hw[j], hw[i]
    hk[i], hk[j] = hk[j], hk[i]
    he[i], he[j] = he[j], he[i]
    hs[i], hs[j] = hs[j], hs[i]


@jit(inline="always")
def _sift_down(hw, hk, he, hs, size, i):
    while True:
        c = 2 * i + 1
        if c >= size:
            return
        if c + 1 < size and _before(hw, hk, c + 1, c):
            c += 1
        if not _before(hw, hk, c, i):
            return
        _swap(hw, hk, he, hs, i, c)
        i = c


@jit(inline="always")
def _sift_up(hw, hk, he, hs, i):
    while i > 0:
        p = (i - 1) // 2
        if not _before(hw, hk, i, p):
            return
        _swap(hw, hk, he, hs, i, p)
        i = p


@jit
def _compact_heap(hw, hk, he, hs, hsize, parent, alive, stamp, n):
    """Drop stale entries in place and restore the heap order; returns the new size."""
    kept = 0
    for t in range(hsize):
        u, v, e = hk[t] // n, hk[t] % n, he[t]
        if parent[u] == u and parent[v] == v and alive[e] and stamp[e] == hs[t]:
            hw[kept], hk[kept], he[kept], hs[kept] = hw[t], hk[t], he[t], hs[t]
            kept += 1
    for i in range(kept // 2 - 1, -1, -1):
        _sift_down(hw, hk, he, hs, kept, i)
    return kept


@jit
def _compact_pool(ledge, lnbr, start, length, cap, alive, parent):
    """Move the lists of live nodes to the front without dead entries; returns the new end.

    Lists are moved in order of their start, so every write goes to or below the read position.
    """
    order = np.argsort(start, kind="mergesort")
    end = 0
    for a in order:
        if parent[a] != a:
            length[a] = 0
            cap[a] = 0
            continue
        old = start[a]
        start[a] = end
        kept = 0
        for t in range(length[a]):
            if alive[ledge[old + t]]:
                ledge[end + kept], lnbr[end + kept] = ledge[old + t], lnbr[old + t]
                kept += 1
        length[a] = kept
        cap[a] = kept
        end += kept
    return end


@jit
def _gaec_labels(n, eu, ev, ew):
    """GAEC labels (ids in order of first node); see :func:`_gaec`."""
    return _gaec(n, eu, ev, ew, 8 * eu.shape[0] + 64)[0]


@jit
def _gaec(n, eu, ev, ew, pool):
    """(GAEC labels, pool compactions) of the graph (n, edges eu < ev, weights ew), ``pool`` entries.

    Edges are objects (ends, weight, alive, stamp) referenced from per-node lists of
    (edge, neighbour) entries. Contracting (keep, gone) touches only the lists of keep and gone: an
    edge (gone, x) either dies into (keep, x) (weights summed as the dict version does) or is
    renamed to (keep, x); x's list still holds the edge id, and its stale neighbour id is resolved
    through the edge's ends when x's list is next read. Dead entries are dropped then.

    Staleness: a heap entry is current when both ends are roots and its stamp is the edge's (the
    stamp is bumped at every change of the edge). That is the dict version's test "weight equals
    the entry's" up to entries with an equal key (a weight that changed and came back also pushed a
    fresh entry with that key), so the same edge is contracted.
    """
    m = eu.shape[0]
    end_a = eu.copy()
    end_b = ev.copy()
    weight = ew.copy()
    alive = np.ones(m, np.bool_)
    stamp = np.zeros(m, np.int64)
    deg = np.zeros(n, np.int64)
    for e in range(m):
        deg[eu[e]] += 1
        deg[ev[e]] += 1
    start = np.zeros(n, np.int64)
    total = 0
    for a in range(n):
        start[a] = total
        total += deg[a]
    length = np.zeros(n, np.int64)  # entries in the node's list, dead ones included
    cap = deg.copy()
    # Arrays are never reallocated inside the loop (rebinding costs numba reference counting in
    # every iteration): live entries are at most 2m, a merged list needs at most 2 * 2m more, so
    # after a compaction 6m always suffices (callers give 8m); the heap holds at most m current
    # entries.
    compactions = 0
    ledge = np.empty(pool, np.int64)
    lnbr = np.empty(pool, np.int64)
    for e in range(m):
        a, b = eu[e], ev[e]
        ledge[start[a] + length[a]], lnbr[start[a] + length[a]] = e, b
        ledge[start[b] + length[b]], lnbr[start[b] + length[b]] = e, a
        length[a] += 1
        length[b] += 1
    end = total

    hcap = 2 * m + 16
    hw = np.empty(hcap, np.float64)
    hk = np.empty(hcap, np.int64)
    he = np.empty(hcap, np.int64)
    hs = np.empty(hcap, np.int64)
    hsize = 0
    for e in range(m):
        if ew[e] > 0:
            hw[hsize], hk[hsize], he[hsize], hs[hsize] = ew[e], eu[e] * n + ev[e], e, 0
            hsize += 1
    for i in range(hsize // 2 - 1, -1, -1):
        _sift_down(hw, hk, he, hs, hsize, i)

    parent = np.arange(n)
    pos = np.full(n, -1, np.int64)  # edge (marked, x) for the neighbours x of marked, else -1
    marked = -1
    while hsize > 0:
        key, top_e, top_s = hk[0], he[0], hs[0]
        hsize -= 1
        if hsize > 0:
            hw[0], hk[0], he[0], hs[0] = hw[hsize], hk[hsize], he[hsize], hs[hsize]
            _sift_down(hw, hk, he, hs, hsize, 0)
        u, v = key // n, key % n
        if parent[u] != u or parent[v] != v or not alive[top_e] or stamp[top_e] != top_s:
            continue
        keep, gone = (u, v) if deg[u] >= deg[v] else (v, u)
        if keep != marked:
            # The marks of the previous keep are still exact (nothing happened since); the same
            # keep in consecutive contractions (about half of them) reuses them.
            if marked >= 0:
                for p in range(start[marked], start[marked] + length[marked]):
                    pos[lnbr[p]] = -1
            # Compact keep's list (live edges, current neighbours) and mark its neighbours.
            j = start[keep]
            for p in range(start[keep], start[keep] + length[keep]):
                e = ledge[p]
                if not alive[e]:
                    continue
                y = lnbr[p]
                if parent[y] != y:
                    y = end_a[e] + end_b[e] - keep
                ledge[j], lnbr[j] = e, y
                pos[y] = e
                j += 1
            length[keep] = j - start[keep]
            marked = keep
        alive[pos[gone]] = False  # the contracted edge
        pos[gone] = -1
        deg[keep] -= 1
        need = length[keep] + length[gone]  # keep's list after the merge, at most
        if need > cap[keep]:
            new_cap = 2 * need
            if end + new_cap > ledge.shape[0]:
                end = _compact_pool(ledge, lnbr, start, length, cap, alive, parent)
                compactions += 1
                if end + new_cap > ledge.shape[0]:
                    raise RuntimeError("GAEC adjacency pool exhausted")
            # Move keep's list to the end of the pool with room for the merge.
            old = start[keep]
            for t in range(length[keep]):
                ledge[end + t], lnbr[end + t] = ledge[old + t], lnbr[old + t]
            start[keep] = end
            cap[keep] = new_cap
            end += new_cap
        parent[gone] = keep
        for p in range(start[gone], start[gone] + length[gone]):
            e = ledge[p]
            if not alive[e]:
                continue
            x = lnbr[p]
            if parent[x] != x:  # the cached neighbour died into another node: read the edge
                x = end_a[e] + end_b[e] - gone
            kp = pos[x]
            if kp >= 0:
                merged = weight[kp] + weight[e]
                weight[kp] = merged
                alive[e] = False
                deg[x] -= 1  # x loses its edge to gone
                edge = kp
            else:
                merged = 0.0 + weight[e]  # keep_adj.get(x, 0.0) + w
                weight[e] = merged
                if end_a[e] == gone:
                    end_a[e] = keep
                else:
                    end_b[e] = keep
                q = start[keep] + length[keep]
                ledge[q], lnbr[q] = e, x
                length[keep] += 1
                pos[x] = e
                deg[keep] += 1
                edge = e
            stamp[edge] += 1
            if merged > 0:
                if hsize == hw.shape[0]:
                    hsize = _compact_heap(hw, hk, he, hs, hsize, parent, alive, stamp, n)
                hw[hsize], hk[hsize] = merged, min(keep, x) * n + max(keep, x)
                he[hsize], hs[hsize] = edge, stamp[edge]
                _sift_up(hw, hk, he, hs, hsize)
                hsize += 1
        deg[gone] = 0
        length[gone] = 0
    roots = np.empty(n, np.int64)
    for i in range(n):
        roots[i] = _find(parent, i)
    return _first_occurrence(roots), compactions
