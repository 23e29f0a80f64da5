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
"""

from __future__ import annotations

import math

import numpy as np

from ivspec.floats import FLOAT64_UNIT, gamma

MAX_DIMS = 12
"""Most inputs kept in the closed form (2**MAX_DIMS vertex terms per box)."""
DROP_SHARE = 2.0**-10
"""Inputs whose coefficients together are at most this share of the total are dropped."""
MAX_TERMS = 2**22
"""Most vertex terms computed at once (boxes x vertices), to bound memory."""
_TINY = 2.0**-1000
"""An absolute error term per rounded quantity, for gradual underflow (generous)."""


def _down(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, -np.inf)


def _up(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, np.inf)


def positive_share(
    coef: np.ndarray, const: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """(B,) sound lower bounds in [0, 1] of the share of box ``[lo[b], hi[b]]`` where
    ``coef[b] . x + const[b] > 0``; ``coef``, ``lo``, ``hi`` (B, n), ``const`` (B,)."""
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
