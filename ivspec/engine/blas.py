"""BLAS's own thread count, per calling thread.

The engine runs its own threads (``Bounder(jobs=...)``), each with a single-threaded BLAS,
and runs the rest of a check with a single-threaded BLAS too: its GEMMs are small, and
OpenBLAS's threads on top of the engine's (or of other work on a shared machine) made them
slower, not faster (a float64 screen of 514 points through ACAS Xu: 2 ms on one thread,
4-19 ms with two on a busy 2-core machine).
"""

from __future__ import annotations

import ctypes
import glob
import os
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache

import numpy as np


@lru_cache(maxsize=1)
def _openblas():
    """numpy's OpenBLAS, if it offers a per-thread thread count (OpenBLAS >= 0.3.27)."""
    libs = os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs")
    for path in sorted(glob.glob(os.path.join(libs, "libscipy_openblas*"))):
        try:
            lib = ctypes.CDLL(path)
            fn = lib.openblas_set_num_threads_local
        except (OSError, AttributeError):
            continue
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_int]
        return fn
    return None


def set_threads(n: int) -> int | None:
    """Set this thread's BLAS thread count; returns the previous one (None if unknown)."""
    fn = _openblas()
    return None if fn is None else int(fn(n))


@contextmanager
def single_threaded() -> Iterator[None]:
    """This thread's BLAS on one thread inside the block, as it was after it."""
    previous = set_threads(1)
    try:
        yield
    finally:
        if previous is not None and previous > 0:
            set_threads(previous)
