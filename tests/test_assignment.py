"""``evaluator.metrics.assignment`` is SciPy's solver, loaded without ``scipy.optimize`` (issue 16.4)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from evaluator.metrics import assignment

ROOT = Path(__file__).resolve().parent.parent


def matrices():
    rng = np.random.default_rng(0)
    for shape in [(0, 0), (0, 3), (1, 1), (3, 3), (4, 7), (7, 4), (12, 12)]:
        yield rng.random(shape)
        yield rng.integers(0, 3, shape).astype(float)  # many ties: the tie-break must agree too



@pytest.mark.parametrize("maximize", [False, True])
def test_same_assignments_as_scipy_optimize(maximize):
    regular = assignment.solver(direct=False)
    forbidden = -np.inf if maximize else np.inf
    for cost in [*matrices(), np.array([[1.0, forbidden], [forbidden, 2.0]])]:
        rows, cols = assignment.linear_sum_assignment(cost, maximize=maximize)
        expected_rows, expected_cols = regular(cost, maximize=maximize)
        np.testing.assert_array_equal(rows, expected_rows)
        np.testing.assert_array_equal(cols, expected_cols)
        assert rows.dtype == expected_rows.dtype and cols.dtype == expected_cols.dtype


def test_same_error_on_an_infeasible_matrix():
    cost = np.array([[np.inf, np.inf], [1.0, 2.0]])
    with pytest.raises(ValueError) as direct:
        assignment.linear_sum_assignment(cost)
    with pytest.raises(ValueError) as regular:
        assignment.solver(direct=False)(cost)
    assert str(direct.value) == str(regular.value)


def test_a_fresh_process_solves_without_importing_scipy_optimize():
    code = (
        "import sys, numpy as np\n"
        "from evaluator.metrics.assignment import linear_sum_assignment\n"
        "print(linear_sum_assignment(np.array([[2.0, 1.0], [1.0, 2.0]]))[1].tolist(),\n"
        "      'scipy.optimize' in sys.modules, 'scipy' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert done.stdout.split() == ["[1,", "0]", "False", "False"]
