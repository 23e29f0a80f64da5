"""The engine's numba kernels: fused element-wise steps between the BLAS GEMMs of a bound.

One of the engine's two kernel modules (the other, ``volume.py``, holds measure mode's
volume kernel beside its twin). Kernels are private (``_name``), take arrays
and scalars only, and never use ``fastmath`` (it would reorder the float arithmetic the
soundness argument counts). Each has a numpy twin in ``reference.py`` with the same
name without the underscore; the tests compare them. Kernels are serial and release
the GIL: ``bounds.Bounder`` runs ``jobs`` threads over disjoint chunks of boxes, each
with single-threaded BLAS, so results do not depend on the number of threads. The
widening constants are computed by the callers in ``bounds.py`` (docs/soundness.md).
"""

from __future__ import annotations

import numba
import numpy as np

from ivspec.floats import FLOAT32_TINY, FLOAT32_UNIT, FLOAT64_UNIT

_OPTS = {"cache": True, "nogil": True, "fastmath": False}


@numba.njit(**_OPTS)
def _enclose32(lo, hi, fed32, s1, s2, c_out, t_out):  # pragma: no cover - compiled
    """float32 centre ``c`` and ``t = s1 r + s2 |c|`` with the fed box inside ``c -+ r``.

    With ``fed32`` a corner that is not a float32 value is first moved outward by more
    than the float32 spacing there, and one in (0, 2^-126) in magnitude to 0 (a subnormal
    may be fed as 0: docs/soundness.md §1); the radius is the float64
    half-width after the centre's rounding, enlarged by a relative ``2^-23`` (more than
    one float32 ulp, so its rounding to float32 stays above it) plus ``2^-149``.
    """
    for b in range(lo.shape[0]):
        for i in range(lo.shape[1]):
            lo_i = lo[b, i]
            hi_i = hi[b, i]
            if fed32:
                if np.float64(np.float32(lo_i)) != lo_i:
                    lo_i = lo_i - abs(lo_i) * 2.0**-22 - 2.0**-148
                if np.float64(np.float32(hi_i)) != hi_i:
                    hi_i = hi_i + abs(hi_i) * 2.0**-22 + 2.0**-148
                if 0.0 < lo_i < 2.0**-126:  # may be fed as 0 (flush to zero, as fed_box)
                    lo_i = 0.0
                if -(2.0**-126) < hi_i < 0.0:
                    hi_i = 0.0
            c32 = np.float32((lo_i + hi_i) * 0.5)
            c64 = np.float64(c32)
            d = max(hi_i - c64, c64 - lo_i)
            if d > 0.0:
                r32 = np.float32(d * (1.0 + 2.0**-23) + 2.0**-149)
            else:
                r32 = np.float32(0.0)
            c_out[b, i] = c32
            t_out[b, i] = s1 * r32 + s2 * abs(c32)


@numba.njit(inline="always", **_OPTS)
def _widen_relu32(c, r, relu):  # pragma: no cover - compiled
    """One neuron's float32 centre and radius through ReLU: the interval [c - r, c + r]
    becomes [max(l, 0), max(u, 0)]; a straddling one is [0, u], written as centre = radius
    = u / 2 rounded up (the factor 1 + 4u covers the two roundings, 2^-126 a flush to zero)."""
    if not relu or c >= r:
        return c, r
    if c <= -r:
        return np.float32(0.0), np.float32(0.0)
    grow = np.float32(1.0 + 4.0 * FLOAT32_UNIT)
    h = ((c + r) * grow + np.float32(FLOAT32_TINY)) * np.float32(0.5)
    return h, h


@numba.njit(**_OPTS)
def _interval_hidden32(cz, rz, bias, const, widen, s1, s2, relu):  # pragma: no cover
    """One hidden interval step after its two GEMMs, in place.

    On entry ``cz = c @ W.T`` and ``rz = t @ |W|.T``; adds the bias and the constant
    error, widens the radius, passes the interval through the ReLU (if ``relu``) and
    leaves the next layer's centre in ``cz`` and its ``t = s1 r + s2 |c|`` in ``rz``.
    """
    for b in range(cz.shape[0]):
        for i in range(cz.shape[1]):
            c, r = _widen_relu32(cz[b, i] + bias[i], (rz[b, i] + const[i]) * widen, relu)
            cz[b, i] = c
            rz[b, i] = s1 * r + s2 * abs(c)


