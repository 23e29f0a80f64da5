"""The whole symbolic bound of a ReLU network in one compiled pass per box.

``bounds._symbolic`` bounds a chunk of boxes layer by layer in numpy: BLAS GEMMs over
the chunk with numba steps between them, some 650 numpy calls per 128 boxes, which hold
the GIL between them. For a network whose hidden activations are all ReLU (the last
layer being the folded atoms), :func:`symbolic_relu` computes the same bound one box at a
time inside one numba function that releases the GIL: the same operations
(docs/soundness.md §5), each term rounded exactly as there, the sums in another order,
which every bound of §5 allows (``gamma_n`` covers any order of an ``n``-term sum). Three
things differ, none of which changes how a bound is computed:

- the hidden neurons that get backward rows: without a prior every one, on every box;
  with a prior every one except those it knows and that are stable on the box (numpy: the
  neurons loose on some box of the chunk). More rows tighten the next layer's interval
  step, which almost always tightens what follows; not always, since the adaptive lower
  slope of a neuron can flip (ACAS Xu 3_3, no prior: atom bounds tighter on 58% of boxes,
  looser on 0.17%);
- products with a zero factor (an inactive neuron's slope) are skipped, which is exact;
- the first step of a pass, whose rows are ``+w`` and ``-w`` for each start row ``w``,
  computes the terms of the stable neurons once: there ``Lambda'`` of the ``-w`` row is
  exactly minus that of the ``+w`` row (one slope), so are its products, and the sum of
  the negated terms is the negated sum. The unstable neurons' terms are added after, per
  row: one more summation order.

:func:`plan` computes the numpy pass's rounding constants with the same expressions; the
tests compare every result with the numpy pass (equal to 1e-11 relative, which a changed
error term would break) and sample it against onnxruntime like every bound.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass

import numba
import numpy as np

from ivspec.floats import FLOAT64_SUBNORMAL, FLOAT64_TINY, FLOAT64_UNIT, bump_factor, gamma

_OPTS = {"cache": True, "nogil": True, "fastmath": False}
_NEXT = 2.0**-53 + 2.0**-105


@dataclass(frozen=True, eq=False)
class Plan:
    """An engine network's arrays and rounding constants, packed flat for the kernel.

    Layer k maps ``sizes[k]`` inputs to ``sizes[k + 1]`` outputs; its weight is
    ``weight[w_at[k]:w_at[k + 1]]`` read as (out, in), and ``weight_t`` the same
    transposed; the vectors (bias, error, interval constant) start at ``v_at[k]``.
    """

    sizes: np.ndarray  # (L + 1,) int64
    w_at: np.ndarray  # (L + 1,) int64
    v_at: np.ndarray  # (L + 1,) int64
    weight: np.ndarray
    weight_t: np.ndarray
    err_t: np.ndarray  # general-form layers' error per unit |a|, transposed (else zeros)
    bias: np.ndarray
    err_b: np.ndarray
    const: np.ndarray  # the interval step's constant error per output
    scalars: np.ndarray  # (L, N_SCALARS) float64, see _S_* below
    walk: np.ndarray  # (L, 2) float64: a pass from layer k: final bump factor, gamma
    glob: np.ndarray  # (7,) float64: limit, gamma_{n0+3}, (2 n0 + 4) tiny, bump factors
    # for 1, 3, 4 and 8 roundings


# per-layer scalars
_S_SCALE = 0  # err_rel of a scale-form layer, NaN for the general form
_S_S1 = 1  # the interval step's factors of r and |c| (the general form: -, s2)
_S_S2 = 2
_S_WIDEN = 3
_S_PEAK = 4
_S_PEAK_BIAS = 5
_S_BUMP_IN = 6  # bump factor for n_in roundings
_S_G_STEP = 7  # gamma_{n_in + n_out + 2}
_S_G_BIAS = 8  # gamma_{n_out + 2}
_S_TINY_STEP = 9  # (2 n_in + 4) tiny
_S_TINY_ROW = 10  # (n_in + n_out + 4) tiny
_S_G_OFF = 11  # 2 gamma_{n_out + 3}
_S_BUMP_SPREAD = 12  # bump factor for a sum of n_in + n_out + 1 terms
N_SCALARS = 13


MAX_WIDTH = 512
"""Widest layer :func:`supports` accepts: the scratch matrices are (2 width)^2 a call, and
wide layers are what the numpy pass's BLAS GEMMs run best."""


def supports(layers) -> bool:
    """Whether :func:`symbolic_relu` handles these engine layers: every hidden activation
    ReLU, the last one none, two layers at least, none wider than ``MAX_WIDTH``."""
    return (
        len(layers) >= 2
        and all(layer.relu for layer in layers[:-1])
        and layers[-1].activation.is_identity
        and max(max(layer.n_in, layer.n_out) for layer in layers) <= MAX_WIDTH
    )


def work_per_box(layers) -> int:
    """Backward-pass multiply-adds of one box with every neuron unstable: the rows ``+-``
    each output of layer k, walked through every layer before it."""
    total = 1
    for k in range(1, len(layers)):
        behind = sum(layer.n_in * layer.n_out for layer in layers[:k])
        total += 2 * layers[k].n_out * behind
    return total


