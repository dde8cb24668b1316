"""The numba Kernighan-Lin kernels of :mod:`baselines.multicut.compiled` (node-move pass with the
best prefix, cluster join pass); a port of :mod:`baselines.multicut.kl_numpy`, its test oracle."""

from __future__ import annotations

import numpy as np

from ..jit import jit
from .numba_gaec import _gaec_labels

# --------------------------------------------------------------------------- Kernighan-Lin


@jit
def _adjacency(n, eu, ev, ew):
    """Symmetric CSR with ascending columns per row (scipy's canonical order, so the same sums)."""
    indptr = np.zeros(n + 1, np.int64)
    for e in range(eu.shape[0]):
        indptr[eu[e] + 1] += 1
        indptr[ev[e] + 1] += 1
    for a in range(n):
        indptr[a + 1] += indptr[a]
    fill = indptr[:-1].copy()
    indices = np.empty(indptr[n], np.int64)
    data = np.empty(indptr[n], np.float64)
    # Lower neighbours first, then higher ones: rows come out sorted when the edges are sorted
    # by (u, v), as from_pairs makes them; other rows are sorted below.
    for e in range(eu.shape[0]):
        b = ev[e]
        indices[fill[b]], data[fill[b]] = eu[e], ew[e]
        fill[b] += 1
    for e in range(eu.shape[0]):
        a = eu[e]
        indices[fill[a]], data[fill[a]] = ev[e], ew[e]
        fill[a] += 1
    for a in range(n):
        lo, hi = indptr[a], indptr[a + 1]
        ordered = True
        for p in range(lo + 1, hi):
            if indices[p - 1] > indices[p]:
                ordered = False
                break
        if not ordered:
            order = np.argsort(indices[lo:hi])
            indices[lo:hi] = indices[lo:hi][order]
            data[lo:hi] = data[lo:hi][order]
    return indptr, indices, data


@jit
def _cut_mask(eu, ev, labels):
    cut = np.empty(eu.shape[0], np.bool_)
    for e in range(eu.shape[0]):
        cut[e] = labels[eu[e]] != labels[ev[e]]
    return cut


@jit(inline="always")
def _update_penalty(penalty, sizes, empty, num_empty):
    for c in range(penalty.shape[0]):
        penalty[c] = -np.inf if sizes[c] == 0 else 0.0
    if num_empty > 0:
        penalty[empty[num_empty - 1]] = 0.0


@jit(inline="always")
def _row_best(gains, penalty, labels, labels0, sizes, indptr, indices, seen, r):
    """(best gain, target) of row r from the current gains (``row_best`` of one row).

    Only the columns of r's neighbours' labels at the start of the pass and now can hold a
    nonzero gain (each node moves at most once per pass); every other column holds exactly 0.0,
    so its value is ``penalty[c]`` and the lowest such finite column stands for all of them. The
    result equals the argmax over the whole row with ties to the lowest column.
    """
    width = penalty.shape[0]
    own = labels[r]
    own_value = gains[r, own] + penalty[own]
    top = -np.inf
    top_c = width
    tag = seen[width] + 1  # seen[width] counts the evaluations: a fresh tag per evaluation
    seen[width] = tag
    for p in range(indptr[r], indptr[r + 1]):
        j = indices[p]
        c = labels0[j]
        for _ in range(2):
            if seen[c] != tag:
                seen[c] = tag
                if c != own:
                    value = gains[r, c] + penalty[c]
                    if value > top or (value == top and c < top_c):
                        top, top_c = value, c
            if labels[j] == c:
                break  # j has not moved: one column
            c = labels[j]
    # Lowest untouched column other than own with a finite penalty (value 0.0).
    for c in range(width if top <= 0.0 else 0):
        if c == top_c and top == 0.0:
            break  # a later column of value 0.0 loses the tie
        if c != own and seen[c] != tag and penalty[c] == 0.0:
            if top < 0.0 or (top == 0.0 and c < top_c):
                top, top_c = 0.0, c
            break
    if top == -np.inf:
        top_c = 0  # argmax of an all -inf row
    best = top - own_value
    if sizes[own] == 1 and sizes[top_c] == 0:
        best = -np.inf  # alone in its cluster: a new cluster gains nothing
    return best, top_c


@jit
def _clear_gains(indptr, indices, gains, dirty0, dirty1):
    """Zero the cells a move pass wrote: (r, dirty0[j]) and (r, dirty1[j]) for the neighbours j of r."""
    for r in range(indptr.shape[0] - 1):
        for p in range(indptr[r], indptr[r + 1]):
            j = indices[p]
            gains[r, dirty0[j]] = 0.0
            gains[r, dirty1[j]] = 0.0


