"""Row means that do not drift below their smallest value: the person score of the MOTA sweep.

``np.nansum(x) / count`` of fifteen 0.3s is 0.29999999999999993, so a person whose every joint
scores 0.3 failed ``score >= 0.30``. The mean here sums each row with error-free transformations
(Knuth's TwoSum, vectorised over rows, one step per column): the rounding errors of the running
sum are kept and added back, so the sum is ``math.fsum``'s correctly rounded one unless those
few errors themselves round (a relative 1e-32 effect; tests/test_person_score.py compares with
``math.fsum`` row by row). The quotient by the count is clipped into the row's [min, max], where
a true mean always lies: a row of equal values has exactly that value.
"""

from __future__ import annotations

import numpy as np


def nan_row_mean(values: np.ndarray) -> np.ndarray:
    """Mean of the non-NaN entries of each row of a 2-D array; NaN for rows with none."""
    values = np.asarray(values, dtype=np.float64)
    given = ~np.isnan(values)
    counts = given.sum(axis=1)
    x = np.where(given, values, 0.0)
    total = np.zeros(x.shape[0])
    error = np.zeros(x.shape[0])
    for column in x.T:  # a loop over the (few) columns; every step is vectorised over the rows
        s = total + column
        bp = s - total
        error += (total - (s - bp)) + (column - bp)  # TwoSum: the exact rounding error of s
        total = s
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (total + error) / counts
        low = np.where(given, values, np.inf).min(axis=1, initial=np.inf)
        high = np.where(given, values, -np.inf).max(axis=1, initial=-np.inf)
    return np.where(counts > 0, np.clip(mean, low, high), np.nan)