@numba.njit(**_OPTS)
def _interval_hidden32_pair(cz, rz, bias, const, widen, g, relu, out):  # pragma: no cover
    """As ``_interval_hidden32``, for a next layer in the general form: writes
    ``[r + g |c|, |c| + r]`` into ``out`` (B, 2n) and the centre into ``cz``."""
    n = cz.shape[1]
    for b in range(cz.shape[0]):
        for i in range(n):
            c, r = _widen_relu32(cz[b, i] + bias[i], (rz[b, i] + const[i]) * widen, relu)
            cz[b, i] = c
            out[b, i] = r + g * abs(c)
            out[b, n + i] = abs(c) + r


@numba.njit(**_OPTS)
def _interval_final32(cz, rz, bias, const, widen, lower, upper):  # pragma: no cover
    """The last interval step after its GEMMs: float64 bounds rounded outward."""
    for b in range(cz.shape[0]):
        for i in range(cz.shape[1]):
            c = cz[b, i] + bias[i]
            r = np.float64((rz[b, i] + const[i]) * widen)
            c64 = np.float64(c)
            lower[b, i] = np.nextafter(c64 - r, -np.inf)
            upper[b, i] = np.nextafter(c64 + r, np.inf)


@numba.njit(**_OPTS)
def _relax_rows(m, lower_slope, upper_slope, offset, eta, bias, g_off, lam, kappa, k_abs, err):
    """One backward step of the symbolic bound across a ReLU, fused (compiled).

    For every box b and row r: ``lam = m * slope`` (lower slope where m >= 0, else the
    upper one; one of the two products is an exact zero), and it adds to ``kappa`` the
    relaxation offsets ``min(m, 0) @ offset`` and ``lam @ bias``, to ``k_abs`` their
    magnitudes, and to ``err`` the error ``|lam| @ eta + g_off * |offsets|``. The sums
    are split in two halves for speed: any summation order is covered by the bound.
    """
    n_box, n_row, n = m.shape
    h = n // 2
    for b in range(n_box):
        ls = lower_slope[b]
        us = upper_slope[b]
        of = offset[b]
        et = eta[b]
        for r in range(n_row):
            mr = m[b, r]
            lr = lam[b, r]
            for i in range(n):
                neg = min(mr[i], 0.0)
                lr[i] = (mr[i] - neg) * ls[i] + neg * us[i]
            o0 = 0.0
            o1 = 0.0
            l0 = 0.0
            l1 = 0.0
            e0 = 0.0
            e1 = 0.0
            for i in range(h):
                j = i + h
                o0 += min(mr[i], 0.0) * of[i]
                o1 += min(mr[j], 0.0) * of[j]
                l0 += lr[i] * bias[i]
                l1 += lr[j] * bias[j]
                e0 += abs(lr[i]) * et[i]
                e1 += abs(lr[j]) * et[j]
            if n % 2:
                j = n - 1
                o0 += min(mr[j], 0.0) * of[j]
                l0 += lr[j] * bias[j]
                e0 += abs(lr[j]) * et[j]
            off = o0 + o1
            lb = l0 + l1
            kappa[b, r] += off + lb
            k_abs[b, r] += abs(off) + abs(lb)
            err[b, r] += (e0 + e1) + g_off * abs(off)


@numba.njit(**_OPTS)
def _relax_rows_two_sided(
    m, lower_slope, upper_slope, offset, lower_offset, eta, bias, g_off, lam, kappa, k_abs, err
):  # pragma: no cover - compiled
    """As ``_relax_rows`` for lines with an offset on both sides (the activations other than
    ReLU, docs/soundness.md §9): where ``m >= 0`` the lower line ``lower_slope z +
    lower_offset``, else the upper one ``upper_slope z + offset``. The offset terms may have
    either sign, so their magnitudes are summed apart for the error:
    ``err += |lam| @ eta + g_off * sum |m offset|``. One sum a row (any order is covered).
    """
    n_box, n_row, n = m.shape
    for b in range(n_box):
        ls = lower_slope[b]
        us = upper_slope[b]
        of = offset[b]
        lo = lower_offset[b]
        et = eta[b]
        for r in range(n_row):
            mr = m[b, r]
            lr = lam[b, r]
            off = 0.0
            off_abs = 0.0
            lb = 0.0
            e = 0.0
            for i in range(n):
                v = mr[i]
                if v >= 0.0:
                    li = v * ls[i]
                    t = v * lo[i]
                else:
                    li = v * us[i]
                    t = v * of[i]
                lr[i] = li
                off += t
                off_abs += abs(t)
                lb += li * bias[i]
                e += abs(li) * et[i]
            kappa[b, r] += off + lb
            k_abs[b, r] += abs(off) + abs(lb)
            err[b, r] += e + g_off * off_abs


