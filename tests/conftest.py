"""Shared fixtures. Test data (conformance cases, the CMU clip) lives in ``tests/data`` (see its README)."""

from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
DATA_ROOT = REPO_ROOT / "tests" / "data"

# numba's compile cache (``cache=True``) lives beside the sources by default, where a fresh clone
# starts cold; a directory under .venv keeps it across runs (a cold compile of the multicut
# kernels takes about a minute). Set before any test module imports numba, which reads it on
# import; inherited by the server and worker subprocesses. scripts/test sets the same directory.
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO_ROOT / ".venv" / "numba-cache"))


def data_path(*parts: str) -> Path:
    """Path inside ``tests/data``. The data is part of the repository, so a missing path is an error."""
    path = DATA_ROOT.joinpath(*parts)
    if not path.exists():
        raise FileNotFoundError(f"test data missing from the repository: {path}")
    return path
