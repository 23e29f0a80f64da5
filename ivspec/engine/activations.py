"""Sound images and linear relaxations of the activations other than ReLU (docs/soundness.md §9).

For a neuron whose pre-activation, as onnxruntime computes it (``z``, a value of the
model's precision), is known to lie in ``[lo, hi]`` (float64 arrays, elementwise):

- :func:`image` gives ``a_lo <= act(z) <= a_hi``;
- :func:`relax` gives two lines with ``ls z + lb <= act(z) <= us z + ub`` for every such
  ``z``, in exact arithmetic on the stored floats;

``act`` being onnxruntime's own evaluation of the op (its error,
``Activation.output_error``, is folded in). ReLU and the identity do not come here: the
engine keeps their exact fast path.

The slopes are chosen to make the lines tight (any slope is sound); the intercepts are
then computed rigorously for the slope chosen: ``lb`` is a lower bound of the minimum of
``g(z) - ls z`` over ``[lo, hi]``, from interval evaluations (every float operation rounded
outward with ``nextafter``) at points where that minimum can lie, and ``ub`` likewise an
upper bound of the maximum of ``g(z) - us z``. Where ``g`` is convex on a piece of
``[lo, hi]``, ``h = g - s z`` is convex there and lies above its tangent at any point ``t``:
``min h >= h(t) + min over z of h'(t) (z - t)``, with ``t`` near where ``h' = 0``; where it
is concave (or linear), its minimum is at the piece's ends. The smooth kinds are split
into such pieces at 0 (``_PIECES``: tanh and sigmoid convex then concave, softplus convex,
elu convex then linear). Piecewise-linear functions take their minimum at the ends or at
a kink. Numbers are float64 throughout.
"""

from __future__ import annotations

import numpy as np

from ivspec.network.network import FUNCTION_ABS, FUNCTION_REL, Activation, sigmoid, softplus

_BISECTIONS = 12
"""Steps of the search for the tangent point of an S-shaped function's line through an
end of the interval (it only chooses a slope: any slope is sound)."""
_ELU_BISECTIONS = 24
"""Steps of the search for where Elu's lower hull (``alpha > 1``) leaves the function."""
_VALUE_REL = {
    "tanh": FUNCTION_REL,
    "sigmoid": 4.0 * FUNCTION_REL,  # exp, +, /
    "softplus": 4.0 * FUNCTION_REL,  # exp, log1p, + (network.softplus: at most 3)
    "elu": 4.0 * FUNCTION_REL,  # expm1, * (network.elu: at most 2)
}
"""The relative radius of ``value``'s enclosure of each smooth kind (plus ``FUNCTION_ABS``)."""
_INF = np.inf
_PIECES = {
    "tanh": ((-_INF, 0.0, 1), (0.0, _INF, -1)),
    "sigmoid": ((-_INF, 0.0, 1), (0.0, _INF, -1)),
    "softplus": ((-_INF, _INF, 1),),
    "elu": ((-_INF, 0.0, 1), (0.0, _INF, 0)),
}
"""``(a, b, curvature)``: the pieces of each smooth kind where it is convex (1), concave
(-1) or linear (0). Elu is convex below 0 for ``alpha > 0`` (``alpha e^z``) and ``z``
above; its kink at 0 is convex for ``alpha <= 1`` and concave above."""


def _dn(x):
    """At most ``nextafter(x, -inf)`` for finite ``x`` (and within 3 ulps of it): below the
    exact result of the one rounded operation that gave ``x``. ``|x| 2^-52`` is at least
    an ulp of a normal ``x`` and exact, and the difference rounds to nearest, so to at
    least one ulp below; a subnormal or zero ``x`` moves by the smallest subnormal, exactly
    (a normal one is unmoved by it). About ten times faster than ``np.nextafter``."""
    return (x + np.abs(x) * -(2.0**-52)) - 2.0**-1074  # (x - t with t a temporary: slow)


