"""``linear_sum_assignment``, imported from SciPy on first use.

Importing ``scipy.optimize`` costs ~0.7 s CPU (it pulls in linalg, sparse and the linprog
machinery), most of a small evaluation's time; many runs never need an assignment (no
conflicting pairs, or --basic on data without them), so the import waits for the first call.
"""

from __future__ import annotations

import numpy as np


def linear_sum_assignment(cost: np.ndarray, maximize: bool = False) -> tuple[np.ndarray, np.ndarray]:
    from scipy.optimize import linear_sum_assignment as solve

    return solve(cost, maximize=maximize)
