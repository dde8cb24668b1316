"""GAEC and Kernighan-Lin compiled with numba: bit-identical labels to the numpy implementation.

Both are ports of :mod:`baselines.multicut.gaec_numpy` and :mod:`baselines.multicut.kl_numpy`
that do the same floating-point operations in the same order, so the labels are identical (tested
against the numpy oracle):

* GAEC contracts the current positive edge of largest weight, ties to the smaller (u, v), the node
  with more neighbours keeps its id, and sums ``w(keep, x) + w(gone, x)`` exactly like the dict
  version; only the bookkeeping differs (edge records referenced from lazily cleaned adjacency
  lists, stamps for stale heap entries, a binary heap over (w, u, v) instead of heapq). Which edge
  is contracted next does not depend on the heap's internals.
* The move pass is a line-by-line port of ``_move_pass``: the same gain matrix binned in CSR order
  (columns ascending per row, as scipy's canonical CSR), the same incremental row updates with
  the penalty log, the same argmax ties (lowest column / lowest node), patience and best prefix;
  an exact row evaluation visits only the columns of the row's neighbours (every other gain is
  exactly 0.0) instead of the whole row.
* The join pass bins cluster pairs in edge order (a stable counting sort, so each parallel sum adds
  in input order as ``np.bincount`` does) and runs the compiled GAEC on the cluster graph.
* The outer loop stays in Python and the stop test sums the cut weights with numpy (the same
  array and summation as :func:`~baselines.multicut.problem.energy`), so it decides exactly as the
  numpy loop does.

:func:`available` is False when numba cannot be imported; :func:`baselines.multicut.solve` then
falls back to the numpy solver (same labels, slower). The kernels live in
:mod:`baselines.multicut.numba_kernels`, imported on first use.
"""

from __future__ import annotations

import threading

import numpy as np

from .problem import MulticutProblem

_kernels = None


def available() -> bool:
    """True when the numba kernels import (numba installed and working)."""
    try:
        _k()
    except ImportError:
        return False
    return True


def _k():
    global _kernels
    if _kernels is None:
        from . import numba_kernels

        _kernels = numba_kernels
    return _kernels


def _arrays(problem: MulticutProblem):
    e = problem.edges
    return (np.ascontiguousarray(e[:, 0], dtype=np.int64), np.ascontiguousarray(e[:, 1], dtype=np.int64),
            np.ascontiguousarray(problem.weights, dtype=np.float64))


def gaec(problem: MulticutProblem) -> np.ndarray:
    """Compiled GAEC; the same labels as :func:`baselines.multicut.gaec_numpy.gaec`."""
    eu, ev, ew = _arrays(problem)
    return _k()._gaec_labels(problem.num_nodes, eu, ev, ew).astype(np.intp)


def _energy(problem: MulticutProblem, eu, ev, labels) -> float:
    """:func:`energy` with the cut mask compiled; the same numpy sum over the same array."""
    return float(problem.weights[_k()._cut_mask(eu, ev, labels)].sum())


_buffers = threading.local()


def _take_gain_buffer(n: int, width: int) -> np.ndarray:
    """An all-zero (n, >= width) block of this thread's reusable gain buffer.

    Kernighan-Lin leaves the buffer all zero again (it clears exactly the cells its passes wrote),
    so it is reused from window to window instead of faulting in fresh pages (about 40 MB on the
    largest `small` windows). It is handed back with :func:`_return_gain_buffer` only after a
    successful run; an exception drops it.
    """
    buf = getattr(_buffers, "gains", None)
    _buffers.gains = None
    if buf is None or buf.shape[0] < n or buf.shape[1] < width:
        rows = max(n, buf.shape[0] if buf is not None else 0)
        cols = max(width + 64, buf.shape[1] if buf is not None else 0)
        buf = np.zeros((rows, cols))
    return buf


def _return_gain_buffer(buf: np.ndarray) -> None:
    _buffers.gains = buf


_CLEAN = np.zeros(0, dtype=np.int64)


def kernighan_lin(
    problem: MulticutProblem, labels: np.ndarray, *, max_outer: int = 20, patience: int = 16
) -> np.ndarray:
    """Compiled Kernighan-Lin; the same labels as :func:`baselines.multicut.kl_numpy.kernighan_lin`."""
    n = problem.num_nodes
    if n == 0:
        return np.zeros(0, dtype=np.intp)
    k = _k()
    eu, ev, ew = _arrays(problem)
    indptr, indices, data = k._adjacency(n, eu, ev, ew)
    labels = k._connected_relabel(n, eu, ev, np.ascontiguousarray(labels, dtype=np.int64))
    current = _energy(problem, eu, ev, labels)
    buf = None
    dirty0 = dirty1 = _CLEAN  # labels of the last pass: its cells are cleared by the next one
    for _ in range(max_outer):
        width = int(labels.max()) + 1 + min(n, 64)
        if buf is None or buf.shape[1] < width:
            if buf is not None:
                k._clear_gains(indptr, indices, buf[:n], dirty0, dirty1)
                _return_gain_buffer(buf)
                dirty0 = dirty1 = _CLEAN
            buf = _take_gain_buffer(n, width)
        moved, _, written = k._move_pass(indptr, indices, data, labels, patience, buf[:n], dirty0, dirty1)
        dirty0, dirty1 = labels, written
        moved = k._connected_relabel(n, eu, ev, k._join_pass(eu, ev, ew, k._first_occurrence(moved)))
        new = _energy(problem, eu, ev, moved)  # numpy's summation: the stop test decides as numpy's
        if new >= current - 1e-9:
            break
        labels, current = moved, new
    if buf is not None:
        k._clear_gains(indptr, indices, buf[:n], dirty0, dirty1)
        _return_gain_buffer(buf)
    return labels.astype(np.intp)


def move_pass(problem: MulticutProblem, labels: np.ndarray, patience: int = 16) -> tuple[np.ndarray, float]:
    """One compiled move pass (for tests against ``kl_numpy._move_pass``); checks the buffer is left clean."""
    eu, ev, ew = _arrays(problem)
    n = problem.num_nodes
    k = _k()
    indptr, indices, data = k._adjacency(n, eu, ev, ew)
    labels = np.ascontiguousarray(labels, dtype=np.int64)
    gains = np.zeros((n, int(labels.max()) + 1 + min(n, 64)))
    moved, total, written = k._move_pass(indptr, indices, data, labels, patience, gains, _CLEAN, _CLEAN)
    k._clear_gains(indptr, indices, gains, labels, written)
    assert not gains.any(), "the move pass wrote cells outside its neighbours' columns"
    return moved.astype(np.intp), total