def _up(x):
    """At least ``nextafter(x, inf)`` for finite ``x``; see ``_dn``."""
    return (x + np.abs(x) * 2.0**-52) + 2.0**-1074


down, up = _dn, _up


def enclose(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre and radius with ``[lo, hi]`` inside ``[c - r, c + r]`` (as
    ``reference.enclose_box``, with ``_up`` for its ``nextafter``): ``c = fl((lo + hi) / 2)``
    and ``r`` above both rounded differences."""
    c = (lo + hi) * 0.5
    return c, _up(np.maximum(hi - c, c - lo))


def _mul_lo(a_lo, a_hi, b_lo, b_hi):
    """A lower bound of ``x y`` over ``x in [a_lo, a_hi]``, ``y in [b_lo, b_hi]``."""
    return _dn(
        np.minimum(np.minimum(a_lo * b_lo, a_lo * b_hi), np.minimum(a_hi * b_lo, a_hi * b_hi))
    )


def _mul_hi(a_lo, a_hi, b_lo, b_hi):
    """An upper bound of ``x y`` over the same boxes."""
    return _up(
        np.maximum(np.maximum(a_lo * b_lo, a_lo * b_hi), np.maximum(a_hi * b_lo, a_hi * b_hi))
    )


# -- the functions, evaluated with enclosures ----------------------------------------------


def value(act: Activation, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)`` with ``lo <= g(t) <= hi`` for the exact function ``g`` at floats ``t``."""
    kind = act.kind
    if kind == "leaky_relu":
        p = act.alpha * t
        neg = t < 0.0
        return np.where(neg, _dn(p), t), np.where(neg, _up(p), t)
    if kind == "clip":
        v = np.minimum(np.maximum(t, act.low), act.high)
        return v, v
    if kind == "hard_sigmoid":
        p = act.alpha * t
        lo = np.maximum(np.minimum(_dn(_dn(p) + act.beta), 1.0), 0.0)
        hi = np.maximum(np.minimum(_up(_up(p) + act.beta), 1.0), 0.0)
        return lo, hi
    if kind == "elu":  # exactly t at and above 0
        v = act(t)
        rad = _VALUE_REL[kind] * np.abs(v) + FUNCTION_ABS
        neg = t < 0.0
        return np.where(neg, _dn(v - rad), t), np.where(neg, _up(v + rad), t)
    v = np.tanh(t) if kind == "tanh" else softplus(t) if kind == "softplus" else sigmoid(t)
    rad = _VALUE_REL[kind] * np.abs(v) + FUNCTION_ABS
    return _dn(v - rad), _up(v + rad)


def _slope_bounds(act: Activation, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)`` enclosing ``g'(t)`` (the smooth kinds; elu's left derivative for
    ``t <= 0``, its convex piece: ``alpha e^t``)."""
    if act.kind == "elu":
        e = np.exp(np.minimum(t, 0.0))
        rad = FUNCTION_REL * e + FUNCTION_ABS
        return np.maximum(_dn(act.alpha * _dn(e - rad)), 0.0), _up(act.alpha * _up(e + rad))
    v_lo, v_hi = value(_SIGMOID if act.kind == "softplus" else act, t)  # softplus' = sigmoid
    if act.kind == "tanh":  # 1 - tanh^2
        sq_lo = np.where((v_lo <= 0.0) & (v_hi >= 0.0), 0.0, np.minimum(v_lo * v_lo, v_hi * v_hi))
        sq_hi = np.maximum(v_lo * v_lo, v_hi * v_hi)
        lo, hi = _dn(1.0 - _up(sq_hi)), _up(1.0 - _dn(sq_lo))
    elif act.kind == "softplus":  # the logistic, in [0, 1]
        lo, hi = np.maximum(v_lo, 0.0), np.minimum(v_hi, 1.0)
    else:  # s (1 - s), s in [0, 1]
        v_lo, v_hi = np.maximum(v_lo, 0.0), np.minimum(v_hi, 1.0)
        lo = _dn(v_lo * np.maximum(_dn(1.0 - v_hi), 0.0))
        hi = _up(v_hi * _up(1.0 - v_lo))
    return np.clip(lo, 0.0, None), hi


_SIGMOID = Activation("sigmoid")


def _slope(act: Activation, t: np.ndarray) -> np.ndarray:
    """``g'(t)``, plainly (for choosing slopes only)."""
    return act.derivative(t)


