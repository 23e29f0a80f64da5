"""Plain numpy twins of the shield's kernels (``kernels.py``).

Each is the obviously correct version of what a kernel computes; the tests compare the
two, and the latency benchmark times :func:`hits` as the numpy linear scan.
"""

from __future__ import annotations

import numpy as np


def hits(
    lo: np.ndarray,
    hi: np.ndarray,
    labels: np.ndarray,
    n_labels: int,
    x: np.ndarray,
    safe_coef: np.ndarray | None = None,
    safe_const: np.ndarray | None = None,
) -> np.ndarray:
    """(n_labels,) or (B, n_labels) bool: True where some box with that label contains x
    and, when the boxes have halfspaces (``safe_const`` -inf: none), its halfspace does not
    prove x safe (:func:`proven_safe`).

    The answer of the tree queries ``_mark_one`` / ``_mark_batch`` (with ``value`` True and
    ``credit``) and of the compiled scan ``_scan_one``, by testing every box
    ``lo <= x <= hi``.
    """
    x = np.asarray(x, dtype=np.float64)
    single = x.ndim == 1
    xs = np.atleast_2d(x)
    inside = ((xs[:, None, :] >= lo[None]) & (xs[:, None, :] <= hi[None])).all(axis=2)
    if safe_coef is not None:
        inside &= ~proven_safe(safe_coef, safe_const, xs)
    out = np.zeros((xs.shape[0], n_labels), dtype=bool)
    rows, boxes = np.nonzero(inside)
    out[rows, labels[boxes]] = True
    return out[0] if single else out


def proven_safe(coef: np.ndarray, const: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(B, K) bool (or (K,) for one point): what ``_proven_safe`` says of halfspace
    ``coef[k] . x + const[k] > 0`` at each point, by the same float64 steps for all at once:
    the sum from the constant, one input after another, less ``(d + 2) * 2^-52`` times the
    sum of its terms' magnitudes, above ``2^-1000``."""
    x = np.asarray(x, dtype=np.float64)
    xs = np.atleast_2d(x)
    d = xs.shape[1]
    s = np.repeat(np.asarray(const, dtype=np.float64)[None], xs.shape[0], axis=0)
    a = np.abs(s)
    with np.errstate(invalid="ignore", over="ignore"):
        for j in range(d):
            p = coef[None, :, j] * xs[:, j, None]
            s = s + p
            a = a + np.abs(p)
        out = (s - (d + 2) * 2.0**-52 * a > 2.0**-1000) & (const > -np.inf)[None]
    return out[0] if x.ndim == 1 else out


def select(values: np.ndarray, k: int, target: int) -> float:
    """The ``target``-th smallest of ``values[:k]`` (what ``_select`` returns)."""
    return float(np.sort(values[:k])[target])
