"""The single-threaded BLAS blocks a check runs in (ivspec/engine/blas.py)."""

from __future__ import annotations

import threading

import pytest

from ivspec.engine import blas


def _count() -> int:
    previous = blas.set_threads(1)
    blas.set_threads(previous)
    return previous


def test_overlapping_blocks_restore_the_count_found():
    if blas._openblas() is None:
        pytest.skip("numpy's BLAS offers no thread count to set")
    found = blas.set_threads(2)
    try:
        inside, release = threading.Event(), threading.Event()

        def worker():
            with blas.single_threaded():
                inside.set()
                release.wait(10)

        t = threading.Thread(target=worker)
        with blas.single_threaded():  # this thread's block opens first, closes first
            t.start()
            inside.wait(10)
            assert _count() == 1
        assert _count() == 1  # the worker's block is still open
        release.set()
        t.join(10)
        assert _count() == 2  # the last block out restored what the first one found
    finally:
        blas.set_threads(found)
