"""Floating-point facts every sound bound leans on: unit roundoffs and outward rounding.

One home for the constants (``FLOAT32_UNIT`` ...) and for rounding a float64 box
outward to float32 values, which the engine (what a model may be fed), the
falsifier (whether an interval holds a float32 value at all) and the shield
(boxes widened to float32 corners) all need. docs/soundness.md says why.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

FLOAT32_UNIT = 2.0**-24
"""Unit roundoff of float32 (round to nearest)."""
FLOAT64_UNIT = 2.0**-53
"""Unit roundoff of float64."""
FLOAT32_TINY = 2.0**-126
"""Smallest normal float32: the most a flush-to-zero of one product or sum can lose."""
FLOAT64_TINY = 2.0**-1022
"""Smallest normal float64."""
FLOAT64_SUBNORMAL = 2.0**-1074
"""Smallest subnormal float64."""


def gamma(n: int, unit: float) -> float:
    """Higham's gamma_n = n u / (1 - n u): the relative error bound of n chained roundings."""
    nu = n * unit
    if nu >= 1.0:
        raise ValueError("too many roundings for a meaningful error bound")
    return nu / (1.0 - nu)


@lru_cache(maxsize=256)
def bump_factor(ops: int) -> float:
    """``(1 + 2 gamma_{ops+2}) (1 + 2u)`` in float64, rounded up: :func:`bump`'s factor."""
    grown = np.nextafter(1.0 + 2.0 * gamma(ops + 2, FLOAT64_UNIT), np.inf)
    return float(np.nextafter(grown * (1.0 + 2.0 * FLOAT64_UNIT), np.inf))


def bump(x: np.ndarray | float, ops: int) -> np.ndarray:
    """An upper bound of the exact value of a nonnegative quantity computed with ``ops``
    chained roundings in float64: ``x * (1 + 2 gamma)``, computed as ``fl(x f) + 2^-1074``
    with ``f = (1 + 2 gamma)(1 + 2u)`` rounded up. A normal product rounds down by at most
    ``u``, and ``(1 + 2u)(1 - u) > 1`` covers it; a subnormal one by at most half the
    smallest subnormal, which the (then exact) add covers; adding a positive number never
    rounds below the sum's larger term."""
    return np.asarray(x, dtype=np.float64) * bump_factor(ops) + FLOAT64_SUBNORMAL


def up32(x) -> np.ndarray:
    """The smallest float32 values >= ``x`` (float64), as float32."""
    x = np.asarray(x, dtype=np.float64)
    with np.errstate(over="ignore"):  # past the float32 range: inf, which is >= x
        x32 = x.astype(np.float32)
    return np.where(x32.astype(np.float64) < x, np.nextafter(x32, np.float32(np.inf)), x32)


def down32(x) -> np.ndarray:
    """The largest float32 values <= ``x`` (float64), as float32."""
    return -up32(-np.asarray(x, dtype=np.float64))


def widen_float32(lo: np.ndarray, hi: np.ndarray, ulps: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Boxes widened to float32 corners (``lo`` down, ``hi`` up), then ``ulps`` float32
    steps further outward; returned as float64. They contain the boxes given."""
    lo32, hi32 = down32(lo), up32(hi)
    down, up = np.float32(-np.inf), np.float32(np.inf)
    for _ in range(ulps):
        lo32, hi32 = np.nextafter(lo32, down), np.nextafter(hi32, up)
    return lo32.astype(np.float64), hi32.astype(np.float64)


def fed_box(lo: np.ndarray, hi: np.ndarray, dtype: np.dtype) -> tuple[np.ndarray, np.ndarray]:
    """The smallest box of ``dtype`` values holding ``[lo, hi]``, and 0 where the box
    reaches into ``(-tiny, tiny)``: what the model may be fed when a point of the box is
    rounded to the model's precision, a subnormal result flushed to zero (FTZ) or a
    subnormal input read as zero (DAZ) included (docs/soundness.md §1)."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if np.dtype(dtype) == np.float64:
        tiny, flo, fhi = FLOAT64_TINY, lo, hi
    else:  # a float32 corner is in (0, tiny) only where the float64 one is (or is 0)
        tiny, (flo, fhi) = FLOAT32_TINY, widen_float32(lo, hi)
    # a point of magnitude below tiny may be fed as 0 (tininess before or after rounding):
    # where the box holds one and not 0, its corner nearest 0 moves to 0; most boxes have
    # none, and keep their arrays
    to_zero = (flo > 0.0) & (flo < tiny)
    if to_zero.any():
        flo = np.where(to_zero, 0.0, flo)
    to_zero = (fhi < 0.0) & (fhi > -tiny)
    if to_zero.any():
        fhi = np.where(to_zero, 0.0, fhi)
    return flo, fhi


def holds_a_value(lo: np.ndarray, hi: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """Whether each interval [lo, hi] contains a value of ``dtype``."""
    if np.dtype(dtype) == np.float64:
        return np.asarray(lo) <= np.asarray(hi)
    return up32(lo).astype(np.float64) <= hi