def plan(layers) -> Plan:
    """Pack engine layers (``bounds.EngineLayer``) for the kernel, with the constants
    ``bounds`` computes for them (the same expressions)."""
    n_layers = len(layers)
    sizes = np.array([layers[0].n_in] + [layer.n_out for layer in layers], dtype=np.int64)
    w_at = np.concatenate([[0], np.cumsum([layer.weight.size for layer in layers])])
    v_at = np.concatenate([[0], np.cumsum([layer.n_out for layer in layers])])
    scalars = np.zeros((n_layers, N_SCALARS))
    consts, err_ws = [], []
    max_in = max(layer.n_in for layer in layers)
    walk = np.zeros((n_layers, 2))
    for k, layer in enumerate(layers):
        n, m = layer.n_in, layer.n_out
        gc = gamma(n + 1, FLOAT64_UNIT)
        consts.append(
            bump_factor(4) * (layer.err_b + gc * np.abs(layer.bias) + (2 * n + 4) * FLOAT64_TINY)
            + FLOAT64_SUBNORMAL
        )
        s = scalars[k]
        if layer.scale is not None:
            chain = n + 6
            s[_S_SCALE] = layer.scale
            s[_S_S1] = float(np.nextafter(1.0 + layer.scale, np.inf))
            s[_S_S2] = float(np.nextafter(layer.scale + gc, np.inf))
            err_ws.append(np.zeros(layer.weight.size))
        else:
            chain = 2 * n + 6
            s[_S_SCALE] = np.nan
            s[_S_S2] = float(np.nextafter(gc, np.inf))
            err_ws.append(np.asarray(layer.err_w, dtype=np.float64).T.ravel())
        s[_S_WIDEN] = float(np.nextafter(1.0 + 2.0 * gamma(chain, FLOAT64_UNIT), np.inf))
        s[_S_PEAK], s[_S_PEAK_BIAS] = layer.peak, layer.peak_bias
        s[_S_BUMP_IN] = bump_factor(n)
        s[_S_G_STEP] = gamma(n + m + 2, FLOAT64_UNIT)
        s[_S_G_BIAS] = gamma(m + 2, FLOAT64_UNIT)
        s[_S_TINY_STEP] = (2 * n + 4) * FLOAT64_TINY
        s[_S_TINY_ROW] = (n + m + 4) * FLOAT64_TINY
        s[_S_G_OFF] = 2.0 * gamma(m + 3, FLOAT64_UNIT)
        s[_S_BUMP_SPREAD] = bump_factor(n + m + 1)
        steps = 1 + 2 * k  # a pass from layer k: the unit rows, two per step back
        walk[k] = bump_factor(4 * steps + max_in), gamma(2 * steps + 4, FLOAT64_UNIT)
    n0 = layers[0].n_in
    f64 = np.float64
    return Plan(
        sizes=sizes,
        w_at=w_at.astype(np.int64),
        v_at=v_at.astype(np.int64),
        weight=np.concatenate([np.asarray(x.weight, f64).ravel() for x in layers]),
        weight_t=np.concatenate([np.asarray(x.weight, f64).T.ravel() for x in layers]),
        err_t=np.concatenate(err_ws),
        bias=np.concatenate([np.asarray(x.bias, f64) for x in layers]),
        err_b=np.concatenate([np.asarray(x.err_b, f64) for x in layers]),
        const=np.concatenate(consts),
        scalars=scalars,
        walk=walk,
        glob=np.array(
            [0.0, gamma(n0 + 3, FLOAT64_UNIT), (2 * n0 + 4) * FLOAT64_TINY]
            + [bump_factor(ops) for ops in (1, 3, 4, 8)]
        ),
    )


def symbolic_relu(p: Plan, lo, hi, limit: float, prior=None, linear: bool = True):
    """(lower, upper, |Lambda| at the input, (lower coef, lower const, upper coef, upper
    const), hidden (lower, upper)) on the fed boxes ``[lo, hi]``: ``bounds._symbolic``'s
    results, ``prior`` as there, with ``linear`` the linear functions of the fed input (void
    rows: coefficients 0 and the constant bound), else None.

    Every hidden neuron gets backward rows on every box, except, with a ``prior``, a neuron
    the prior knows (finite bounds) and that is stable on the box after the intersection
    (``l >= 0`` or ``u <= 0``): a child's parent already holds it tight, and the rows
    would only tighten the next interval step (ACAS Xu 3_3 prop 2 in decide mode: 4.6 s
    against 7.9 s with rows for every neuron). A prior that knows nothing changes
    nothing."""
    lo = np.ascontiguousarray(lo, dtype=np.float64)
    hi = np.ascontiguousarray(hi, dtype=np.float64)
    b, n0 = lo.shape
    m = int(p.sizes[-1])
    h = int(p.v_at[-2])
    fn = (b, m, n0) if linear else (0, m, n0)
    out = (
        np.empty((b, m)),
        np.empty((b, m)),
        np.empty((b, n0)),
        np.empty(fn),
        np.empty(fn[:2]),
        np.empty(fn),
        np.empty(fn[:2]),
        np.empty((b, h)),
        np.empty((b, h)),
    )
    has_prior = prior is not None
    if has_prior:
        plo = np.ascontiguousarray(prior[0], dtype=np.float64)
        phi = np.ascontiguousarray(prior[1], dtype=np.float64)
    else:
        plo = phi = np.empty((b, 0))
    glob = p.glob.copy()
    glob[0] = limit
    _bound(
        lo, hi, has_prior, plo, phi, p.sizes, p.w_at, p.v_at, p.weight,
        p.weight_t, p.err_t, p.bias, p.err_b, p.const, p.scalars, p.walk, glob, *out,
    )  # fmt: skip
    lower, upper, lam_in, lc, lk, uc, uk, hid_lo, hid_hi = out
    return lower, upper, lam_in, (lc, lk, uc, uk) if linear else None, (hid_lo, hid_hi)


