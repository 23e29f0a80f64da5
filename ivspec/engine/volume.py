"""The share of a box where a linear function is positive, as a sound lower bound.

``positive_share(coef, const, lo, hi)`` is, for every box b, a number in [0, 1] that never
exceeds the true share ``vol{x in box b : coef[b] . x + const[b] > 0} / vol(box b)`` (real
arithmetic), hence never the share where ``>= 0`` either. Shares are taken over the box's
inputs of positive width: an input pinned in the box (zero width) enters the constant at
its value, and one free in the region but pinned in this box leaves the box with zero
volume under :class:`~ivspec.problem.Measure` (its weight), so the share is never read
there. Crediting "unsafe" volume with an upper function ``u`` uses the same bound on
``-u``: the share where ``u(x) < 0``.

How, for one box (each step rounds toward a smaller share, or carries an error bound):

1. Substitute ``x_i = base_i + w_i t_i`` with ``t`` in the unit cube, ``base`` the box
   corner where ``coef . x`` is least, so every coefficient ``c_i = |coef_i| w_i >= 0`` and
   ``e = coef . base + const`` is the least value. The float ``c_i`` and ``e`` are exact
   up to a stated error, moved into ``e`` (made smaller), which only shrinks the set.
2. Drop the inputs with the smallest ``c_i`` while their sum is at most ``DROP_SHARE`` of
   the total, and any past ``MAX_DIMS``: each is taken at its worst end (``t_i = 0``),
   which shrinks the set, and keeps the closed form below from cancelling badly.
3. With ``s = -e`` and ``C = sum c``: the share is 1 if ``s < 0``, 0 if ``s >= C``, else
   ``1 - F(s)`` or ``F(C - s)`` (the reflection ``t -> 1 - t``; the form with the smaller
   argument is used), where ``F(s) = vol{t : c . t <= s}`` is the closed form
   ``sum over vertex sets S of (-1)^|S| (s - c_S)_+^d / (d! prod c)``. ``F`` is computed in
   float64 with a rigorous bound of its rounding error (every base, power, sum and the
   division), and the bound is subtracted; a share whose error bound swamps it is 0.

The kernel and its twin. :func:`positive_share` runs ``_positive_share``, a serial numba
loop over the boxes that does the steps above row by row (this module is the engine's
second kernel module: the loop is the closed form's own). :func:`positive_share_reference`
is the same method in plain numpy, over whole batches: the obviously correct twin the
tests compare the kernel with. The kernel computes the very quantities of the twin with
the same float operations, except:

- sums (``e``, ``C``, the vertex sums, the sum over vertices, the error terms) are taken
  left to right instead of numpy's order: every bound used is a ``gamma_n`` bound of an
  n-term sum, which holds in any order;
- the sum ``c_S`` of a vertex set is ``c_S' + c_j`` with ``j`` its largest input and
  ``S' = S - {j}``: that is the left-to-right sum of its inputs, at most ``d - 1``
  roundings, as the twin's bound (``gamma(d)``) assumes;
- a vertex whose computed base ``s - c_S`` plus its error bound is not positive is skipped:
  its clipped base and its error term are then exactly 0 in the twin as well.

So the kernel's share is a sound lower bound by the twin's argument, and equals the
twin's up to the rounding of those sums (and, where a sum sits at ``DROP_SHARE`` of the
total, up to which inputs are dropped: any choice is sound).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ivspec.floats import FLOAT64_UNIT, gamma

MAX_DIMS = 12
"""Most inputs kept in the closed form (2**MAX_DIMS vertex terms per box)."""
DROP_SHARE = 2.0**-10
"""Inputs whose coefficients together are at most this share of the total are dropped."""
MAX_TERMS = 2**22
"""Most vertex terms the twin computes at once (boxes x vertices), to bound memory."""
_TINY = 2.0**-1000
"""An absolute error term per rounded quantity, for gradual underflow (generous)."""
_OPTS = {"cache": True, "nogil": True, "fastmath": False}


def positive_share(
    coef: np.ndarray, const: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """(B,) sound lower bounds in [0, 1] of the share of box ``[lo[b], hi[b]]`` where
    ``coef[b] . x + const[b] > 0``; ``coef``, ``lo``, ``hi`` (B, n), ``const`` (B,)."""
    coef, const, lo, hi = _as_rows(coef, const, lo, hi)
    out = np.empty(coef.shape[0])
    with np.errstate(all="ignore"):  # only heard with NUMBA_DISABLE_JIT: inf * 0 and such
        _positive_share(coef, const, lo, hi, out)
    return out


def _as_rows(coef, const, lo, hi):
    """The four arguments as C-contiguous float64 arrays of shapes (B, n), (B,), (B, n)."""
    coef = np.atleast_2d(np.asarray(coef, dtype=np.float64))
    lo = np.atleast_2d(np.asarray(lo, dtype=np.float64))
    hi = np.atleast_2d(np.asarray(hi, dtype=np.float64))
    const = np.asarray(const, dtype=np.float64).reshape(-1)
    if const.shape[0] != coef.shape[0]:
        raise ValueError(f"{const.shape[0]} constants for {coef.shape[0]} boxes")
    lo, hi = (np.ascontiguousarray(np.broadcast_to(a, coef.shape)) for a in (lo, hi))
    return np.ascontiguousarray(coef), np.ascontiguousarray(const), lo, hi


@numba.njit(inline="always", **_OPTS)
def _gamma(n):  # pragma: no cover - compiled
    nu = n * FLOAT64_UNIT
    return nu / (1.0 - nu)


@numba.njit(inline="always", **_OPTS)
def _up1(x):  # pragma: no cover - compiled
    return np.nextafter(x, np.inf)


@numba.njit(inline="always", **_OPTS)
def _down1(x):  # pragma: no cover - compiled
    return np.nextafter(x, -np.inf)


@numba.njit(**_OPTS)
def _positive_share(coef, const, lo, hi, out):  # pragma: no cover - compiled
    """``out[b]``: the share of box b, steps 1-3 of the module docstring row by row."""
    n_boxes, n = coef.shape
    u = FLOAT64_UNIT
    c = np.empty(n)
    order = np.empty(n, dtype=np.int64)
    sel = np.empty(n)
    partial = np.empty(2 ** min(n, MAX_DIMS))
    g_e = _gamma(n + 2)
    for b in range(n_boxes):
        # 1. the unit cube: c >= 0 and a lower bound of the least value (_unit_cube)
        e = 0.0
        abs_terms = 0.0
        err_c = 0.0
        finite = True
        for i in range(n):
            a = coef[b, i]
            c[i] = abs(a) * (hi[b, i] - lo[b, i])
            term = a * (lo[b, i] if a >= 0 else hi[b, i])
            e += term
            abs_terms += abs(term)
            err_c += 3.0 * u * c[i] + _TINY
            finite = finite and np.isfinite(c[i])
        e += const[b]
        err_e = g_e * (abs_terms + abs(const[b])) + _TINY * (n + 1)
        err = _up1(_up1(err_c * (1 + g_e)) + _up1(err_e * (1 + 4 * u)))
        least = _down1(_down1(e) - err)
        if not (finite and np.isfinite(least)):
            out[b] = 0.0
            continue
        if least > 0:
            out[b] = 1.0
            continue
        # 2. keep the inputs that matter, in increasing order of c (_keep)
        for i in range(n):  # a stable insertion sort of the inputs by c
            j = i
            while j > 0 and c[order[j - 1]] > c[i]:
                order[j] = order[j - 1]
                j -= 1
            order[j] = i
        total = 0.0
        for i in range(n):
            total += c[order[i]]
        d = 0
        running = 0.0
        for i in range(n):
            ci = c[order[i]]
            running += ci
            if not (running <= DROP_SHARE * total or ci <= 0 or i < n - MAX_DIMS):
                sel[d] = ci
                d += 1
        share = 0.0
        if d > 0:
            share = _row_share(sel, d, -least, partial)
        out[b] = min(max(share, 0.0), 1.0) if np.isfinite(share) else 0.0


@numba.njit(**_OPTS)
def _row_share(c, d, s, partial):  # pragma: no cover - compiled
    """A lower bound of ``vol{t in [0,1]^d : c[:d] . t > s}``, ``c[:d] > 0`` (_share);
    ``c`` is scaled in place."""
    peak = 0.0
    for j in range(d):
        peak = max(peak, c[j])
    shift = math.frexp(peak)[1] - 1
    for j in range(d):
        c[j] = math.ldexp(c[j], -shift)
    s = math.ldexp(s, -shift)
    total = 0.0
    for j in range(d):
        total += c[j]
    g_sum = _gamma(d)
    err_total = g_sum * total
    if s < 0:
        return 1.0
    if not (s >= 0 and s < _up1(total + err_total)):
        return 0.0
    if s <= 0.5 * total:  # 1 - F(s)
        f, err = _row_cdf(c, d, s, partial)
        return _down1(1.0 - _up1(f + err))
    arg = _down1(_down1(total - s) - _up1(err_total + g_sum * s))  # F(C - s), rounded down
    f, err = _row_cdf(c, d, max(arg, 0.0), partial)
    return _down1(f - err)


@numba.njit(**_OPTS)
def _row_cdf(c, d, s, partial):  # pragma: no cover - compiled
    """(F, err) for one box, as :func:`_cdf`: ``partial`` (2^d scratch) holds the vertex
    sums, each built from the vertex without its largest input (module docstring)."""
    u = FLOAT64_UNIT
    c_sum = 0.0
    for j in range(d):
        c_sum += c[j]
    delta = _gamma(d + 2) * (abs(s) + c_sum)
    g_pow = _gamma(d)
    total = 0.0
    power_sum = 0.0
    err_sum = 0.0
    partial[0] = 0.0
    size = 1
    for j in range(-1, d):
        if j >= 0:  # the vertices holding input j and none past it
            for v in range(size):
                partial[size + v] = partial[v] + c[j]
            first, size = size, 2 * size
        else:
            first = 0
        for v in range(first, size):
            base = s - partial[v]
            if not (base + delta > 0):  # its term and error are exactly 0
                continue
            pos = max(base, 0.0)
            top = pos + delta
            power = pos
            top_pow = top
            for _ in range(d - 2):
                power *= pos
                top_pow *= top
            if d == 1:
                top_pow = 1.0
            else:
                power *= pos
            odd = 0
            w = v
            while w:
                odd ^= w & 1
                w >>= 1
            total += -power if odd else power
            power_sum += power
            err_sum += (d * delta + g_pow * top) * top_pow
    sum_err = _gamma(2**d) * power_sum + err_sum
    prod = 1.0
    factorial = 1.0
    for j in range(d):
        prod *= c[j]
        factorial *= j + 1
    denom = factorial * prod
    f = total / denom
    g = _gamma(d + 3)
    err = sum_err / denom * (1 + 4 * g) + abs(f) * g
    return f, _up1(err * (1 + 4 * u) + _TINY)


def _down(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, -np.inf)


def _up(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, np.inf)


def positive_share_reference(
    coef: np.ndarray, const: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """:func:`positive_share` in plain numpy, over whole batches: the kernel's twin."""
    coef = np.atleast_2d(np.asarray(coef, dtype=np.float64))
    lo = np.atleast_2d(np.asarray(lo, dtype=np.float64))
    hi = np.atleast_2d(np.asarray(hi, dtype=np.float64))
    const = np.asarray(const, dtype=np.float64).reshape(-1)
    n_boxes, n = coef.shape
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        least, c = _unit_cube(coef, const, lo, hi)
        share = np.zeros(n_boxes)
        ok = np.isfinite(least) & np.isfinite(c).all(axis=1)
        share[ok & (least > 0)] = 1.0
        open_ = ok & ~(least > 0)
        kept = _keep(c)
        for d in range(1, min(n, MAX_DIMS) + 1):
            rows = np.flatnonzero(open_ & (kept.sum(axis=1) == d))
            if rows.size:
                sel = np.sort(np.where(kept[rows], c[rows], np.nan), axis=1)[:, :d]
                per = max(1, MAX_TERMS >> d)
                for k in range(0, rows.size, per):
                    part = rows[k : k + per]
                    share[part] = _share(sel[k : k + per], -least[part])
    return np.clip(share, 0.0, 1.0)


