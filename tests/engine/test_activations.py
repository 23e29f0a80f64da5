"""The activations' images and lines (``ivspec.engine.activations``) against exact arithmetic
and onnxruntime, and the two-sided backward step's kernel against its twin.

Every line is checked in exact rationals: ``ls z + lb <= g(z) - E`` and ``g(z) + E <= us z +
ub`` at the ends, the kinks and dense model-precision points of each interval, ``g`` the
exact function (mpmath, 200 bits) and ``E`` the op's error bound; and against what
onnxruntime returns for those points (Softplus and Elu on both of Eigen's paths: in a
packet, and in the remainder of a call).
"""

from __future__ import annotations

from fractions import Fraction

import mpmath
import numpy as np
import pytest

from ivspec.engine import activations as act_mod
from ivspec.engine import kernels
from ivspec.engine import reference as ref
from ivspec.network.mlp import _activation_node, float32_parameters
from ivspec.network.network import Activation

ACTIVATIONS = [
    Activation("tanh"),
    Activation("sigmoid"),
    Activation("leaky_relu", alpha=0.01),
    Activation("leaky_relu", alpha=2.5),
    Activation("leaky_relu", alpha=-0.5),
    Activation("clip", low=0.0, high=6.0),
    Activation("clip", low=-1.0, high=1.0),
    Activation("clip", low=-np.inf, high=0.5),
    Activation("hard_sigmoid", alpha=0.2, beta=0.5),
    Activation("hard_sigmoid", alpha=1.0 / 3.0, beta=0.1),
    Activation("softplus"),
    Activation("elu", alpha=1.0),
    Activation("elu", alpha=0.1),
    Activation("elu", alpha=1.6732632),
]
ACTIVATIONS = [float32_parameters(a) for a in ACTIVATIONS]
IDS = [a.describe() for a in ACTIVATIONS]
EIGEN = [a for a in ACTIVATIONS if a.kind in ("softplus", "elu")]
"""The kinds onnxruntime computes as Eigen expressions (two paths: packets, libm)."""
mpmath.mp.prec = 200


TINY = Fraction(1, 2**1200)
"""Exact values below this are taken as 0 (their rationals would not fit in memory)."""


def _exact(act: Activation, z: float) -> Fraction:
    """``g(z)`` to 200 bits, as a rational (error below 2^-190 relative, or ``TINY``)."""
    x = mpmath.mpf(z)
    kind = act.kind
    if kind == "tanh":
        v = mpmath.tanh(x)
    elif kind == "sigmoid":
        v = 1 / (1 + mpmath.exp(-x))
    elif kind == "softplus":
        v = mpmath.log1p(mpmath.exp(x))
    elif kind == "elu":
        v = x if x >= 0 else mpmath.mpf(act.alpha) * mpmath.expm1(x)
    else:
        f = Fraction(z)
        if kind == "leaky_relu":
            return f if f >= 0 else Fraction(act.alpha) * f
        if kind == "clip":
            f = max(f, Fraction(act.low)) if np.isfinite(act.low) else f
            return min(f, Fraction(act.high)) if np.isfinite(act.high) else f
        v = Fraction(act.alpha) * f + Fraction(act.beta)
        return min(max(v, Fraction(0)), Fraction(1))
    if abs(v) < mpmath.mpf(2) ** -1200:
        return Fraction(0)
    sign, man, exp, _ = v._mpf_
    value = Fraction(int(man)) * Fraction(2) ** int(exp)
    return -value if sign else value


