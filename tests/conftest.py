"""Shared fixtures. ``../shared`` (beside the repo) holds the known-answer benchmarks."""

from __future__ import annotations

import os
import signal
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


@pytest.fixture
def deadline():
    """Fail a test that blocks (reading a FIFO, say) for over 20 s instead of hanging."""

    def expired(signum, frame):
        raise TimeoutError("blocked for 20 s")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(20)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)
