"""Kernighan-Lin style improvement in numpy: node-move passes alternated with cluster joins.

Sequences of single-node moves between clusters keeping the best prefix, alternated with joins of
clusters whose connecting weight is positive (the KLj scheme of Keuper et al. 2015). The
dependency-free fallback and the oracle of the compiled passes in :mod:`baselines.multicut.compiled`.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .gaec_numpy import gaec
from .problem import MulticutProblem, connected_relabel, energy, first_occurrence_ids


def _adjacency_csr(problem: MulticutProblem) -> sp.csr_matrix:
    n = problem.num_nodes
    e, w = problem.edges, problem.weights
    return sp.csr_matrix(
        (np.concatenate([w, w]), (np.concatenate([e[:, 0], e[:, 1]]), np.concatenate([e[:, 1], e[:, 0]]))),
        shape=(n, n),
    )


def _move_pass(adj: sp.csr_matrix, labels: np.ndarray, patience: int) -> tuple[np.ndarray, float]:
    """One Kernighan-Lin pass of single-node moves; returns (labels, energy decrease >= 0).

    Gains: with ``G[i, c] = sum_{j in c} w_ij``, moving i from a to b lowers the energy by
    ``G[i, b] - G[i, a]``; moving it to a new cluster by ``-G[i, a]``. Each node moves at most once
    per pass; the best move is taken even when it is negative, and the pass keeps the best prefix
    (it stops after ``patience`` moves without a new best).

    "Best" is each row's cached best move: after a move, the rows of the moved node's neighbours
    (and of the two clusters' members when a cluster's singleton status changes) are refreshed;
    the other rows keep their cached choice until they are next refreshed, so a change of the
    offered "new cluster" column or of the alone-in-its-cluster rule reaches them late. Measured
    against a reference that re-evaluates every row before each move: a different move sequence
    on 25 of 1,500 random problems (7 ending better, 4 worse, 14 equal) and on none of 82 real
    3-frame windows; the reported decrease is always the true one. The compiled port keeps this
    behaviour, so both give the same labels (and the reference scores stay fixed).
    """
    n = labels.size
    k = int(labels.max()) + 1 if n else 0
    spare = min(n, 64)  # empty clusters available for moves to a new cluster
    width = k + spare
    # G = adj @ onehot(labels), binned directly: each (i, c) sums w_ij in CSR order, as the sparse
    # product does, so the gains are bit-identical to it.
    rows_of = np.repeat(np.arange(n), np.diff(adj.indptr))
    gains = np.bincount(rows_of * width + labels[adj.indices], weights=adj.data,
                        minlength=n * width).reshape(n, width)
    labels = labels.copy()
    sizes = np.bincount(labels, minlength=width)
    empty = list(range(width - 1, k - 1, -1))
    indptr, indices, data = adj.indptr, adj.indices, adj.data

    # Column penalty: -inf for empty clusters except the one offered as "new cluster" (they are
    # all equal), 0 elsewhere; adding 0.0 leaves every gain bit-identical.
    penalty = np.zeros(width)

    def update_penalty() -> None:
        penalty[:] = np.where(sizes == 0, -np.inf, 0.0)
        if empty:
            penalty[empty[-1]] = 0.0

    def row_best(rows: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(best gain, target) of ``rows`` (None: every row) from the current gains."""
        if rows is None:
            rows = np.arange(n)
            block = gains + penalty  # one pass instead of a row gather and an in-place add
        else:
            block = gains[rows]
            block += penalty
        r = np.arange(rows.size)
        own_cluster = labels[rows]
        own = block[r, own_cluster]  # own cluster is never empty: penalty 0
        block[r, own_cluster] = -np.inf
        target = np.argmax(block, axis=1)
        best = block[r, target] - own
        # A node alone in its cluster gains nothing by moving to a new one.
        alone_new = (sizes[own_cluster] == 1) & (sizes[target] == 0)
        best[alone_new] = -np.inf
        return best, target

    def row_best_after_move(rows: np.ndarray, a: int, b: int, w_rows: np.ndarray) -> None:
        """row_best for rows whose gains changed only in columns a and b since their last exact
        evaluation, and whose penalty changed in at most ``max_log`` logged columns.

        Since that evaluation every column below the old target held a smaller value and every
        other column at most its value; so the new argmax is the old target unless a changed
        column reaches it (ties to the lower column, as argmax), and an exact re-evaluation is
        needed only when the old target itself dropped.
        """
        target = best_target[rows]
        lag = epoch - row_epoch[rows]
        full = (lag > max_log) | ((target == a) & (w_rows > 0)) | ((target == b) & (w_rows < 0))
        changed = [a, b]
        if (lag[~full] > 0).any():
            since = epoch - int(lag[~full].max())
            changed += log_cols[since:]
            dropped = [c for c, down in zip(log_cols[since:], log_down[since:]) if down]
            full |= np.isin(target, dropped) & (lag > 0)
        if full.any():
            exact = rows[full]
            best_gain[exact], best_target[exact] = row_best(exact)
            row_epoch[exact] = epoch
        rows, target = rows[~full], target[~full]
        if not rows.size:
            return
        row_epoch[rows] = epoch
        own_cluster = labels[rows]
        cols = np.concatenate([target[:, None], np.broadcast_to(np.array(changed), (rows.size, len(changed)))], axis=1)
        vals = gains[rows[:, None], cols] + penalty[cols]
        vals[cols == own_cluster[:, None]] = -np.inf
        top = vals.max(axis=1, keepdims=True)
        target = np.where(vals == top, cols, width).min(axis=1)
        best = (gains[rows, target] + penalty[target]) - (gains[rows, own_cluster] + penalty[own_cluster])
        best[(sizes[own_cluster] == 1) & (sizes[target] == 0)] = -np.inf
        best_gain[rows], best_target[rows] = best, target

    update_penalty()
    best_gain, best_target = row_best(None)
    # Rows evaluated exactly under the current penalty vector carry its epoch.
    epoch = 0
    row_epoch = np.zeros(n, dtype=np.int64)
    log_cols: list[int] = []  # column whose penalty changed at each epoch
    log_down: list[bool] = []  # ... and whether it went down (to -inf)
    max_log = 8
    edge_weight = np.zeros(n)  # weight of each node's edge to the node just moved (0: none)
    moved = np.zeros(n, dtype=bool)
    history: list[tuple[int, int, int]] = []
    total = 0.0
    best_total = 0.0
    best_len = 0
    while len(history) - best_len < patience:
        candidates = np.where(moved, -np.inf, best_gain)
        i = int(np.argmax(candidates))
        if not np.isfinite(candidates[i]):
            break
        a, b = int(labels[i]), int(best_target[i])
        total += float(candidates[i])
        history.append((i, a, b))
        moved[i] = True
        labels[i] = b
        sizes[a] -= 1
        sizes[b] += 1
        # The offered "new cluster" column changes when b was it (the next empty one is offered:
        # its penalty goes up) or when a empties (a is offered: the old offered one goes down).
        if sizes[b] == 1 and empty and empty[-1] == b:
            empty.pop()
            if empty:
                log_cols.append(empty[-1])
                log_down.append(False)
        if sizes[a] == 0:
            if empty:
                log_cols.append(empty[-1])
                log_down.append(True)
            empty.append(a)
        if len(log_cols) != epoch:
            update_penalty()
            epoch = len(log_cols)
        nbrs = indices[indptr[i] : indptr[i + 1]]
        w = data[indptr[i] : indptr[i + 1]]
        gains[nbrs, a] -= w
        gains[nbrs, b] += w
        if total > best_total + 1e-9:
            best_total, best_len = total, len(history)
        refresh = np.union1d(nbrs, [i])
        if sizes[a] == 1 or sizes[b] == 1:
            # Singleton status changed: the "alone" rule of members of a and b may flip.
            refresh = np.union1d(refresh, np.flatnonzero((labels == a) | (labels == b)))
        refresh = refresh[~moved[refresh]]
        if refresh.size:
            edge_weight[nbrs] = w
            row_best_after_move(refresh, a, b, edge_weight[refresh])
            edge_weight[nbrs] = 0.0
        if not empty:
            # A new empty column became the "new cluster" column for every row.
            rows = np.flatnonzero(~moved)
            best_gain[rows], best_target[rows] = row_best(rows)
            row_epoch[rows] = epoch
    for i, a, _ in reversed(history[best_len:]):
        labels[i] = a
    return labels, best_total


