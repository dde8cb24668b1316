"""``linear_sum_assignment`` -- SciPy's own, without importing ``scipy.optimize``.

Importing ``scipy.optimize`` costs ~0.6 s CPU (its ``__init__`` pulls in linalg, sparse and the
whole linprog/minimize machinery), most of a small evaluation's time, for one function that
lives in a self-contained compiled module, ``scipy/optimize/_lsap``. That module is loaded here
from SciPy's installed files on the first call, without running the package's ``__init__``: the
same compiled solver, so the same assignments, ties included. Should SciPy's layout ever differ
(or the module be already imported), the regular import is used instead.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

_MODULE = "scipy.optimize._lsap"
_solver: Callable | None = None


def _load_compiled_solver() -> Callable | None:
    """SciPy's compiled ``_lsap.linear_sum_assignment``, loaded from its file (None if not found)."""
    spec = importlib.util.find_spec("scipy")  # finds the package without importing it
    if spec is None or not spec.submodule_search_locations:
        return None
    for folder in spec.submodule_search_locations:
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            path = Path(folder) / "optimize" / f"_lsap{suffix}"
            if path.is_file():
                module_spec = importlib.util.spec_from_file_location(_MODULE, path)
                if module_spec is None or module_spec.loader is None:
                    return None
                module = importlib.util.module_from_spec(module_spec)
                module_spec.loader.exec_module(module)
                return getattr(module, "linear_sum_assignment", None)
    return None


def solver(*, direct: bool = True) -> Callable:
    """The solver function (``direct=False``: always by the regular ``scipy.optimize`` import)."""
    global _solver
    if _solver is not None and direct:
        return _solver
    found: Callable | None = None
    if direct and _MODULE not in sys.modules:
        try:
            found = _load_compiled_solver()
        except (ImportError, OSError):
            found = None
    if found is None:
        from scipy.optimize import linear_sum_assignment as regular

        found = regular
    if direct:
        _solver = found
    return found


def linear_sum_assignment(cost: np.ndarray, maximize: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """:func:`scipy.optimize.linear_sum_assignment` (rows, columns of the optimal assignment)."""
    return solver()(cost, maximize=maximize)