@numba.njit(inline="always", **_OPTS)
def _bumped(x, factor):  # pragma: no cover - compiled
    """``floats.bump``: ``x * factor + 2^-1074``."""
    return x * factor + FLOAT64_SUBNORMAL


@numba.njit(inline="always", **_OPTS)
def _next_up(x):  # pragma: no cover - compiled
    """``np.nextafter(x, inf)``, exactly: for ``2^-969 <= |x| <= 1.7e308`` the sum
    ``x + fl(|x| (2^-53 + 2^-105))``, whose increment lies strictly between half and one
    and a half of the spacing at ``x`` (so it rounds to the next float); else the library
    call (the test compares them on every binade's edges)."""
    a = abs(x)
    if a >= 2.0**-969 and a <= 1.7e308:
        return x + a * _NEXT
    return np.nextafter(x, np.inf)


@numba.njit(inline="always", **_OPTS)
def _next_down(x):  # pragma: no cover - compiled
    """``np.nextafter(x, -inf)``, exactly (as :func:`_next_up`)."""
    a = abs(x)
    if a >= 2.0**-969 and a <= 1.7e308:
        return x - a * _NEXT
    return np.nextafter(x, -np.inf)


@numba.njit(inline="always", **_OPTS)
def _fmax(a, b):  # pragma: no cover - compiled
    """``np.fmax``: a NaN is no information."""
    if a != a:
        return b
    if b != b:
        return a
    return a if a >= b else b


@numba.njit(inline="always", **_OPTS)
def _fmin(a, b):  # pragma: no cover - compiled
    """``np.fmin`` (negation is exact)."""
    return -_fmax(-a, -b)


@numba.njit(inline="always", **_OPTS)
def _nmax(a, b):  # pragma: no cover - compiled
    """``np.maximum``: NaN propagates."""
    if a != a or b != b:
        return a + b
    return a if a >= b else b


@numba.njit(inline="always", **_OPTS)
def _nmin(a, b):  # pragma: no cover - compiled
    """``np.minimum`` (negation is exact)."""
    return -_nmax(-a, -b)