def _join_pass(problem: MulticutProblem, labels: np.ndarray) -> np.ndarray:
    """Join clusters greedily while some pair is connected by positive total weight (GAEC on clusters)."""
    k = int(labels.max()) + 1
    lu, lv = labels[problem.edges[:, 0]], labels[problem.edges[:, 1]]
    between = lu != lv
    cluster_problem = MulticutProblem.from_pairs(k, lu[between], lv[between], problem.weights[between])
    return gaec(cluster_problem)[labels]


def kernighan_lin(
    problem: MulticutProblem, labels: np.ndarray, *, max_outer: int = 20, patience: int = 16
) -> np.ndarray:
    """Improve ``labels`` by alternating node-move passes and cluster joins until neither helps.

    The energy never increases; the result is relabelled by connected components.
    """
    if problem.num_nodes == 0:
        return np.zeros(0, dtype=np.intp)
    adj = _adjacency_csr(problem)
    labels = connected_relabel(problem, labels)
    current = energy(problem, labels)
    for _ in range(max_outer):
        moved, _ = _move_pass(adj, labels, patience)
        moved = connected_relabel(problem, _join_pass(problem, first_occurrence_ids(moved)))
        new = energy(problem, moved)
        if new >= current - 1e-9:
            break
        labels, current = moved, new
    return labels