@numba.njit(**_OPTS)
def _relax_relu(lo, hi, lower_slope, upper_slope, offset):  # pragma: no cover - compiled
    """ReLU relaxation slopes and offset of every neuron with bounds ``[lo, hi]``.

    Active (``lo >= 0``): slopes 1, offset 0. Unstable (``lo < 0 < hi``): upper slope
    ``s >= hi / (hi - lo)`` (the quotient times ``1 + 4u``, then two ulps up), offset
    ``s * -lo``, lower slope 1 where ``hi > -lo`` else 0. Otherwise (inactive, NaN): 0.
    """
    grow = 1.0 + 4.0 * FLOAT64_UNIT
    for b in range(lo.shape[0]):
        for i in range(lo.shape[1]):
            l = lo[b, i]  # noqa: E741
            h = hi[b, i]
            if l >= 0.0:
                lower_slope[b, i] = 1.0
                upper_slope[b, i] = 1.0
                offset[b, i] = 0.0
            elif l < 0.0 and h > 0.0:
                s = np.nextafter(np.nextafter(h / (h - l) * grow, np.inf), np.inf)
                lower_slope[b, i] = 1.0 if h > -l else 0.0
                upper_slope[b, i] = s
                offset[b, i] = s * -l
            else:
                lower_slope[b, i] = 0.0
                upper_slope[b, i] = 0.0
                offset[b, i] = 0.0


@numba.njit(**_OPTS)
def _input_rows(m, c0, r0, transposed, lin, mag, abs_sum):  # pragma: no cover - compiled
    """A backward pass's end at the input box ``c0 -+ r0``, one pass over ``m`` (B, R, n0),
    or (B, n0, R) if ``transposed``: ``lin = m . c0 - |m| . r0`` and
    ``mag = |m| . (|c0| + r0)`` per row (B, R), and ``abs_sum`` (B, n0) the sum of ``|m|``
    over the rows."""
    n_box, n_row = lin.shape
    n0 = c0.shape[1]
    for b in range(n_box):
        for i in range(n0):
            abs_sum[b, i] = 0.0
        for r in range(n_row):
            s_c = 0.0
            s_r = 0.0
            s_m = 0.0
            for i in range(n0):
                v = m[b, i, r] if transposed else m[b, r, i]
                a = abs(v)
                s_c += v * c0[b, i]
                s_r += a * r0[b, i]
                s_m += a * (abs(c0[b, i]) + r0[b, i])
                abs_sum[b, i] += a
            lin[b, r] = s_c - s_r
            mag[b, r] = s_m


@numba.njit(**_OPTS)
def _enclose64(lo, hi, s1, s2, c_out, t_out):  # pragma: no cover - compiled
    """float64 centre ``c = (lo + hi) / 2`` and ``t = s1 r + s2 |c|``, with ``r`` one ulp
    above ``max(hi - c, c - lo)`` (0 for a zero width): ``[lo, hi]`` lies in ``c -+ r``."""
    for b in range(lo.shape[0]):
        for i in range(lo.shape[1]):
            c = (lo[b, i] + hi[b, i]) * 0.5
            d1 = hi[b, i] - c
            d2 = c - lo[b, i]
            d = d1 if d1 >= d2 else d2
            r = np.nextafter(d, np.inf) if d > 0.0 and d1 == d1 and d2 == d2 else 0.0  # NaN: 0
            c_out[b, i] = c
            t_out[b, i] = s1 * r + s2 * abs(c)


@numba.njit(**_OPTS)
def _outward64(cz, rz, bias, const, widen, lower, upper):  # pragma: no cover - compiled
    """After an interval step's GEMMs ``cz = c @ W.T``, ``rz = t @ |W|.T``: the bounds
    ``(cz + b) -+ (rz + const) * widen``, each rounded outward by one ulp."""
    for b in range(cz.shape[0]):
        for i in range(cz.shape[1]):
            c = cz[b, i] + bias[i]
            rad = (rz[b, i] + const[i]) * widen
            lower[b, i] = np.nextafter(c - rad, -np.inf)
            upper[b, i] = np.nextafter(c + rad, np.inf)


