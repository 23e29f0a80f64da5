"""Plain numpy twins of the engine's kernels (``kernels.py``), and the slow reference bounds.

Every function here is the obviously correct version of a kernel: same inputs, same
outputs, written with whole-array numpy. The tests compare the two. The soundness
argument behind each widening is in ``docs/soundness.md``; the step numbers below
refer to it.
"""

from __future__ import annotations

import numpy as np

from ivspec.floats import FLOAT32_TINY, FLOAT32_UNIT, FLOAT64_TINY, FLOAT64_UNIT


def enclose_box(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre and radius (float64) with ``[lo, hi]`` inside ``[c - r, c + r]`` exactly (step 1)."""
    c = (lo + hi) * 0.5
    d = np.maximum(hi - c, c - lo)
    r = np.where(d > 0.0, np.nextafter(d, np.inf), 0.0)
    return c, r


def interval_radius_input(c: np.ndarray, r: np.ndarray, s1: float, s2: float) -> np.ndarray:
    """``s1 * r + s2 * |c|``: what ``|W|`` multiplies in one interval step (step 2)."""
    return s1 * r + s2 * np.abs(c)


def relu_centre_radius(
    cz: np.ndarray, rz: np.ndarray, widen: float, relu: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Widen a computed radius, then pass ``[cz - R, cz + R]`` through a ReLU (step 3).

    ``rz`` is the computed (rounded) radius; ``R = rz * widen`` covers its rounding.
    Returns the centre and radius of the ReLU's output interval, both sound.
    """
    rad = rz * widen
    if not relu:
        return cz, rad
    pos = cz >= rad
    neg = cz <= -rad
    half = ((cz + rad) * (1.0 + 4.0 * FLOAT64_UNIT) + FLOAT64_TINY) * 0.5
    c = np.where(pos, cz, np.where(neg, 0.0, half))
    r = np.where(pos, rad, np.where(neg, 0.0, half))
    return c, r


def outward(cz: np.ndarray, rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``[cz - rad, cz + rad]`` rounded outward (step 4)."""
    return np.nextafter(cz - rad, -np.inf), np.nextafter(cz + rad, np.inf)


# numpy twins of the numba kernels in kernels.py (same names without the underscore)


def enclose32(lo, hi, s1, s2, fed32=False):
    """Twin of ``kernels._enclose32``: returns (c32, t32)."""
    if fed32:
        lo = np.where(lo.astype(np.float32) != lo, lo - np.abs(lo) * 2.0**-22 - 2.0**-148, lo)
        hi = np.where(hi.astype(np.float32) != hi, hi + np.abs(hi) * 2.0**-22 + 2.0**-148, hi)
        lo = np.where((lo > 0.0) & (lo < 2.0**-126), 0.0, lo)  # may be fed as 0 (FTZ)
        hi = np.where((hi < 0.0) & (hi > -(2.0**-126)), 0.0, hi)
    c32 = ((lo + hi) * 0.5).astype(np.float32)
    c = c32.astype(np.float64)
    d = np.maximum(hi - c, c - lo)
    r32 = np.where(d > 0.0, d * (1.0 + 2.0**-23) + 2.0**-149, 0.0).astype(np.float32)
    s1, s2 = np.float32(s1), np.float32(s2)
    return c32, (s1 * r32 + s2 * np.abs(c32)).astype(np.float32)


def interval_hidden32(cz, rz, bias, const, widen, s1, s2, relu):
    """Twin of ``kernels._interval_hidden32``: returns (c_next, t_next)."""
    f = np.float32
    c = (cz + bias).astype(f)
    r = ((rz + const).astype(f) * f(widen)).astype(f)
    if relu:
        h = (((c + r) * f(1.0 + 4.0 * FLOAT32_UNIT) + f(FLOAT32_TINY)) * f(0.5)).astype(f)
        pos = c >= r
        neg = c <= -r
        c, r = (
            np.where(pos, c, np.where(neg, f(0), h)),
            np.where(pos, r, np.where(neg, f(0), h)),
        )
    return c, (f(s1) * r + f(s2) * np.abs(c)).astype(f)


def interval_hidden32_pair(cz, rz, bias, const, widen, g, relu):
    """Twin of ``kernels._interval_hidden32_pair``: returns (c, [r + g|c|, |c| + r])."""
    c, r = interval_hidden32(cz, rz, bias, const, widen, 1.0, 0.0, relu)
    g = np.float32(g)
    return c, np.concatenate([r + g * np.abs(c), np.abs(c) + r], axis=1).astype(np.float32)


def interval_final32(cz, rz, bias, const, widen):
    """Twin of ``kernels._interval_final32``: returns (lower, upper) float64."""
    f = np.float32
    c = (cz + bias).astype(f).astype(np.float64)
    r = ((rz + const).astype(f) * f(widen)).astype(f).astype(np.float64)
    return np.nextafter(c - r, -np.inf), np.nextafter(c + r, np.inf)


def relax_rows(m, lower_slope, upper_slope, offset, eta, bias, g_off, lower_offset=None):
    """Twin of ``kernels._relax_rows`` (and, with a ``lower_offset``, of
    ``kernels._relax_rows_two_sided``): returns (lam, d_kappa, d_k_abs, d_err)."""
    pos = m >= 0.0
    lam = m * np.where(pos, lower_slope[:, None, :], upper_slope[:, None, :])
    if lower_offset is None:
        off = np.einsum("brn,bn->br", np.minimum(m, 0.0), offset)
        off_abs = np.abs(off)
    else:
        terms = m * np.where(pos, lower_offset[:, None, :], offset[:, None, :])
        off = terms.sum(axis=2)
        off_abs = np.abs(terms).sum(axis=2)
    lb = lam @ bias
    err = np.einsum("brn,bn->br", np.abs(lam), eta) + g_off * off_abs
    return lam, off + lb, np.abs(off) + np.abs(lb), err


def relax_relu(lo, hi):
    """Twin of ``kernels._relax_relu``: returns (lower_slope, upper_slope, offset)."""
    active = lo >= 0.0
    unstable = (lo < 0.0) & (hi > 0.0)
    safe_gap = np.where(unstable, hi - lo, 1.0)
    s = np.where(unstable, hi / safe_gap, 0.0)
    s = np.nextafter(np.nextafter(s * (1.0 + 4.0 * FLOAT64_UNIT), np.inf), np.inf)
    upper_slope = np.where(active, 1.0, np.where(unstable, s, 0.0))
    offset = np.where(unstable, s * -lo, 0.0)
    lower_slope = np.where(active | (unstable & (hi > -lo)), 1.0, 0.0)
    return lower_slope, upper_slope, offset


def input_rows(m, c0, r0, transposed=False):
    """Twin of ``kernels._input_rows``: returns (lin, mag, abs_sum)."""
    form = "bnr,bn->br" if transposed else "brn,bn->br"
    abs_m = np.abs(m)
    lin = np.einsum(form, m, c0) - np.einsum(form, abs_m, r0)
    mag = np.einsum(form, abs_m, np.abs(c0) + r0)
    return lin, mag, abs_m.sum(axis=2 if transposed else 1)


def enclose64(lo, hi, s1, s2):
    """Twin of ``kernels._enclose64``: returns (c, t)."""
    c, r = enclose_box(lo, hi)
    return c, interval_radius_input(c, r, s1, s2)


def outward64(cz, rz, bias, const, widen):
    """Twin of ``kernels._outward64``: returns (lower, upper)."""
    return outward(cz + bias, (rz + const) * widen)