@numba.njit(**_OPTS)
def _bound(
    lo, hi, has_prior, plo, phi, sizes, w_at, v_at, weight, weight_t, err_t,
    bias, err_b, const, scalars, walk, glob,
    lower, upper, lam_in, lc, lk, uc, uk, hid_lo, hid_hi,
):  # fmt: skip  # pragma: no cover - compiled
    """``bounds._symbolic`` box by box (module docstring); the arguments are a
    :class:`Plan`'s, the outputs :func:`symbolic_relu`'s."""
    n_box, n0 = lo.shape
    n_layers = sizes.shape[0] - 1
    last = n_layers - 1
    width = 0
    for k in range(n_layers + 1):
        width = max(width, sizes[k])
    n_hidden = v_at[last]
    limit, g_in, tiny_in = glob[0], glob[1], glob[2]
    bump1, bump3, bump4, bump8 = glob[3], glob[4], glob[5], glob[6]
    # per box: every neuron's bounds, hidden ones' relaxation (flat, at v_at offsets)
    zlo = np.empty(v_at[-1])
    zhi = np.empty(v_at[-1])
    ls = np.empty(n_hidden)
    us = np.empty(n_hidden)
    off = np.empty(n_hidden)
    eta = np.empty(n_hidden)
    tiny = np.empty(n_layers)
    a_lo = np.empty(width)
    a_hi = np.empty(width)
    a_max = np.empty(width)
    c = np.empty(width)
    t = np.empty(width)
    eps = np.empty(width)
    wa = np.empty(width)
    c0 = np.empty(n0)
    r0 = np.empty(n0)
    acc = np.empty((5, width))
    rows = 2 * width
    work = _Work(
        np.empty((rows, rows)), np.empty((rows, rows)), np.empty((width, width)),
        np.empty((width, rows)), np.empty((width, rows)), np.empty(width, dtype=np.int64),
        np.empty(width, dtype=np.int64),
        np.empty(rows), np.empty(rows), np.empty(rows), np.empty(rows),
        np.empty(rows), np.empty(rows), np.empty(rows), np.empty(rows), np.empty(rows),
        np.empty(rows), np.empty(rows), np.empty(n0),
    )  # fmt: skip
    m_res = work.m_cur
    cols = False
    sel = np.empty(width, dtype=np.int64)
    every = np.arange(width)
    for b in range(n_box):
        bad = False
        for d in range(n0):
            x_lo = lo[b, d]
            x_hi = hi[b, d]
            a_lo[d] = x_lo
            a_hi[d] = x_hi
            a_max[d] = _nmax(abs(x_lo), abs(x_hi))
            cc = (x_lo + x_hi) * 0.5
            dd = _nmax(x_hi - cc, cc - x_lo)
            c0[d] = cc
            r0[d] = _next_up(dd) if dd > 0.0 else 0.0
        for k in range(n_layers):
            n_in = sizes[k]
            n_out = sizes[k + 1]
            vk = v_at[k]
            sc = scalars[k]
            top = 0.0
            for d in range(n_in):
                top = _nmax(top, a_max[d])
            if not top * sc[_S_PEAK] + sc[_S_PEAK_BIAS] <= limit:  # bounds.may_overflow
                bad = True
                break
            _interval_step(k, sizes, w_at, v_at, weight_t, err_t, bias, err_b, const, sc,
                           bump1, bump3, a_lo, a_hi, a_max, c, t, eps, wa, zlo, zhi,
                           acc)  # fmt: skip
            if has_prior and k < last:
                for i in range(n_out):
                    zlo[vk + i] = _fmax(zlo[vk + i], plo[b, vk + i])
                    zhi[vk + i] = _fmin(zhi[vk + i], phi[b, vk + i])
            # the outputs that get backward rows: every atom; a hidden neuron unless the
            # prior knows it and it is stable on the box
            n_sel = n_out
            if has_prior and k < last:
                n_sel = 0
                for i in range(n_out):
                    j = vk + i
                    known = plo[b, j] > -np.inf and phi[b, j] < np.inf  # NaN: unknown
                    if not known or (zlo[j] < 0.0 and zhi[j] > 0.0):
                        sel[n_sel] = i
                        n_sel += 1
            else:
                sel[:n_out] = every[:n_out]
            if k > 0 and n_sel > 0:  # a backward pass from those outputs to the input
                m_res, cols = _walk(k, sel, n_sel, sizes, w_at, v_at, weight, weight_t, bias,
                                    scalars, walk, ls, us, off, eta, tiny, eps, c0, r0, g_in,
                                    tiny_in, bump4, work)  # fmt: skip
                for r in range(n_sel):
                    i = sel[r]
                    zlo[vk + i] = _nmax(zlo[vk + i], work.low[r])
                    zhi[vk + i] = _nmin(zhi[vk + i], -work.low[n_sel + r])
            for i in range(n_out):
                if not np.isfinite(zhi[vk + i] - zlo[vk + i]):
                    bad = True
            if bad or k == last:
                break
            # the relaxation (kernels._relax_relu), the step error (bounds._step_error),
            # the rows' underflow allowance, and the next layer's input
            grow = 1.0 + 4.0 * FLOAT64_UNIT
            spread = 1.0
            for d in range(n_in):
                spread += a_max[d]
            for i in range(n_out):
                j = vk + i
                l_i = zlo[j]
                h_i = zhi[j]
                if l_i >= 0.0:
                    ls[j] = 1.0
                    us[j] = 1.0
                    off[j] = 0.0
                elif l_i < 0.0 and h_i > 0.0:
                    s = _next_up(_next_up(h_i / (h_i - l_i) * grow))
                    ls[j] = 1.0 if h_i > -l_i else 0.0
                    us[j] = s
                    off[j] = s * -l_i
                else:
                    ls[j] = 0.0
                    us[j] = 0.0
                    off[j] = 0.0
                z_max = _nmax(abs(l_i), abs(h_i))
                spread += z_max
                eta[j] = _bumped(
                    eps[i]
                    + sc[_S_G_STEP] * wa[i]
                    + sc[_S_G_BIAS] * abs(bias[j])
                    + 2.0 * FLOAT64_UNIT * z_max
                    + sc[_S_TINY_STEP],
                    bump8,
                )
            tiny[k] = _bumped(sc[_S_TINY_ROW] * _bumped(spread, sc[_S_BUMP_SPREAD]), bump4)
            for i in range(n_out):
                a_lo[i] = max(zlo[vk + i], 0.0)
                a_hi[i] = max(zhi[vk + i], 0.0)
                a_max[i] = a_hi[i]
        _write_box(b, bad, sizes, v_at, n_hidden, zlo, zhi, m_res, cols, work,
                   lower, upper, lam_in, lc, lk, uc, uk, hid_lo, hid_hi)  # fmt: skip


_Work = namedtuple(
    "_Work",
    "m_cur m_new shared lam_s lam_u idx_s idx_u kappa k_abs err low konst d_o d_lb d_e o_row"
    " lb_row e_row abs_sum",
)
"""A box's scratch arrays for :func:`_walk`."""


