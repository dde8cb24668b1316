"""Shared fixtures. Test data (conformance cases, the CMU clip) lives in ``tests/data`` (see its README)."""

from __future__ import annotations

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
DATA_ROOT = REPO_ROOT / "tests" / "data"


def data_path(*parts: str) -> Path:
    """Path inside ``tests/data``. The data is part of the repository, so a missing path is an error."""
    path = DATA_ROOT.joinpath(*parts)
    if not path.exists():
        raise FileNotFoundError(f"test data missing from the repository: {path}")
    return path