@numba.njit(inline="always", **_OPTS)
def _dn(x):  # pragma: no cover - compiled
    """``activations.down``: at most ``nextafter(x, -inf)`` for finite ``x``."""
    return (x + abs(x) * -(2.0**-52)) - 2.0**-1074


@numba.njit(inline="always", **_OPTS)
def _up(x):  # pragma: no cover - compiled
    """``activations.up``: at least ``nextafter(x, inf)`` for finite ``x``."""
    return (x + abs(x) * 2.0**-52) + 2.0**-1074


@numba.njit(**_OPTS)
def _outward_ends(cz, rz, widen, lo, hi):  # pragma: no cover - compiled
    """``cz -+ rz widen``, each end moved outward (``_dn``, ``_up``)."""
    for b in range(cz.shape[0]):
        for i in range(cz.shape[1]):
            rad = rz[b, i] * widen
            lo[b, i] = _dn(cz[b, i] - rad)
            hi[b, i] = _up(cz[b, i] + rad)


@numba.njit(**_OPTS)
def _smooth_enclose(
    v, w, rel, slack, ulps, absolute, spacing, subnormal, c_out, r_out
):  # pragma: no cover - compiled
    """From a monotone function's float64 values ``v``, ``w`` at an interval's ends (tanh,
    the logistic, softplus): each enclosed (``rel |v| + slack``), onnxruntime's error
    ``min(ulps max(top spacing, subnormal), absolute)`` for ``top`` the larger magnitude,
    the image as a centre and radius (``c = (lo + hi) / 2``, ``r`` above both differences):
    the operations of ``activations.interval_image`` in one pass (docs/soundness.md §9)."""
    grow = 1.0 + 4.0 * FLOAT64_UNIT
    for b in range(v.shape[0]):
        for i in range(v.shape[1]):
            a = v[b, i]
            z = w[b, i]
            a_lo = _dn(a - (rel * abs(a) + slack))
            a_hi = _up(a + (rel * abs(a) + slack))
            z_lo = _dn(z - (rel * abs(z) + slack))
            z_hi = _up(z + (rel * abs(z) + slack))
            top = max(max(abs(a_lo), abs(a_hi)), max(abs(z_lo), abs(z_hi)))
            err = min(ulps * max(top * spacing, subnormal), absolute) * grow
            if err != err:  # NaN
                err = np.inf
            lo = min(a_lo, z_lo)
            hi = max(a_hi, z_hi)
            if err > 0.0:
                lo = _dn(lo - err)
                hi = _up(hi + err)
            c = (lo + hi) * 0.5
            c_out[b, i] = c
            r_out[b, i] = _up(max(hi - c, c - lo))


def outward_ends(cz, rz, widen):
    """(lo, hi) float64 (B, n): see ``_outward_ends``."""
    cz = np.ascontiguousarray(cz, dtype=np.float64)
    rz = np.ascontiguousarray(rz, dtype=np.float64)
    lo, hi = np.empty_like(cz), np.empty_like(cz)
    _outward_ends(cz, rz, float(widen), lo, hi)
    return lo, hi


def smooth_enclose(v, w, rel, slack, ulps, absolute, spacing, subnormal):
    """(c, r) float64 (B, n): see ``_smooth_enclose``."""
    v = np.ascontiguousarray(v, dtype=np.float64)
    w = np.ascontiguousarray(w, dtype=np.float64)
    c, r = np.empty_like(v), np.empty_like(v)
    args = (rel, slack, ulps, absolute, spacing, subnormal)
    _smooth_enclose(v, w, *(float(x) for x in args), c, r)
    return c, r


def enclose32(lo: np.ndarray, hi: np.ndarray, s1: float, s2: float, fed32: bool = False):
    """(c, t) float32 (B, n) for float64 boxes: see ``_enclose32``."""
    lo = np.ascontiguousarray(lo, dtype=np.float64)
    hi = np.ascontiguousarray(hi, dtype=np.float64)
    c = np.empty(lo.shape, np.float32)
    t = np.empty(lo.shape, np.float32)
    _enclose32(lo, hi, bool(fed32), np.float32(s1), np.float32(s2), c, t)
    return c, t