def _tangent_point(act: Activation, s: np.ndarray, curvature: int) -> np.ndarray:
    """Where ``g'(t) = s`` on the piece of that curvature (for choosing ``t`` only): tanh
    and sigmoid by ``_tangent_at``; softplus ``log(s / (1 - s))``; elu ``log(s / alpha)``;
    +-inf where no ``t`` solves it (it is then clipped to the piece)."""
    if act.kind in ("tanh", "sigmoid"):
        return -curvature * _tangent_at(act, s)
    with np.errstate(divide="ignore", invalid="ignore"):
        if act.kind == "softplus":
            t = np.log(s) - np.log1p(-s)
            return np.where(s <= 0.0, -np.inf, np.where(s >= 1.0, np.inf, t))
        return np.where(s <= 0.0, -np.inf, np.log(s / act.alpha))


def _tangent_at(act: Activation, s: np.ndarray) -> np.ndarray:
    """``|t|`` with ``g'(t) = s`` for the S-shaped ``g`` (0 where ``s >= g'(0)``, inf where
    ``s <= 0``); plainly, for choosing where to put a tangent."""
    top, scale = (1.0, 1.0) if act.kind == "tanh" else (0.25, 2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.sqrt(np.clip(1.0 - s / top, 0.0, 1.0))
        return np.where(s >= top, 0.0, np.where(s <= 0.0, np.inf, scale * np.arctanh(r)))


# -- intercepts, rigorously ----------------------------------------------------------------


def _h_lo(act, s, t):
    """A lower bound of ``g(t) - s t``."""
    g_lo, _ = value(act, t)
    return _dn(g_lo - _up(s * t))


def _h_hi(act, s, t):
    """An upper bound of ``g(t) - s t``."""
    _, g_hi = value(act, t)
    return _up(g_hi - _dn(s * t))


def _tangent_term(act, s, t, a, b, lower: bool):
    """A bound (lower if ``lower``, else upper) of ``h'(t) (z - t)`` over ``z in [a, b]``,
    ``h' = g' - s``, ``t in [a, b]``: 0 at ``z = t``, so the bound is <= 0 (>= 0)."""
    d_lo, d_hi = _slope_bounds(act, t)
    hp_lo, hp_hi = _dn(d_lo - s), _up(d_hi - s)
    da_lo, da_hi = _dn(a - t), _up(a - t)
    db_lo, db_hi = _dn(b - t), _up(b - t)
    if lower:
        end = np.minimum(_mul_lo(hp_lo, hp_hi, da_lo, da_hi), _mul_lo(hp_lo, hp_hi, db_lo, db_hi))
        return np.minimum(end, 0.0)
    end = np.maximum(_mul_hi(hp_lo, hp_hi, da_lo, da_hi), _mul_hi(hp_lo, hp_hi, db_lo, db_hi))
    return np.maximum(end, 0.0)


def _smooth_extreme(act, s, lo, hi, lower: bool):
    """Rigorous ``min`` (``lower``) or ``max`` of ``g(z) - s z`` over ``[lo, hi]`` for the
    smooth kinds, piece by piece (``_PIECES``): the tangent bound where ``h`` is convex
    (``min``) or concave (``max``), the piece's ends otherwise."""
    inf = np.inf if lower else -np.inf
    pick = np.minimum if lower else np.maximum
    best = np.full(np.broadcast(s, lo, hi).shape, inf)
    for a, b, curvature in _PIECES[act.kind]:
        present = (lo <= b) & (hi >= a)
        pa, pb = np.maximum(lo, a), np.minimum(hi, b)
        if curvature == (1 if lower else -1):
            t = np.clip(_tangent_point(act, s, curvature), pa, pb)
            if lower:
                v = _dn(_h_lo(act, s, t) + _tangent_term(act, s, t, pa, pb, True))
            else:
                v = _up(_h_hi(act, s, t) + _tangent_term(act, s, t, pa, pb, False))
        elif lower:
            v = np.minimum(_h_lo(act, s, pa), _h_lo(act, s, pb))
        else:
            v = np.maximum(_h_hi(act, s, pa), _h_hi(act, s, pb))
        best = pick(best, np.where(present, v, inf))
    return best


def _kinks(act: Activation):
    """``[(k_lo, k_hi, g_k)]``: each kink of a piecewise-linear ``g`` as an enclosure of where
    it is, and the exact value there."""
    if act.kind == "leaky_relu":
        return [(0.0, 0.0, 0.0)]
    if act.kind == "clip":
        return [(v, v, v) for v in (act.low, act.high) if np.isfinite(v)]
    out = []  # hard_sigmoid: alpha z + beta = 0 at -beta / alpha, = 1 at (1 - beta) / alpha
    for level in (0.0, 1.0):
        num = level - act.beta
        num_lo, num_hi = _dn(num), _up(num)  # alpha > 0
        out.append((float(_dn(num_lo / act.alpha)), float(_up(num_hi / act.alpha)), level))
    return out


def _pwl_extreme(act, s, lo, hi, lower: bool):
    """Rigorous ``min``/``max`` of ``g(z) - s z`` over ``[lo, hi]`` for a piecewise-linear
    ``g``: at an end or at a kink (each kink whose enclosure meets ``[lo, hi]`` counts)."""
    if lower:
        best = np.minimum(_h_lo(act, s, lo), _h_lo(act, s, hi))
    else:
        best = np.maximum(_h_hi(act, s, lo), _h_hi(act, s, hi))
    for k_lo, k_hi, g_k in _kinks(act):
        inside = (k_hi >= lo) & (k_lo <= hi)
        if lower:  # g_k - s k >= g_k - max(s k_lo, s k_hi)
            h = _dn(g_k - _up(np.maximum(s * k_lo, s * k_hi)))
            best = np.where(inside, np.minimum(best, h), best)
        else:
            h = _up(g_k - _dn(np.minimum(s * k_lo, s * k_hi)))
            best = np.where(inside, np.maximum(best, h), best)
    return best


def _op_error(act: Activation, lo, hi, dtype, ends=None) -> np.ndarray:
    """onnxruntime's error of the op on ``[lo, hi]`` (``Activation.output_error``), from the
    enclosures ``ends`` of ``g`` at ``lo`` and ``hi`` where they are at hand."""
    if act.piecewise_linear:
        return act.output_error(lo, hi, dtype)
    if ends is None:
        ends = (*value(act, lo), *value(act, hi))
    top = np.maximum(np.abs(ends[0]), np.abs(ends[1]))
    if act.kind != "elu":  # elu: |g| below 0 is largest at lo (and there is no error above)
        top = np.maximum(top, np.maximum(np.abs(ends[2]), np.abs(ends[3])))
    return act.output_error(lo, hi, dtype, top=top)


def intercept(act: Activation, s, lo, hi, lower: bool, dtype, err=None) -> np.ndarray:
    """For slopes ``s``: ``b`` with ``s z + b <= act(z)`` (``lower``) or ``act(z) <= s z + b``
    for every ``z`` in ``[lo, hi]``, onnxruntime's error (``err``, computed if None)
    included."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        extreme = _pwl_extreme if act.piecewise_linear else _smooth_extreme
        b = extreme(act, s, lo, hi, lower)
        if err is None:
            err = _op_error(act, lo, hi, dtype)
        b = np.where(err > 0.0, _dn(b - err) if lower else _up(b + err), b)
        if act.kind == "elu":  # z itself, exactly (err is 0 there): the line z + 0
            b = np.where((lo >= 0.0) & (s == 1.0), 0.0, b)
        return np.where(np.isnan(b), -np.inf if lower else np.inf, b)  # (inf - inf)


# -- images ---------------------------------------------------------------------------------


def image(act: Activation, lo: np.ndarray, hi: np.ndarray, dtype) -> tuple[np.ndarray, np.ndarray]:
    """``(a_lo, a_hi)`` bounding onnxruntime's ``act(z)`` for every model-precision ``z`` in
    ``[lo, hi]``: the monotone image (tanh, sigmoid, softplus, elu), or the extremes over the
    ends and the kinks (piecewise linear, which need not be monotone), widened by the op's
    error."""
    return _image(act, lo, hi, dtype)[:2]


def _image(act: Activation, lo, hi, dtype):
    """(a_lo, a_hi, err): the image and onnxruntime's error on the interval."""
    with np.errstate(over="ignore", invalid="ignore"):
        l_lo, l_hi = value(act, lo)
        u_lo, u_hi = value(act, hi)
        out_lo, out_hi = np.minimum(l_lo, u_lo), np.maximum(l_hi, u_hi)
        if act.piecewise_linear:
            for k_lo, k_hi, g_k in _kinks(act):
                inside = (k_hi >= lo) & (k_lo <= hi)
                out_lo = np.where(inside, np.minimum(out_lo, g_k), out_lo)
                out_hi = np.where(inside, np.maximum(out_hi, g_k), out_hi)
        err = _op_error(act, lo, hi, dtype, (l_lo, l_hi, u_lo, u_hi))
        positive = err > 0.0
        out_lo = np.where(positive, _dn(out_lo - err), out_lo)
        return out_lo, np.where(positive, _up(out_hi + err), out_hi), err


def interval_image(act: Activation, cz, rad, dtype) -> tuple[np.ndarray, np.ndarray]:
    """An interval step's ``cz -+ rad`` (moved outward) through the activation, held again as
    a centre and radius: the numpy twin of :func:`interval_image_fused`."""
    with np.errstate(over="ignore", invalid="ignore"):
        return enclose(*image(act, down(cz - rad), up(cz + rad), dtype))


def interval_image_fused(act: Activation, cz, rz, widen, dtype):
    """:func:`interval_image` of ``cz -+ rz widen`` for tanh, sigmoid and softplus: the ends
    by a kernel, the function by numpy's vector loops, the rest by
    ``kernels.smooth_enclose`` (the same operations, one pass). Elu (whose error is 0 above
    0 and sized by its lower end) takes :func:`interval_image` itself."""
    from ivspec.engine import kernels

    if act.kind == "elu":
        return interval_image(act, cz, rz * widen, dtype)
    ulps, absolute = act.ort_bound(dtype)
    info = np.finfo(dtype)
    rel = _VALUE_REL[act.kind]
    lo, hi = kernels.outward_ends(cz, rz, widen)
    with np.errstate(over="ignore", invalid="ignore"):
        v, w = act(lo), act(hi)
    spacing, subnormal = 2.0**-info.nmant, 2.0 ** (info.minexp - info.nmant)
    return kernels.smooth_enclose(v, w, rel, FUNCTION_ABS, ulps, absolute, spacing, subnormal)


# -- slopes ---------------------------------------------------------------------------------


def _pwl_slopes(act, lo, hi, lower: bool):
    """The slope whose line is best at the midpoint (the area between line and ``g`` is the
    width times that gap, less a constant): among the slopes between two of the candidate
    points (the ends and the kinks inside), where the optimum of a piecewise-linear ``g``
    lies. Plain float arithmetic: any slope is sound."""
    points = [lo, hi]
    for k_lo, _, _ in _kinks(act):
        points.append(np.where((k_lo > lo) & (k_lo < hi), k_lo, lo))  # absent: a copy of lo
    z = np.stack(points)
    g = act(z)
    m = 0.5 * (lo + hi)
    best_s = np.zeros_like(lo)
    best = np.full(lo.shape, -np.inf if lower else np.inf)
    for i in range(len(points)):
        for j in range(i + 1, len(points)):
            dz = z[j] - z[i]
            s = np.where(dz != 0.0, (g[j] - g[i]) / np.where(dz != 0.0, dz, 1.0), np.nan)
            at_m = g + s * (m - z)  # each candidate point's line value at the midpoint
            score = at_m.min(axis=0) if lower else at_m.max(axis=0)
            better = (score > best) if lower else (score < best)
            better &= np.isfinite(score)
            best = np.where(better, score, best)
            best_s = np.where(better, s, best_s)
    return best_s


def _tangent_through(act, lo, hi):
    """For S-shaped ``g`` and ``lo < 0 < hi``: the point ``d`` in ``[0, hi]`` whose tangent passes
    through ``(lo, g(lo))`` (bisection; ``hi`` where there is none)."""
    g_l = act(lo)
    a, b = np.zeros_like(lo), hi.copy()
    for _ in range(_BISECTIONS):
        d = 0.5 * (a + b)
        f = act(d) + _slope(act, d) * (lo - d) - g_l  # increasing in d on the concave side
        a, b = np.where(f < 0.0, d, a), np.where(f < 0.0, b, d)
    return b


def _upper_smooth_slope(act, lo, hi):
    """The slope of the upper line of tanh or sigmoid on ``[lo, hi]`` that is best at the
    midpoint ``m``: the chord where it lies above ``g`` (convex part, or a chord from ``lo``
    that meets the concave part at ``hi`` from above); else the tangent at ``m`` if it passes
    above ``(lo, g(lo))``, else the tangent through ``(lo, g(lo))``."""
    m = 0.5 * (lo + hi)
    width = hi - lo
    g_l, g_u = act(lo), act(hi)
    at_m = _slope(act, m)
    chord = np.where(width > 0.0, (g_u - g_l) / np.where(width > 0.0, width, 1.0), at_m)
    s = np.where(hi <= 0.0, chord, at_m)  # convex part only: chord; concave only: tangent
    # straddling 0 with the chord cutting into the concave part: a tangent
    tangent = (lo < 0.0) & (hi > 0.0) & (width > 0.0) & ~(chord <= _slope(act, hi))
    s = np.where((lo < 0.0) & (hi > 0.0) & ~tangent, chord, s)
    if tangent.any():
        d = _tangent_through(act, lo[tangent], hi[tangent])
        s[tangent] = np.where(m[tangent] >= d, at_m[tangent], _slope(act, d))
    return s


def _chord(act, lo, hi):
    """The chord's slope on ``[lo, hi]`` (``g'`` at the midpoint where the width is 0)."""
    width = hi - lo
    at_m = _slope(act, 0.5 * (lo + hi))
    return np.where(width > 0.0, (act(hi) - act(lo)) / np.where(width > 0.0, width, 1.0), at_m)


def _elu_slopes(act, lo, hi):
    """Elu's slopes: the tangents at the midpoint ``m`` of its lower convex hull on
    ``[lo, hi]`` and of its upper concave one. Without a concave kink (``alpha <= 1``, or
    0 not inside) the function is its own lower hull (slope ``g'(m)``) and the chord its
    upper one. With one, the upper hull is that of ``(lo, g(lo))``, ``(0, 0)``, ``(hi, hi)``
    (the convex piece lies below its chords); the lower hull follows ``g`` up to the point
    ``t`` whose tangent passes through ``(hi, hi)``, then that tangent."""
    m = 0.5 * (lo + hi)
    chord = _chord(act, lo, hi)
    ls, us = _slope(act, m), chord.copy()
    kink = (lo < 0.0) & (hi > 0.0) & (act.alpha > 1.0)
    if not kink.any():
        return ls, us
    lo_k, hi_k, m_k = lo[kink], hi[kink], m[kink]
    left = act(lo_k) / lo_k  # the slope from (lo, g(lo)) to (0, 0)
    us[kink] = np.where(left >= 1.0, np.where(m_k < 0.0, left, 1.0), chord[kink])

    def reach(t):  # the tangent at t, at hi, minus hi: increasing in t, > 0 at t = 0
        return act(t) + _slope(act, t) * (hi_k - t) - hi_k

    a = act.alpha  # reach(t) <= a e^t (1 + hi - lo) - a - hi < 0 below this t
    a_t = np.maximum(lo_k, np.log((a + hi_k) / (a * (1.0 + hi_k - lo_k))))
    b_t = np.zeros_like(lo_k)
    for _ in range(_ELU_BISECTIONS):
        t = 0.5 * (a_t + b_t)
        below = reach(t) < 0.0
        a_t, b_t = np.where(below, t, a_t), np.where(below, b_t, t)
    t = b_t
    through = (hi_k - act(t)) / (hi_k - t)  # the tangent from t to (hi, hi)
    whole = reach(lo_k) >= 0.0  # the tangent at lo passes above (hi, hi): the chord
    ls[kink] = np.where(whole, chord[kink], np.where(m_k <= t, _slope(act, m_k), through))
    return ls, us


def slopes(act: Activation, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(ls, us)``: the lower and upper lines' slopes on ``[lo, hi]``."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        if act.piecewise_linear:
            ls, us = _pwl_slopes(act, lo, hi, True), _pwl_slopes(act, lo, hi, False)
        elif act.kind == "softplus":  # convex: the tangent at the midpoint, the chord
            ls, us = _slope(act, 0.5 * (lo + hi)), _chord(act, lo, hi)
        elif act.kind == "elu":
            ls, us = _elu_slopes(act, lo, hi)
        else:  # S-shaped and point-symmetric: the lower line mirrors the upper one of -g(-z)
            us = _upper_smooth_slope(act, lo, hi)
            ls = _upper_smooth_slope(act, -hi, -lo)
        bad = ~(np.isfinite(ls) & np.isfinite(us))
        return np.where(bad, 0.0, ls), np.where(bad, 0.0, us)


def relax(act: Activation, lo: np.ndarray, hi: np.ndarray, dtype):
    """``(ls, lb, us, ub)``: ``ls z + lb <= act(z) <= us z + ub`` for every model-precision
    ``z`` in ``[lo, hi]`` (onnxruntime's evaluation, exact arithmetic on these floats)."""
    return relax_and_image(act, lo, hi, dtype)[:4]


def relax_and_image(act: Activation, lo: np.ndarray, hi: np.ndarray, dtype):
    """``(ls, lb, us, ub, a_lo, a_hi)``: :func:`relax` and :func:`image` together."""
    a_lo, a_hi, err = _image(act, lo, hi, dtype)
    ls, us = slopes(act, lo, hi)
    lb = intercept(act, ls, lo, hi, True, dtype, err)
    return ls, lb, us, intercept(act, us, lo, hi, False, dtype, err), a_lo, a_hi


def unstable(act: Activation, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Neurons whose lines are not exact on ``[lo, hi]``, for which a tighter ``[lo, hi]``
    pays: an interval with a kink inside (piecewise linear), or of positive width (elu:
    reaching below 0)."""
    if act.kind == "elu":
        return (hi > lo) & (lo < 0.0)
    if not act.piecewise_linear:
        return hi > lo
    out = np.zeros(np.broadcast(lo, hi).shape, dtype=bool)
    for k_lo, k_hi, _ in _kinks(act):
        out |= (lo < k_hi) & (hi > k_lo)
    return out
