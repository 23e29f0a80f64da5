"""BLAS's own thread count during a check.

The engine runs its own threads (``Bounder(jobs=...)``), each with a single-threaded BLAS,
and runs the rest of a check with a single-threaded BLAS too: its GEMMs are small, and
OpenBLAS's threads on top of the engine's (or of other work on a shared machine) made them
slower, not faster (a float64 screen of 514 points through ACAS Xu: 2 ms on one thread,
4-19 ms with two on a busy 2-core machine). numpy's OpenBLAS (pthreads) applies the
"per-thread" count to the whole process, so :func:`single_threaded` blocks are counted:
the first one in sets one thread, the last one out restores the count it found, however
the blocks of different threads overlap. While any check runs, other BLAS work in the
process runs on one thread too.
"""

from __future__ import annotations

import ctypes
import glob
import os
import threading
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


_lock = threading.Lock()
_depth = 0
_saved: int | None = None


@contextmanager
def single_threaded() -> Iterator[None]:
    """BLAS on one thread inside the block; the count found restored when the last block
    open in the process closes."""
    global _depth, _saved
    with _lock:
        previous = set_threads(1)  # each thread's own too, where the count is per thread
        if _depth == 0:
            _saved = previous
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0 and _saved is not None and _saved > 0:
                set_threads(_saved)
