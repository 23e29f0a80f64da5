"""Shared fixtures. ``../shared`` (beside the repo) holds the known-answer benchmarks."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


def require_shared(*parts: str) -> Path:
    """Path under ../shared; skips where it is absent, but fails under CI (CI must have it)."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        message = f"{path} is absent: the known-answer data lives in ../shared beside the repo"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    return path


@pytest.fixture
def shared_dir() -> Path:
    return require_shared()