def _session(act: Activation, dtype):
    import onnxruntime as ort
    from onnx import helper

    elem = 1 if np.dtype(dtype) == np.float32 else 11
    inits: list = []
    node = _activation_node(act, "x", "y", 0, dtype, inits)
    graph = helper.make_graph(
        [node],
        "act",
        [helper.make_tensor_value_info("x", elem, [None])],
        [helper.make_tensor_value_info("y", elem, [None])],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    options = ort.SessionOptions()
    options.log_severity_level = 3
    return ort.InferenceSession(model.SerializeToString(), options)


def _ort(act: Activation, z: np.ndarray, dtype) -> np.ndarray:
    """onnxruntime's values of the one op on the model-precision points ``z``: (n,), or
    for Softplus and Elu (2, n), every point in a packet (a call padded to a multiple of
    16) and alone on Eigen's scalar path (calls of one point)."""
    session = _session(act, dtype)
    z = z.astype(dtype)
    whole = session.run(None, {"x": np.resize(z, -(-z.size // 16) * 16)})[0][: z.size]
    if act.kind not in ("softplus", "elu"):
        return whole.astype(np.float64)
    alone = np.concatenate([session.run(None, {"x": z[i : i + 1]})[0] for i in range(z.size)])
    return np.stack([whole, alone]).astype(np.float64)


def _intervals(rng, act: Activation, dtype, n: int = 40):
    """Intervals of many scales, some pinned, some with an end on a kink, in ``dtype``."""
    centre = rng.uniform(-8, 8, n) * 10.0 ** rng.uniform(-2, 1, n)
    width = rng.uniform(0, 1, n) * 10.0 ** rng.uniform(-7, 1.5, n)
    width[:4] = 0.0
    lo, hi = centre - width / 2, centre + width / 2
    kinks = [k for k, _, _ in act_mod._kinks(act)] if act.piecewise_linear else [0.0]
    for i, k in enumerate(kinks):
        lo[4 + 2 * i], hi[5 + 2 * i] = k, k
        hi[4 + 2 * i] = max(hi[4 + 2 * i], k + 1.0)
        lo[5 + 2 * i] = min(lo[5 + 2 * i], k - 1.0)
    lo, hi = lo.astype(dtype).astype(np.float64), hi.astype(dtype).astype(np.float64)
    return np.minimum(lo, hi), np.maximum(lo, hi)


def _points(rng, lo: float, hi: float, dtype, n: int = 60) -> np.ndarray:
    """The ends, kinks inside, their neighbours and random points, all values of ``dtype``
    in ``[lo, hi]``."""
    p = [lo, hi, *rng.uniform(lo, hi, n)]
    p = np.asarray(p).astype(dtype)
    near = np.concatenate(
        [np.nextafter(p, np.asarray(np.inf, dtype)), np.nextafter(p, np.asarray(-np.inf, dtype))]
    )
    p = np.concatenate([p, near, np.asarray([0.0], dtype)]).astype(np.float64)
    return np.unique(p[(p >= lo) & (p <= hi)])


def _dtypes(act: Activation):
    # onnxruntime has no float64 HardSigmoid, Softplus or Elu
    float32_only = act.kind in ("hard_sigmoid", "softplus", "elu")
    return [np.float32] if float32_only else [np.float32, np.float64]


def _check_lines(act, lo, hi, dtype, rng, points):
    """The lines and the image on ``[lo[i], hi[i]]`` hold at ``points(rng, lo[i], hi[i],
    dtype)`` exactly, and for onnxruntime's own values there."""
    ls, lb, us, ub = act_mod.relax(act, lo, hi, dtype)
    a_lo, a_hi = act_mod.image(act, lo, hi, dtype)
    err = act_mod._image(act, lo, hi, dtype)[2]  # the op's error the lines were widened by
    assert np.all(np.isfinite(ls) & np.isfinite(lb) & np.isfinite(us) & np.isfinite(ub))
    for i in range(lo.size):
        z = points(rng, lo[i], hi[i], dtype)
        y = _ort(act, z, dtype)
        assert np.all(y >= a_lo[i]) and np.all(y <= a_hi[i]), (i, lo[i], hi[i])
        e = Fraction(float(err[i]))
        for zj, yj in zip(z, np.atleast_2d(y).T, strict=True):
            f = Fraction(float(zj))
            low = Fraction(float(ls[i])) * f + Fraction(float(lb[i]))
            high = Fraction(float(us[i])) * f + Fraction(float(ub[i]))
            g = _exact(act, float(zj))
            slack = abs(g) * Fraction(1, 2**190) + TINY
            assert low <= g - e + slack and g + e - slack <= high, (i, zj)
            for v in yj:
                assert low <= Fraction(float(v)) <= high, (i, zj, v)


@pytest.mark.parametrize("act", ACTIVATIONS, ids=IDS)
def test_lines_and_image_hold_exactly_and_for_onnxruntime(act):
    rng = np.random.default_rng(1)
    for dtype in _dtypes(act):
        lo, hi = _intervals(rng, act, dtype)
        _check_lines(act, lo, hi, dtype, rng, _points)


EXTREMES = [
    (-3.0e38, -1.0e30),  # huge: softplus ~ e^z (0 in float32), elu ~ -alpha
    (-1.0e30, 1.0e30),
    (-104.0, -87.0),  # softplus's outputs subnormal
    (-20.0, -15.0),  # softplus ~ e^z
    (-17.5, -16.5),  # elu: e^z - 1 rounds to -1 around here
    (-1e-6, -1e-9),  # elu: e^z rounds to 1 - an ulp or to 1
    (-1e-38, 1e-38),  # subnormal inputs
    (-1e-44, 0.0),
    (0.0, 1e-44),
    (15.0, 30.0),  # softplus ~ z
    (88.0, 89.0),
    (1.0e30, 3.0e38),  # huge positive
]


def _spread(rng, lo: float, hi: float, dtype) -> np.ndarray:
    """The ends and their neighbours, points spread evenly and geometrically over both
    signs' magnitudes in ``[lo, hi]``, all values of ``dtype``."""
    p = [lo, hi, 0.0, *rng.uniform(lo, hi, 40)]
    for sign in (-1.0, 1.0):
        ends = sorted(abs(v) for v in (lo, hi) if v * sign > 0)
        top = max(ends, default=0.0)
        if top > 0:
            bottom = ends[0] if len(ends) == 2 else 1e-45
            p += list(sign * np.geomspace(max(bottom, 1e-45), top, 40))
    p = np.asarray(p).astype(dtype)
    near = [np.nextafter(p, np.asarray(np.inf, dtype)), np.nextafter(p, np.asarray(-np.inf, dtype))]
    p = np.concatenate([p, *near]).astype(np.float64)
    return np.unique(p[(p >= lo) & (p <= hi)])


@pytest.mark.parametrize("act", EIGEN, ids=Activation.describe)
def test_softplus_and_elu_lines_hold_at_extreme_inputs(act):
    """Huge magnitudes, subnormal inputs and outputs, where softplus is about ``e^z`` and
    about ``z``, where onnxruntime's ``e^z - 1`` rounds to -1 and to 0."""
    rng = np.random.default_rng(7)
    lo = np.array([a for a, _ in EXTREMES]).astype(np.float32).astype(np.float64)
    hi = np.array([b for _, b in EXTREMES]).astype(np.float32).astype(np.float64)
    _check_lines(act, lo, hi, np.float32, rng, _spread)


def _hull_at(z, g, m, lower: bool):
    """The lower (convex) or upper (concave) hull of the points ``(z, g)`` at ``m``: the
    lowest (highest) segment between a point left of ``m`` and one right of it."""
    left, right = z <= m, z >= m
    zl, gl, zr, gr = z[left][:, None], g[left][:, None], z[right][None], g[right][None]
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(zr > zl, (m - zl) / (zr - zl), 0.0)
    at = gl + t * (gr - gl)
    return at.min() if lower else at.max()


@pytest.mark.parametrize("act", EIGEN, ids=Activation.describe)
def test_softplus_and_elu_lines_are_the_least_area_ones(act):
    """The line of least area touches the hull at the midpoint (the tangent there below, the
    chord above, for a convex piece; around Elu's concave kink the hull's own segments):
    each line's value at the midpoint is the hull's, up to the op's error and a little."""
    rng = np.random.default_rng(8)
    lo = rng.uniform(-6, 2, 30)
    hi = lo + rng.uniform(0.05, 8, 30)
    lo[:5], hi[:5] = [-3.0, -1.0, -0.2, -5.0, -0.01], [3.0, 0.5, 4.0, 0.2, 6.0]
    ls, lb, us, ub = act_mod.relax(act, lo, hi, np.float32)
    err = act_mod._image(act, lo, hi, np.float32)[2]
    for i in range(lo.size):
        z = np.concatenate([np.linspace(lo[i], hi[i], 801), [0.0]])
        z = np.sort(z[(z >= lo[i]) & (z <= hi[i])])
        m = 0.5 * (lo[i] + hi[i])
        g = act(z)
        slack = 2.0 * err[i] + 1e-6 * (hi[i] - lo[i]) ** 2 * max(1.0, act.alpha) + 1e-9
        low, high = _hull_at(z, g, m, True), _hull_at(z, g, m, False)
        assert ls[i] * m + lb[i] >= low - slack, (i, lo[i], hi[i])
        assert us[i] * m + ub[i] <= high + slack, (i, lo[i], hi[i])


@pytest.mark.parametrize("act", [a for a in ACTIVATIONS if a.kind in ("tanh", "sigmoid")], ids=str)
def test_s_shaped_lines_beat_deeppoly_at_the_midpoint(act):
    """The lines are chosen to minimise the area between line and function, which is the
    width times the line's gap at the midpoint: never worse than DeepPoly's lines (slope
    min(g'(l), g'(u)) through the ends), up to the slope search's resolution."""
    rng = np.random.default_rng(2)
    lo = rng.uniform(-5, 3, 500)
    hi = lo + rng.uniform(0.01, 6, 500)
    ls, lb, us, ub = act_mod.relax(act, lo, hi, np.float64)
    m = 0.5 * (lo + hi)
    lam = np.minimum(act.derivative(lo), act.derivative(hi))
    dp_up = act(hi) + lam * (m - hi)
    dp_low = act(lo) + lam * (m - lo)
    width = hi - lo
    assert np.all(us * m + ub <= dp_up + 1e-3 * width + 1e-12)
    assert np.all(ls * m + lb >= dp_low - 1e-3 * width - 1e-12)
    # and exact where the function is: chords and tangents of a tiny interval meet it
    tiny = act_mod.relax(act, np.array([0.3]), np.array([0.3 + 1e-9]), np.float64)
    gap = (tiny[2] * 0.3 + tiny[3]) - (tiny[0] * 0.3 + tiny[1])
    assert 0 < gap[0] < 1e-12


def test_elu_is_exact_above_zero():
    """Elu's linear piece: both lines are ``z`` itself, no error, not worth tightening."""
    for alpha in (0.1, 1.0, 1.6732632):
        act = Activation("elu", alpha=alpha)
        lo, hi = np.array([0.0, 0.5, 3.0]), np.array([0.25, 2.0, 1e30])
        ls, lb, us, ub = act_mod.relax(act, lo, hi, np.float32)
        assert np.all(ls == 1.0) and np.all(us == 1.0) and np.all(lb == 0.0) and np.all(ub == 0)
        a_lo, a_hi = act_mod.image(act, lo, hi, np.float32)
        assert np.array_equal(a_lo, lo) and np.array_equal(a_hi, hi)
        assert not act_mod.unstable(act, lo, hi).any()
        assert act_mod.unstable(act, np.array([-1e-30, -2.0]), np.array([0.0, -1.0])).all()


@pytest.mark.parametrize("act", [a for a in ACTIVATIONS if a.piecewise_linear], ids=str)
def test_piecewise_linear_lines_are_exact_on_a_linear_piece(act):
    """On an interval inside one piece both lines are the piece itself, up to rounding."""
    kinks = [k for k, _, _ in act_mod._kinks(act)]
    inside = min(kinks) - 2.0 if np.isfinite(min(kinks)) else 0.0
    lo, hi = np.array([inside - 1.0]), np.array([inside])
    ls, lb, us, ub = act_mod.relax(act, lo, hi, np.float32)
    assert ls[0] == us[0]
    assert (us[0] * hi[0] + ub[0]) - (ls[0] * hi[0] + lb[0]) < 1e-6
    assert not act_mod.unstable(act, lo, hi)[0]
    k = np.array([kinks[0]])
    assert act_mod.unstable(act, k - 1.0, k + 1.0)[0]


def test_outward_rounding_is_at_least_one_ulp_and_at_most_three():
    rng = np.random.default_rng(5)
    x = rng.normal(size=10**6) * 10.0 ** rng.uniform(-330, 307, 10**6)
    special = [0.0, -0.0, 5e-324, -5e-324, 2.0**-1022, -(2.0**-1022), 1.0, 0.5, 3 * 2.0**-1074]
    x = np.concatenate([x, special, [np.finfo(float).max, -np.finfo(float).max]])
    x = x[np.isfinite(x)]
    with np.errstate(over="ignore"):
        down, up = act_mod.down(x), act_mod.up(x)
        assert np.all(down <= np.nextafter(x, -np.inf))
        assert np.all(up >= np.nextafter(x, np.inf))
        three = x
        for _ in range(3):
            three = np.nextafter(three, -np.inf)
    assert np.all(down[np.isfinite(down)] >= three[np.isfinite(down)])


def test_value_enclosures_hold_far_out():
    """The smooth kinds and their slopes where they saturate, underflow and overflow their
    exp, at subnormals and at huge magnitudes."""
    z = np.array(
        [-1e300, -800.0, -745.5, -709.9, -40.0, -1e-300, -5e-324, 0.0, 5e-324, 1e-300]
        + [19.1, 36.8, 37.5, 709.9, 800.0, 1e300]
    )
    exact = {
        "tanh": mpmath.tanh,
        "sigmoid": lambda x: 1 / (1 + mpmath.exp(-x)),
        "softplus": lambda x: mpmath.log1p(mpmath.exp(x)),
        "elu": lambda x: (
            x if x >= 0 else mpmath.mpf(float(np.float32(1.6732632))) * mpmath.expm1(x)
        ),
    }
    slope = {
        "tanh": lambda x: 1 - mpmath.tanh(x) ** 2,
        "sigmoid": lambda x: mpmath.exp(-x) / (1 + mpmath.exp(-x)) ** 2,
        "softplus": lambda x: 1 / (1 + mpmath.exp(-x)),
        "elu": lambda x: mpmath.mpf(float(np.float32(1.6732632))) * mpmath.exp(x),
    }
    for kind in exact:
        act = Activation(kind, alpha=float(np.float32(1.6732632)) if kind == "elu" else 0.0)
        lo, hi = act_mod.value(act, z)
        with np.errstate(over="ignore"):
            s_lo, s_hi = act_mod._slope_bounds(act, np.minimum(z, 0.0) if kind == "elu" else z)
        for j, zj in enumerate(z):
            x = mpmath.mpf(float(zj))
            assert mpmath.mpf(float(lo[j])) <= exact[kind](x) <= mpmath.mpf(float(hi[j])), (
                kind,
                zj,
            )
            t = min(x, 0) if kind == "elu" else x
            d = slope[kind](t)
            assert mpmath.mpf(float(s_lo[j])) <= d <= mpmath.mpf(float(s_hi[j])), (kind, zj)


@pytest.mark.parametrize("n", [1, 6, 51])
def test_relax_rows_two_sided_matches_its_twin(n):
    rng = np.random.default_rng(3)
    m = rng.normal(0, 1, (17, 9, n))
    m[0, 0, 0] = 0.0
    ls, us = rng.uniform(-0.5, 1, (17, n)), rng.uniform(-0.5, 1, (17, n))
    off, low = rng.normal(0, 1, (17, n)), rng.normal(0, 1, (17, n))
    eta = rng.uniform(0, 1e-6, (17, n))
    bias = rng.normal(0, 1, n)
    got = kernels.relax_rows(m, ls, us, off, eta, bias, 1e-14, low)
    want = ref.relax_rows(m, ls, us, off, eta, bias, 1e-14, low)
    assert np.array_equal(got[0], want[0])  # one product each: bitwise equal
    for g, w in zip(got[1:], want[1:], strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-13)
    # what the step means: m . a >= lam . z + d_kappa for a between the lines
    pos = m >= 0
    terms = m * np.where(pos, low[:, None, :], off[:, None, :])
    np.testing.assert_allclose(got[1], terms.sum(axis=2) + got[0] @ bias, rtol=1e-12, atol=1e-12)
    assert np.all(got[3] >= 1e-14 * np.abs(terms).sum(axis=2) * (1 - 1e-12))


@pytest.mark.parametrize(
    "kind, dtype",
    [
        *[(k, d) for k in ("tanh", "sigmoid") for d in (np.float32, np.float64)],
        ("softplus", np.float32),
        ("elu", np.float32),
    ],
)
def test_fused_interval_image_matches_its_twin(kind, dtype):
    act = Activation(kind, alpha=1.6732632 if kind == "elu" else 0.0)
    rng = np.random.default_rng(6)
    cz = rng.normal(0, 1, (50, 40)) * 10.0 ** rng.uniform(-3, 2.5, (50, 40))
    rz = rng.uniform(0, 1, cz.shape) * 10.0 ** rng.uniform(-8, 1, cz.shape)
    rz[0, :4] = 0.0
    fused = act_mod.interval_image_fused(act, cz, rz, 1.0 + 2.0**-40, dtype)
    twin = act_mod.interval_image(act, cz, rz * (1.0 + 2.0**-40), dtype)
    for f, t in zip(fused, twin, strict=True):
        assert np.array_equal(f, t)  # the same operations in the same order
    c, r = fused
    # the image of the ends the step moved outward (a narrower interval's need not nest in
    # it to the last bit: float64 softplus is not monotone ulp by ulp) inside c -+ r, exactly
    lo, hi = act_mod.image(act, *kernels.outward_ends(cz, rz, 1.0 + 2.0**-40), dtype)
    for i in rng.choice(c.size, 300, replace=False):
        ci, ri = Fraction(float(c.flat[i])), Fraction(float(r.flat[i]))
        assert ci - ri <= Fraction(float(lo.flat[i])) and Fraction(float(hi.flat[i])) <= ci + ri