@numba.njit(**_OPTS)
def _interval_step(
    k, sizes, w_at, v_at, weight_t, err_t, bias, err_b, const, sc, bump1, bump3,
    a_lo, a_hi, a_max, c, t, eps, wa, zlo, zhi, acc,
):  # fmt: skip  # pragma: no cover - compiled
    """Layer k's interval step (``bounds._interval_step``: the scale form fused as
    ``kernels._enclose64``/``_outward64``, or the general form) into ``zlo``/``zhi``, and
    its network error ``eps`` with ``wa = |W| a_max`` (``bounds._network_error``)."""
    n_in = sizes[k]
    n_out = sizes[k + 1]
    wk = w_at[k]
    vk = v_at[k]
    scale = sc[_S_SCALE]
    general = scale != scale
    s1, s2 = sc[_S_S1], sc[_S_S2]
    for d in range(n_in):
        x_lo = a_lo[d]
        x_hi = a_hi[d]
        cc = (x_lo + x_hi) * 0.5
        d1 = x_hi - cc
        d2 = cc - x_lo
        c[d] = cc
        if general:  # reference.enclose_box; t holds r
            dd = _nmax(d1, d2)
            t[d] = _next_up(dd) if dd > 0.0 else 0.0
        else:  # kernels._enclose64
            dd = d1 if d1 >= d2 else d2
            r = _next_up(dd) if dd > 0.0 and d1 == d1 and d2 == d2 else 0.0
            t[d] = s1 * r + s2 * abs(cc)
    widen = sc[_S_WIDEN]
    bump_in = sc[_S_BUMP_IN]
    # sums along the inputs, every output at once (inner loops along the outputs, on row
    # views: a computed flat index keeps LLVM from vectorising them)
    wt = weight_t[wk : wk + n_in * n_out].reshape((n_in, n_out))
    et = err_t[wk : wk + n_in * n_out].reshape((n_in, n_out))
    s_c, s_t, s_a, s_u, s_e = acc[0], acc[1], acc[2], acc[3], acc[4]
    for i in range(n_out):
        s_c[i] = 0.0
        s_t[i] = 0.0
        s_a[i] = 0.0
        s_u[i] = 0.0
        s_e[i] = 0.0
    d = 0
    while d < n_in:  # four inputs at a time (an order of the sums like any other)
        step = 4 if d + 4 <= n_in else 1
        if general:
            for e in range(d, d + step):
                cd = c[e]
                td = t[e]
                ad = a_max[e]
                rd = td + s2 * abs(cd)
                ud = abs(cd) + td
                w_row = wt[e]
                e_row = et[e]
                for i in range(n_out):
                    w = w_row[i]
                    aw = abs(w)
                    ew = e_row[i]
                    s_c[i] += cd * w
                    s_t[i] += rd * aw
                    s_u[i] += ud * ew
                    s_a[i] += ad * aw
                    s_e[i] += ad * ew
        elif step == 4:
            c0, c1, c2, c3 = c[d], c[d + 1], c[d + 2], c[d + 3]
            t0, t1, t2, t3 = t[d], t[d + 1], t[d + 2], t[d + 3]
            a0, a1, a2, a3 = a_max[d], a_max[d + 1], a_max[d + 2], a_max[d + 3]
            w0, w1, w2, w3 = wt[d], wt[d + 1], wt[d + 2], wt[d + 3]
            for i in range(n_out):
                x0, x1, x2, x3 = w0[i], w1[i], w2[i], w3[i]
                y0, y1, y2, y3 = abs(x0), abs(x1), abs(x2), abs(x3)
                s_c[i] += (c0 * x0 + c1 * x1) + (c2 * x2 + c3 * x3)
                s_t[i] += (t0 * y0 + t1 * y1) + (t2 * y2 + t3 * y3)
                s_a[i] += (a0 * y0 + a1 * y1) + (a2 * y2 + a3 * y3)
        else:
            cd = c[d]
            td = t[d]
            ad = a_max[d]
            w_row = wt[d]
            for i in range(n_out):
                w = w_row[i]
                aw = abs(w)
                s_c[i] += cd * w
                s_t[i] += td * aw
                s_a[i] += ad * aw
        d += step
    for i in range(n_out):
        cz = s_c[i] + bias[vk + i]
        wa[i] = _bumped(s_a[i], bump_in)
        if general:
            rad = ((s_t[i] + s_u[i]) + const[vk + i]) * widen
            eps[i] = _bumped(_bumped(s_e[i], bump_in) + err_b[vk + i], bump1)
        else:
            rad = (s_t[i] + const[vk + i]) * widen
            eps[i] = _bumped(scale * wa[i] + err_b[vk + i], bump3)
        zlo[vk + i] = _next_down(cz - rad)
        zhi[vk + i] = _next_up(cz + rad)