def _unit_cube(coef, const, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """A lower bound of the least value ``e`` on each box (every rounding error moved into
    it) and the float coefficients ``c >= 0`` of the unit-cube form (exact floats used as
    they are: their own error is in ``e`` too)."""
    n = coef.shape[1]
    width = hi - lo  # |fl - exact| <= u * width
    c = np.abs(coef) * width
    base = np.where(coef >= 0, lo, hi)
    terms = coef * base
    e = terms.sum(axis=1) + const
    # |c - |coef| w| <= 2u|coef| w + tiny, and u|coef| w <= (1+u)... : 3u c + tiny bounds it;
    # e: n + 1 terms summed (gamma(n+1)), each product rounded once (u each).
    err_c = (3.0 * FLOAT64_UNIT * c + _TINY).sum(axis=1)
    err_e = gamma(n + 2, FLOAT64_UNIT) * (np.abs(terms).sum(axis=1) + np.abs(const)) + _TINY * (
        n + 1
    )
    err = _up(_up(err_c * (1 + gamma(n + 2, FLOAT64_UNIT))) + _up(err_e * (1 + 4 * FLOAT64_UNIT)))
    return _down(_down(e) - err), c


def _keep(c: np.ndarray) -> np.ndarray:
    """(B, n) the inputs kept: not the smallest ones summing to at most ``DROP_SHARE`` of the
    total, not past the ``MAX_DIMS`` largest, never a zero coefficient."""
    order = np.argsort(c, axis=1, kind="stable")
    sorted_c = np.take_along_axis(c, order, axis=1)
    total = sorted_c.sum(axis=1, keepdims=True)
    dropped = np.cumsum(sorted_c, axis=1) <= DROP_SHARE * total
    dropped |= sorted_c <= 0
    n = c.shape[1]
    if n > MAX_DIMS:
        dropped[:, : n - MAX_DIMS] = True
    kept = np.empty_like(dropped)
    np.put_along_axis(kept, order, ~dropped, axis=1)
    return kept


def _share(c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(B,) lower bounds of ``vol{t in [0,1]^d : c . t > s}``; ``c`` (B, d) > 0 floats."""
    d = c.shape[1]
    # scale by a power of two (exact): the largest coefficient in [1, 2)
    shift = np.frexp(c.max(axis=1))[1] - 1
    c = np.ldexp(c, -shift[:, None])
    s = np.ldexp(s, -shift)
    total = c.sum(axis=1)
    g_sum = gamma(d, FLOAT64_UNIT)
    err_total = g_sum * total
    share = np.zeros(c.shape[0])
    share[s < 0] = 1.0
    live = (s >= 0) & (s < _up(total + err_total))
    low_side = live & (s <= 0.5 * total)
    if low_side.any():  # 1 - F(s)
        f, err = _cdf(c[low_side], s[low_side])
        share[low_side] = _down(1.0 - _up(f + err))
    high = live & ~low_side
    if high.any():  # F(C - s), with C - s rounded down
        arg = _down(_down(total[high] - s[high]) - _up(err_total[high] + g_sum * s[high]))
        f, err = _cdf(c[high], np.maximum(arg, 0.0))
        share[high] = _down(f - err)
    return np.where(np.isfinite(share), share, 0.0)


def _cdf(c: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F, err): ``F(s) = vol{t in [0,1]^d : c . t <= s}`` by inclusion-exclusion over the
    vertices, in float64, and a bound of ``|F - exact|``; ``s >= 0``, ``c`` in (0, 2)."""
    d = c.shape[1]
    u = FLOAT64_UNIT
    vertices = ((np.arange(2**d)[:, None] >> np.arange(d)) & 1).astype(np.float64)  # (V, d)
    sign = np.where(vertices.sum(axis=1) % 2 == 0, 1.0, -1.0)
    partial = c @ vertices.T  # (B, V): sums of d terms at most, exact up to gamma(d)
    base = s[:, None] - partial
    scale = np.abs(s)[:, None] + c.sum(axis=1, keepdims=True)
    delta = gamma(d + 2, u) * scale  # |base - exact| (sum, subtraction)
    pos = np.maximum(base, 0.0)
    top = pos + delta  # >= both the computed and the exact clipped base
    power, top_pow = pos.copy(), top.copy()
    for _ in range(d - 2):  # pos^(d-1) and top^(d-1): relative error gamma(d - 2) each
        power *= pos
        top_pow *= top
    if d == 1:
        top_pow = np.ones_like(top)
    else:
        power *= pos  # pos^d: gamma(d - 1)
    # |pos^d - exact^d| <= d delta top^(d-1) (the base's error) + gamma(d-1) top^d (powers);
    # top_pow's own rounding is covered by using gamma(d) and the final (1 + 4 g) factor
    term_err = np.where(base + delta > 0, (d * delta + gamma(d, u) * top) * top_pow, 0.0)
    total = (sign * power).sum(axis=1)
    n_terms = vertices.shape[0]
    sum_err = gamma(n_terms, u) * power.sum(axis=1) + term_err.sum(axis=1)
    denom = math.factorial(d) * np.prod(c, axis=1)  # d roundings: relative gamma(d + 1)
    f = total / denom
    g = gamma(d + 3, u)
    err = sum_err / denom * (1 + 4 * g) + np.abs(f) * g
    return f, _up(err * (1 + 4 * u) + _TINY)