@jit
def _move_pass(indptr, indices, data, labels_in, patience, gains, dirty0, dirty1):
    """Port of ``kl_numpy._move_pass`` (same arithmetic, same incremental bookkeeping).

    Returns (labels, energy decrease, labels before the best-prefix revert). ``gains`` is an
    (n, >= width) buffer that is zero except for the cells an earlier pass with labels ``dirty0``
    at its start and ``dirty1`` before its revert wrote (both empty: all zero); each row is cleared
    right before it is binned, while it is in cache. A pass writes only the cells of a row's
    neighbours' columns (see :func:`_row_best`); :func:`_clear_gains` clears them.
    """
    n = labels_in.shape[0]
    k = labels_in.max() + 1
    spare = min(n, 64)
    width = k + spare
    labels = labels_in.copy()
    labels0 = labels_in
    seen = np.zeros(width + 1, np.int64)
    sizes = np.zeros(width, np.int64)
    for i in range(n):
        sizes[labels[i]] += 1
    empty = np.empty(width + n + 1, np.int64)  # stack; the last entry is the offered new cluster
    num_empty = 0
    for c in range(width - 1, k - 1, -1):
        empty[num_empty] = c
        num_empty += 1
    penalty = np.zeros(width)
    _update_penalty(penalty, sizes, empty, num_empty)
    best_gain = np.empty(n)
    best_target = np.empty(n, np.int64)
    dirty = dirty0.shape[0] > 0
    for r in range(n):
        # Clear the earlier pass's cells of the row, bin the row's gains (CSR order, as
        # np.bincount) and evaluate it, all while the row is in cache.
        if dirty:
            for p in range(indptr[r], indptr[r + 1]):
                j = indices[p]
                gains[r, dirty0[j]] = 0.0
                gains[r, dirty1[j]] = 0.0
        for p in range(indptr[r], indptr[r + 1]):
            gains[r, labels[indices[p]]] += data[p]
        best_gain[r], best_target[r] = _row_best(gains, penalty, labels, labels0, sizes, indptr, indices, seen, r)
    epoch = 0
    row_epoch = np.zeros(n, np.int64)
    log_cols = np.empty(2 * n + 2, np.int64)
    log_down = np.zeros(2 * n + 2, np.bool_)
    num_log = 0
    max_log = 8
    edge_weight = np.zeros(n)
    moved = np.zeros(n, np.bool_)
    hist_i = np.empty(n, np.int64)
    hist_a = np.empty(n, np.int64)
    num_hist = 0
    total = 0.0
    best_total = 0.0
    best_len = 0
    mark = np.zeros(n, np.bool_)
    refresh = np.empty(n, np.int64)
    full = np.zeros(n, np.bool_)
    changed = np.empty(2 * n + 4, np.int64)
    while num_hist - best_len < patience:
        i = 0
        top = -np.inf if moved[0] else best_gain[0]
        for r in range(1, n):
            value = -np.inf if moved[r] else best_gain[r]
            if value > top:
                top, i = value, r
        if not np.isfinite(top):
            break
        a, b = labels[i], best_target[i]
        total += top
        hist_i[num_hist], hist_a[num_hist] = i, a
        num_hist += 1
        moved[i] = True
        labels[i] = b
        sizes[a] -= 1
        sizes[b] += 1
        if sizes[b] == 1 and num_empty > 0 and empty[num_empty - 1] == b:
            num_empty -= 1
            if num_empty > 0:
                log_cols[num_log], log_down[num_log] = empty[num_empty - 1], False
                num_log += 1
        if sizes[a] == 0:
            if num_empty > 0:
                log_cols[num_log], log_down[num_log] = empty[num_empty - 1], True
                num_log += 1
            empty[num_empty] = a
            num_empty += 1
        if num_log != epoch:
            _update_penalty(penalty, sizes, empty, num_empty)
            epoch = num_log
        lo, hi = indptr[i], indptr[i + 1]
        for p in range(lo, hi):
            gains[indices[p], a] -= data[p]
        for p in range(lo, hi):
            gains[indices[p], b] += data[p]
        if total > best_total + 1e-9:
            best_total, best_len = total, num_hist
        # Rows to refresh: neighbours, i, and members of a and b when a singleton status changed.
        nr = 0
        for p in range(lo, hi):
            x = indices[p]
            if not mark[x]:
                mark[x] = True
                refresh[nr] = x
                nr += 1
        if not mark[i]:
            mark[i] = True
            refresh[nr] = i
            nr += 1
        if sizes[a] == 1 or sizes[b] == 1:
            for r in range(n):
                if (labels[r] == a or labels[r] == b) and not mark[r]:
                    mark[r] = True
                    refresh[nr] = r
                    nr += 1
        kept = 0
        for t in range(nr):
            r = refresh[t]
            mark[r] = False
            if not moved[r]:
                refresh[kept] = r
                kept += 1
        nr = kept
        if nr > 0:
            for p in range(lo, hi):
                edge_weight[indices[p]] = data[p]
            # row_best_after_move
            any_lag = False
            max_lag = 0
            for t in range(nr):
                r = refresh[t]
                target = best_target[r]
                lag = epoch - row_epoch[r]
                w_row = edge_weight[r]
                full[t] = lag > max_log or (target == a and w_row > 0) or (target == b and w_row < 0)
                if not full[t] and lag > 0:
                    any_lag = True
                    max_lag = max(max_lag, lag)
            changed[0], changed[1] = a, b
            num_changed = 2
            if any_lag:
                since = epoch - max_lag
                for j in range(since, num_log):
                    changed[num_changed] = log_cols[j]
                    num_changed += 1
                for t in range(nr):
                    r = refresh[t]
                    if full[t] or epoch - row_epoch[r] <= 0:
                        continue
                    target = best_target[r]
                    for j in range(since, num_log):
                        if log_down[j] and log_cols[j] == target:
                            full[t] = True
                            break
            for t in range(nr):
                r = refresh[t]
                if full[t]:
                    best_gain[r], best_target[r] = _row_best(gains, penalty, labels, labels0, sizes, indptr, indices, seen, r)
                    row_epoch[r] = epoch
                    continue
                row_epoch[r] = epoch
                own = labels[r]
                target = best_target[r]
                first = -np.inf if target == own else gains[r, target] + penalty[target]
                top_r = first
                for j in range(num_changed):
                    c = changed[j]
                    value = -np.inf if c == own else gains[r, c] + penalty[c]
                    if value > top_r:
                        top_r = value
                new_target = target if first == top_r else width
                for j in range(num_changed):
                    c = changed[j]
                    value = -np.inf if c == own else gains[r, c] + penalty[c]
                    if value == top_r and c < new_target:
                        new_target = c
                best = (gains[r, new_target] + penalty[new_target]) - (gains[r, own] + penalty[own])
                if sizes[own] == 1 and sizes[new_target] == 0:
                    best = -np.inf
                best_gain[r], best_target[r] = best, new_target
            for p in range(lo, hi):
                edge_weight[indices[p]] = 0.0
        if num_empty == 0:
            # A new empty column became the "new cluster" column for every row.
            for r in range(n):
                if not moved[r]:
                    best_gain[r], best_target[r] = _row_best(gains, penalty, labels, labels0, sizes, indptr, indices, seen, r)
                    row_epoch[r] = epoch
    written = labels.copy()
    for t in range(num_hist - 1, best_len - 1, -1):
        labels[hist_i[t]] = hist_a[t]
    return labels, best_total, written