@numba.njit(**_OPTS)
def _walk(
    k, sel, n_sel, sizes, w_at, v_at, weight, weight_t, bias, scalars, walk, ls, us, off,
    eta, tiny, eps, c0, r0, g_in, tiny_in, bump4, work,
):  # fmt: skip  # pragma: no cover - compiled
    """``bounds._walk`` of the rows ``+-`` the outputs ``sel[:n_sel]`` of layer k back to the
    input.

    ``work.low`` gets the lower bounds of the ``+`` rows then of the ``-`` rows,
    ``work.konst`` their constants, ``work.abs_sum`` the sum of ``|M|`` over the rows.
    Returns (the array holding the rows' coefficients at the input, whether it holds them
    as columns). The first step keeps the rows as columns when there are many against
    the width behind (``2 n_sel >= n_{k-1}``), so its inner loops run along the rows, else
    along the neurons; the steps after it always hold them as columns."""
    big = 2 * n_sel
    vk = v_at[k]
    cols = big >= sizes[k - 1]
    for r in range(n_sel):
        i = sel[r]
        work.kappa[r] = bias[vk + i]
        work.kappa[n_sel + r] = -bias[vk + i]
        work.k_abs[r] = abs(bias[vk + i])
        work.k_abs[n_sel + r] = work.k_abs[r]
        work.err[r] = eps[i]
        work.err[n_sel + r] = eps[i]
    m_cur, m_new = work.m_cur, work.m_new
    _first_step(k, sel, n_sel, cols, sizes, w_at, v_at, weight, weight_t, bias, ls, us, off,
                eta, work, m_new)  # fmt: skip
    _add_step(k - 1, big, scalars, tiny, work)
    m_cur, m_new = m_new, m_cur
    if k > 1 and not cols:  # the other steps run along the rows
        n_j = sizes[k - 1]
        for q in range(big):
            for d in range(n_j):
                m_new[d, q] = m_cur[q, d]
        m_cur, m_new = m_new, m_cur
        cols = True
    for j in range(k - 2, -1, -1):
        _step(j, big, sizes, w_at, v_at, weight, bias, ls, us, off, eta, work, m_cur, m_new)
        _add_step(j, big, scalars, tiny, work)
        m_cur, m_new = m_new, m_cur
    # at the input (kernels._input_rows, then the total error of bounds._walk)
    n0 = c0.shape[0]
    spread = 1.0
    for d in range(n0):
        spread += abs(c0[d]) + r0[d]
        work.abs_sum[d] = 0.0
    s_c, s_r, s_m = work.o_row, work.lb_row, work.e_row
    for q in range(big):
        s_c[q] = 0.0
        s_r[q] = 0.0
        s_m[q] = 0.0
    if cols:
        for d in range(n0):
            cd = c0[d]
            rd = r0[d]
            gd = abs(cd) + rd
            src = m_cur[d]
            for q in range(big):
                v = src[q]
                a = abs(v)
                s_c[q] += v * cd
                s_r[q] += a * rd
                s_m[q] += a * gd
            total_d = 0.0
            for q in range(big):
                total_d += abs(src[q])
            work.abs_sum[d] = total_d
    else:
        for q in range(big):
            src = m_cur[q]
            for d in range(n0):
                v = src[d]
                a = abs(v)
                s_c[q] += v * c0[d]
                s_r[q] += a * r0[d]
                s_m[q] += a * (abs(c0[d]) + r0[d])
                work.abs_sum[d] += a
    fin_bump, g_steps = walk[k, 0], walk[k, 1]
    for q in range(big):
        lin = s_c[q] - s_r[q]
        kq = work.kappa[q]
        total = _bumped(
            _bumped(work.err[q], fin_bump)
            + g_in * s_m[q]
            + tiny_in * spread
            + g_steps * (work.k_abs[q] + abs(lin) + abs(kq)),
            bump4,
        )
        work.low[q] = _next_down(kq + lin - total)
        work.konst[q] = _next_down(kq - total)
    return m_cur, cols


@numba.njit(inline="always", **_OPTS)
def _add_step(j, big, scalars, tiny, work):  # pragma: no cover - compiled
    """After a step across layer j (its sums in ``work.o``/``d_lb``/``d_e`` per row): the
    constants, their magnitudes and the error, as ``bounds._walk`` adds them."""
    g_off = scalars[j][_S_G_OFF]
    for q in range(big):
        o = work.d_o[q]
        lb = work.d_lb[q]
        work.kappa[q] += o + lb
        work.k_abs[q] += abs(o) + abs(lb)
        work.err[q] = (work.err[q] + (work.d_e[q] + g_off * abs(o))) + tiny[j]


