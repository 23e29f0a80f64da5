"""Plain numpy twins of the shield's kernels (``kernels.py``).

Each is the obviously correct version of what a kernel computes; the tests compare the
two, and the latency benchmark times :func:`hits` as the numpy linear scan.
"""

from __future__ import annotations

import numpy as np


def hits(
    lo: np.ndarray, hi: np.ndarray, labels: np.ndarray, n_labels: int, x: np.ndarray
) -> np.ndarray:
    """(n_labels,) or (B, n_labels) bool: True where some box with that label contains x.

    The answer of the tree queries ``_mark_one`` / ``_mark_batch`` (with ``value`` True) and
    of the compiled scan ``_scan_one``, by testing every box ``lo <= x <= hi``.
    """
    x = np.asarray(x, dtype=np.float64)
    single = x.ndim == 1
    xs = np.atleast_2d(x)
    inside = ((xs[:, None, :] >= lo[None]) & (xs[:, None, :] <= hi[None])).all(axis=2)
    out = np.zeros((xs.shape[0], n_labels), dtype=bool)
    rows, boxes = np.nonzero(inside)
    out[rows, labels[boxes]] = True
    return out[0] if single else out


def select(values: np.ndarray, k: int, target: int) -> float:
    """The ``target``-th smallest of ``values[:k]`` (what ``_select`` returns)."""
    return float(np.sort(values[:k])[target])