def interval_hidden32(cz, rz, bias, const, widen, s1, s2, relu):
    """In place on float32 (B, n) ``cz``, ``rz``; returns them: see ``_interval_hidden32``."""
    _interval_hidden32(
        cz, rz, bias, const, np.float32(widen), np.float32(s1), np.float32(s2), bool(relu)
    )
    return cz, rz


def interval_hidden32_pair(cz, rz, bias, const, widen, g, relu):
    """(c, [r + g|c|, |c| + r]) float32: see ``_interval_hidden32_pair``."""
    out = np.empty((cz.shape[0], 2 * cz.shape[1]), np.float32)
    _interval_hidden32_pair(cz, rz, bias, const, np.float32(widen), np.float32(g), bool(relu), out)
    return cz, out


def interval_final32(cz, rz, bias, const, widen):
    """(lower, upper) float64: see ``_interval_final32``."""
    lower = np.empty(cz.shape, np.float64)
    upper = np.empty(cz.shape, np.float64)
    _interval_final32(cz, rz, bias, const, np.float32(widen), lower, upper)
    return lower, upper


def relax_rows(m, lower_slope, upper_slope, offset, eta, bias, g_off, lower_offset=None):
    """(lam, d_kappa, d_k_abs, d_err): see ``_relax_rows``, or ``_relax_rows_two_sided``
    with a ``lower_offset``."""
    n_box, n_row, n = m.shape
    m = np.ascontiguousarray(m, dtype=np.float64)
    lam = np.empty_like(m)
    kappa = np.zeros((n_box, n_row))
    k_abs = np.zeros((n_box, n_row))
    err = np.zeros((n_box, n_row))
    slopes = (np.ascontiguousarray(lower_slope), np.ascontiguousarray(upper_slope))
    offsets = (np.ascontiguousarray(offset),)
    kernel = _relax_rows
    if lower_offset is not None:
        offsets, kernel = (*offsets, np.ascontiguousarray(lower_offset)), _relax_rows_two_sided
    rest = (np.ascontiguousarray(eta), np.ascontiguousarray(bias, dtype=np.float64), float(g_off))
    kernel(m, *slopes, *offsets, *rest, lam, kappa, k_abs, err)
    return lam, kappa, k_abs, err


def relax_relu(lo: np.ndarray, hi: np.ndarray):
    """(lower_slope, upper_slope, offset) float64 (B, n): see ``_relax_relu``."""
    lo = np.ascontiguousarray(lo, dtype=np.float64)
    hi = np.ascontiguousarray(hi, dtype=np.float64)
    out = tuple(np.empty_like(lo) for _ in range(3))
    _relax_relu(lo, hi, *out)
    return out


def input_rows(m: np.ndarray, c0: np.ndarray, r0: np.ndarray, transposed: bool = False):
    """(lin, mag, abs_sum): see ``_input_rows``."""
    n_box = m.shape[0]
    n_row = m.shape[2] if transposed else m.shape[1]
    lin = np.empty((n_box, n_row))
    mag = np.empty((n_box, n_row))
    abs_sum = np.empty((n_box, c0.shape[1]))
    _input_rows(
        np.ascontiguousarray(m, dtype=np.float64),
        np.ascontiguousarray(c0, dtype=np.float64),
        np.ascontiguousarray(r0, dtype=np.float64),
        bool(transposed),
        lin,
        mag,
        abs_sum,
    )
    return lin, mag, abs_sum


def enclose64(lo: np.ndarray, hi: np.ndarray, s1: float, s2: float):
    """(c, t) float64 (B, n): see ``_enclose64``."""
    lo = np.ascontiguousarray(lo, dtype=np.float64)
    hi = np.ascontiguousarray(hi, dtype=np.float64)
    c = np.empty_like(lo)
    t = np.empty_like(lo)
    _enclose64(lo, hi, float(s1), float(s2), c, t)
    return c, t


def outward64(cz, rz, bias, const, widen):
    """(lower, upper) float64: see ``_outward64``."""
    lower = np.empty(cz.shape)
    upper = np.empty(cz.shape)
    _outward64(
        np.ascontiguousarray(cz),
        np.ascontiguousarray(rz),
        np.ascontiguousarray(bias, dtype=np.float64),
        np.ascontiguousarray(const, dtype=np.float64),
        float(widen),
        lower,
        upper,
    )
    return lower, upper