@numba.njit(**_OPTS)
def _first_step(
    k, sel, n_sel, cols, sizes, w_at, v_at, weight, weight_t, bias, ls, us, off, eta, work,
    m_new,
):  # fmt: skip  # pragma: no cover - compiled
    """The step across layer ``k - 1`` of the start rows ``+w``/``-w`` (``w`` the rows
    ``sel[:n_sel]`` of layer k's weight): ``kernels._relax_rows`` then ``lam @ W``, into
    ``m_new`` (rows as columns with ``cols``) and the per-row sums
    ``work.d_o``/``d_lb``/``d_e``. A stable neuron (one slope, no offset) has the ``-w``
    row's terms exactly minus the ``+w`` row's: they are summed once (``work.shared``,
    ``work.lb_row``, ``work.e_row``)."""
    n_out = n_sel  # rows of each sign
    big = 2 * n_out
    j = k - 1
    n_k = sizes[k]
    n_j = sizes[j]
    vj = v_at[j]
    w_j = weight[w_at[j] : w_at[j + 1]].reshape((n_k, n_j))
    wt_k = weight_t[w_at[k] : w_at[k + 1]].reshape((n_k, sizes[k + 1]))  # row p: W_k[:, p]
    shared = work.shared
    lb_row, e_row = work.lb_row, work.e_row
    d_o, d_lb, d_e = work.d_o, work.d_lb, work.d_e
    lam_s, lam_u, idx_s, idx_u = work.lam_s, work.lam_u, work.idx_s, work.idx_u
    lb_row[:] = 0.0
    e_row[:] = 0.0
    d_o[:] = 0.0
    d_lb[:] = 0.0
    d_e[:] = 0.0
    n_s = 0
    n_u = 0
    for p in range(n_k):  # each live neuron's lam on every row, and the per-row sums
        jp = vj + p
        slo = ls[jp]
        sup = us[jp]
        bp = bias[jp]
        ep = eta[jp]
        col = wt_k[p]
        if slo == sup and off[jp] == 0.0:  # stable: one slope, no offset
            if slo == 0.0:
                continue  # inactive: every term is 0 (the weights are finite)
            lam = lam_s[n_s]
            idx_s[n_s] = p
            n_s += 1
            for i in range(n_out):  # the gather apart, so that the loop below vectorises
                lam[i] = col[sel[i]]
            for i in range(n_out):
                lp = lam[i] * slo
                lam[i] = lp
                lb_row[i] += lp * bp
                e_row[i] += abs(lp) * ep
        else:
            lam = lam_u[n_u]
            idx_u[n_u] = p
            n_u += 1
            op = off[jp]
            for i in range(n_out):
                lam[i] = col[sel[i]]
            for i in range(n_out):
                w = lam[i]
                mw = -w
                lp = w * slo if w >= 0.0 else w * sup
                lm = mw * slo if mw >= 0.0 else mw * sup
                lam[i] = lp
                lam[n_out + i] = lm
                d_o[i] += min(w, 0.0) * op
                d_o[n_out + i] += min(mw, 0.0) * op
                d_lb[i] += lp * bp
                d_lb[n_out + i] += lm * bp
                d_e[i] += abs(lp) * ep
                d_e[n_out + i] += abs(lm) * ep
    if cols:
        _accumulate_cols(shared, lam_s, idx_s, n_s, n_out, w_j, n_j)
        _accumulate_cols(m_new, lam_u, idx_u, n_u, big, w_j, n_j)
        for d in range(n_j):  # the stable terms, once for each sign
            src = shared[d]
            target = m_new[d]
            for i in range(n_out):
                target[i] = src[i] + target[i]
                target[n_out + i] = -src[i] + target[n_out + i]
    else:
        _accumulate_rows(shared, lam_s, idx_s, n_s, n_out, w_j, n_j)
        _accumulate_rows(m_new, lam_u, idx_u, n_u, big, w_j, n_j)
        for i in range(n_out):
            src = shared[i]
            plus = m_new[i]
            minus = m_new[n_out + i]
            for d in range(n_j):
                plus[d] = src[d] + plus[d]
                minus[d] = -src[d] + minus[d]
    for i in range(n_out):
        d_lb[i] = lb_row[i] + d_lb[i]
        d_lb[n_out + i] = -lb_row[i] + d_lb[n_out + i]
        d_e[i] = e_row[i] + d_e[i]
        d_e[n_out + i] = e_row[i] + d_e[n_out + i]


@numba.njit(**_OPTS)
def _step(j, big, sizes, w_at, v_at, weight, bias, ls, us, off, eta, work, m_cur, m_new):
    # pragma: no cover - compiled
    """A step across layer j of the ``big`` rows ``m_cur`` (held as columns):
    ``kernels._relax_rows`` then ``lam @ W_j``, into ``m_new`` and the per-row sums
    ``work.d_o``/``d_lb``/``d_e``. An inactive neuron (slopes and offset 0) and one whose
    ``lam`` is 0 on every row add nothing (skipped; a NaN is not 0)."""
    n_j = sizes[j]
    n_p = sizes[j + 1]
    vj = v_at[j]
    w_j = weight[w_at[j] : w_at[j + 1]].reshape((n_p, n_j))
    lam_u, idx_u = work.lam_u, work.idx_u
    d_o, d_lb, d_e = work.d_o, work.d_lb, work.d_e
    d_o[:] = 0.0
    d_lb[:] = 0.0
    d_e[:] = 0.0
    n_u = 0
    for p in range(n_p):
        jp = vj + p
        slo = ls[jp]
        sup = us[jp]
        op = off[jp]
        if slo == 0.0 and sup == 0.0 and op == 0.0:
            continue  # inactive: its output is 0 on the box, so are its terms, whatever the rows
        bp = bias[jp]
        ep = eta[jp]
        src = m_cur[p]
        lam = lam_u[n_u]
        live = False
        for q in range(big):
            v = src[q]
            lp = v * slo if v >= 0.0 else v * sup
            lam[q] = lp
            d_o[q] += min(v, 0.0) * op
            d_lb[q] += lp * bp
            d_e[q] += abs(lp) * ep
            live |= lp != 0.0
        if live:
            idx_u[n_u] = p
            n_u += 1
    _accumulate_cols(m_new, lam_u, idx_u, n_u, big, w_j, n_j)


