"""Bootstrap resampling over sequences: seeded multiplicities, percentile intervals, and the
interval of any statistic of additive per-sequence statistics (see :mod:`.bootstrap`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

DEFAULT_RESAMPLES = 1000
DEFAULT_LEVEL = 0.95


def resample_weights(num_sequences: int, n: int = DEFAULT_RESAMPLES, seed: int = 0) -> np.ndarray:
    """(n, S) float64 multiplicities w_s of n bootstrap resamples of S sequences (sum_s w_s = S).

    >>> w = resample_weights(3, n=4, seed=0)
    >>> w.shape, w.sum(axis=1).tolist()
    ((4, 3), [3.0, 3.0, 3.0, 3.0])
    """
    if num_sequences <= 0:
        return np.zeros((n, 0))
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, num_sequences, size=(n, num_sequences))
    flat = picks + (np.arange(n) * num_sequences)[:, None]
    return np.bincount(flat.ravel(), minlength=n * num_sequences).reshape(n, num_sequences).astype(np.float64)


def percentile_interval(values: np.ndarray, level: float = DEFAULT_LEVEL) -> tuple[float, float]:
    """(low, high) quantiles (1 - level) / 2 and (1 + level) / 2 of the finite values; NaN if none.

    >>> import numpy as np
    >>> percentile_interval(np.array([np.nan, 0.0, 1.0, 2.0, 3.0, 4.0]), level=0.5)
    (1.0, 3.0)
    """
    finite = np.asarray(values, dtype=np.float64)
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        return float("nan"), float("nan")
    low, high = np.quantile(finite, [(1 - level) / 2, (1 + level) / 2])
    return float(low), float(high)


def bootstrap_ci(
    per_sequence_stats: np.ndarray,
    statistic_fn: Callable[[np.ndarray], np.ndarray],
    n: int = DEFAULT_RESAMPLES,
    seed: int = 0,
    level: float = DEFAULT_LEVEL,
) -> tuple[float, float]:
    """Interval of any statistic of additive per-sequence statistics.

    ``per_sequence_stats`` is (S, ...); ``statistic_fn`` maps summed statistics (n, ...) to (n,)
    values (it must be vectorised over the first axis). A resample's statistics are the weighted
    sums sum_s w_s x_s; the interval is ``percentile_interval`` of the n statistics.

    >>> import numpy as np  # per-sequence (hits, trials); the statistic is the pooled hit rate
    >>> stats = np.array([[8.0, 10.0], [5.0, 10.0], [9.0, 10.0]])
    >>> low, high = bootstrap_ci(stats, lambda s: s[:, 0] / s[:, 1], n=200, seed=0)
    >>> 0.5 <= low <= 22 / 30 <= high <= 0.9
    True
    """
    stats = np.asarray(per_sequence_stats, dtype=np.float64)
    weights = resample_weights(stats.shape[0], n, seed)
    width = int(np.prod(stats.shape[1:]))
    sums = (weights @ stats.reshape(stats.shape[0], width)).reshape((n,) + stats.shape[1:])
    return percentile_interval(statistic_fn(sums), level)
