"""Shared fixtures. ``../shared`` (read-only reference material) is reached only via ``shared_path``."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent


def shared_path(*parts: str) -> Path:
    """Path inside ``../shared`` next to the repository; tests skip when it is absent."""
    path = REPO_ROOT.parent.joinpath("shared", *parts)
    if not path.exists():
        pytest.skip(f"shared material not available: {path}")
    return path