@numba.njit(inline="always", **_OPTS)
def _accumulate_rows(out, lam, idx, count, n_rows, w, n_d):  # pragma: no cover - compiled
    """``out[r, d] = sum_t lam[t, r] w[idx[t], d]`` for r < n_rows, d < n_d: each product
    rounded once, summed four neurons at a time (an order of the sum like any other)."""
    out[:n_rows, :n_d] = 0.0
    t = 0
    while t + 4 <= count:
        w0, w1, w2, w3 = w[idx[t]], w[idx[t + 1]], w[idx[t + 2]], w[idx[t + 3]]
        for r in range(n_rows):
            l0, l1, l2, l3 = lam[t, r], lam[t + 1, r], lam[t + 2, r], lam[t + 3, r]
            o = out[r]
            for d in range(n_d):
                o[d] += (l0 * w0[d] + l1 * w1[d]) + (l2 * w2[d] + l3 * w3[d])
        t += 4
    while t < count:
        w0 = w[idx[t]]
        for r in range(n_rows):
            l0 = lam[t, r]
            o = out[r]
            for d in range(n_d):
                o[d] += l0 * w0[d]
        t += 1


@numba.njit(inline="always", **_OPTS)
def _accumulate_cols(out, lam, idx, count, n_rows, w, n_d):  # pragma: no cover - compiled
    """``out[d, r] = sum_t lam[t, r] w[idx[t], d]``: :func:`_accumulate_rows` with the rows
    as columns (the inner loops along the rows)."""
    out[:n_d, :n_rows] = 0.0
    t = 0
    while t + 4 <= count:
        a0, a1, a2, a3 = lam[t], lam[t + 1], lam[t + 2], lam[t + 3]
        i0, i1, i2, i3 = idx[t], idx[t + 1], idx[t + 2], idx[t + 3]
        for d in range(n_d):
            w0, w1, w2, w3 = w[i0, d], w[i1, d], w[i2, d], w[i3, d]
            o = out[d]
            for r in range(n_rows):
                o[r] += (a0[r] * w0 + a1[r] * w1) + (a2[r] * w2 + a3[r] * w3)
        t += 4
    while t < count:
        a0 = lam[t]
        i0 = idx[t]
        for d in range(n_d):
            w0 = w[i0, d]
            o = out[d]
            for r in range(n_rows):
                o[r] += a0[r] * w0
        t += 1


@numba.njit(inline="always", **_OPTS)
def _write_box(
    b, bad, sizes, v_at, n_hidden, zlo, zhi, m_res, cols, work,
    lower, upper, lam_in, lc, lk, uc, uk, hid_lo, hid_hi,
):  # fmt: skip  # pragma: no cover - compiled
    """Box b's results: a void box (``bad``) has bounds ``-inf``/``+inf``, influence 1 and
    no linear function (coefficients 0, constant its bound), as in ``bounds._symbolic``;
    a row whose function is not finite falls back to (0, its bound), as
    ``bounds._or_constant``."""
    m = sizes[-1]
    n0 = lam_in.shape[1]
    linear = lc.shape[0] > 0
    if bad:
        for i in range(m):
            lower[b, i] = -np.inf
            upper[b, i] = np.inf
            if linear:
                lk[b, i] = -np.inf
                uk[b, i] = np.inf
                for d in range(n0):
                    lc[b, i, d] = 0.0
                    uc[b, i, d] = 0.0
        for d in range(n0):
            lam_in[b, d] = 1.0
        for j in range(n_hidden):
            hid_lo[b, j] = -np.inf
            hid_hi[b, j] = np.inf
        return
    for j in range(n_hidden):
        hid_lo[b, j] = zlo[j]
        hid_hi[b, j] = zhi[j]
    for d in range(n0):
        lam_in[b, d] = work.abs_sum[d]
    vl = v_at[sizes.shape[0] - 2]
    for i in range(m):
        lower[b, i] = zlo[vl + i]
        upper[b, i] = zhi[vl + i]
        if not linear:
            continue
        for half in range(2):
            q = i + half * m
            sign = 1.0 if half == 0 else -1.0
            bound = zlo[vl + i] if half == 0 else zhi[vl + i]
            ok = np.isfinite(work.konst[q]) and np.isfinite(bound)
            for d in range(n0):
                ok = ok and np.isfinite(m_res[d, q] if cols else m_res[q, d])
            coef = lc if half == 0 else uc
            konst = lk if half == 0 else uk
            for d in range(n0):
                v = m_res[d, q] if cols else m_res[q, d]
                coef[b, i, d] = sign * v if ok else 0.0
            konst[b, i] = sign * work.konst[q] if ok else bound