@jit
def _join_pass(eu, ev, ew, labels):
    """GAEC on the cluster graph (parallel edges summed in edge order, as ``from_pairs``)."""
    k = labels.max() + 1
    # Counting sort of the between-cluster edges by their smaller cluster, stable (edge order
    # within a bucket), writing (larger cluster, weight) straight into bucket order.
    head = np.zeros(k + 1, np.int64)
    for e in range(eu.shape[0]):
        lu, lv = labels[eu[e]], labels[ev[e]]
        if lu != lv:
            head[min(lu, lv) + 1] += 1
    for c in range(k):
        head[c + 1] += head[c]
    m = head[k]
    slot = head[:-1].copy()
    bucket_hi = np.empty(m, np.int64)
    bucket_w = np.empty(m, np.float64)
    for e in range(eu.shape[0]):
        lu, lv = labels[eu[e]], labels[ev[e]]
        if lu != lv:
            lo = min(lu, lv)
            t = slot[lo]
            bucket_hi[t], bucket_w[t] = max(lu, lv), ew[e]
            slot[lo] += 1
    # One accumulator row per smaller cluster: each pair's sum starts at 0.0 and adds its edges
    # in edge order, as np.bincount does.
    acc = np.zeros(k)
    seen = np.full(k, -1, np.int64)
    touched = np.empty(k, np.int64)
    cu = np.empty(m, np.int64)
    cv = np.empty(m, np.int64)
    cw = np.empty(m, np.float64)
    num = 0
    for c in range(k):
        nt = 0
        for t in range(head[c], head[c + 1]):
            h = bucket_hi[t]
            if seen[h] != c:
                seen[h] = c
                acc[h] = 0.0
                touched[nt] = h
                nt += 1
            acc[h] += bucket_w[t]
        for j in range(nt):
            cu[num], cv[num], cw[num] = c, touched[j], acc[touched[j]]
            num += 1
    cluster = _gaec_labels(k, cu[:num], cv[:num], cw[:num])
    out = np.empty(labels.shape[0], np.int64)
    for i in range(labels.shape[0]):
        out[i] = cluster[labels[i]]
    return out
