"""The activations' images and lines (``ivspec.engine.activations``) against exact arithmetic
and onnxruntime, and the two-sided backward step's kernel against its twin.

Every line is checked in exact rationals: ``ls z + lb <= g(z) - E`` and ``g(z) + E <= us z +
ub`` at the ends, the kinks and dense model-precision points of each interval, ``g`` the
exact function (mpmath, 200 bits) and ``E`` the op's error bound; and against what
onnxruntime returns for those points.
"""

from __future__ import annotations

from fractions import Fraction

import mpmath
import numpy as np
import pytest

from ivspec.engine import activations as act_mod
from ivspec.engine import bounds, kernels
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
]
ACTIVATIONS = [float32_parameters(a) for a in ACTIVATIONS]
IDS = [a.describe() for a in ACTIVATIONS]
mpmath.mp.prec = 200


def _exact(act: Activation, z: float) -> Fraction:
    """``g(z)`` to 200 bits, as a rational (error below 2^-190 relative)."""
    x = mpmath.mpf(z)
    kind = act.kind
    if kind == "tanh":
        v = mpmath.tanh(x)
    elif kind == "sigmoid":
        v = 1 / (1 + mpmath.exp(-x))
    else:
        f = Fraction(z)
        if kind == "leaky_relu":
            return f if f >= 0 else Fraction(act.alpha) * f
        if kind == "clip":
            f = max(f, Fraction(act.low)) if np.isfinite(act.low) else f
            return min(f, Fraction(act.high)) if np.isfinite(act.high) else f
        v = Fraction(act.alpha) * f + Fraction(act.beta)
        return min(max(v, Fraction(0)), Fraction(1))
    sign, man, exp, _ = v._mpf_
    value = Fraction(int(man)) * Fraction(2) ** int(exp)
    return -value if sign else value


def _ort(act: Activation, z: np.ndarray, dtype) -> np.ndarray:
    """onnxruntime's value of the one op on the model-precision points ``z``."""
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
    session = ort.InferenceSession(model.SerializeToString(), options)
    return session.run(None, {"x": z.astype(dtype)})[0].astype(np.float64)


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
    # onnxruntime has no float64 HardSigmoid
    return [np.float32] if act.kind == "hard_sigmoid" else [np.float32, np.float64]


@pytest.mark.parametrize("act", ACTIVATIONS, ids=IDS)
def test_lines_and_image_hold_exactly_and_for_onnxruntime(act):
    rng = np.random.default_rng(1)
    for dtype in _dtypes(act):
        lo, hi = _intervals(rng, act, dtype)
        ls, lb, us, ub = act_mod.relax(act, lo, hi, dtype)
        a_lo, a_hi = act_mod.image(act, lo, hi, dtype)
        err = act_mod._image(act, lo, hi, dtype)[2]  # the op's error the lines were widened by
        assert np.all(np.isfinite(ls) & np.isfinite(lb) & np.isfinite(us) & np.isfinite(ub))
        for i in range(lo.size):
            z = _points(rng, lo[i], hi[i], dtype)
            y = _ort(act, z, dtype)
            assert np.all(y >= a_lo[i]) and np.all(y <= a_hi[i]), (i, lo[i], hi[i])
            e = Fraction(float(err[i]))
            for zj, yj in zip(z, y, strict=True):
                f = Fraction(float(zj))
                low = Fraction(float(ls[i])) * f + Fraction(float(lb[i]))
                high = Fraction(float(us[i])) * f + Fraction(float(ub[i]))
                g = _exact(act, float(zj))
                slack = abs(g) * Fraction(1, 2**190)
                assert low <= g - e + slack and g + e - slack <= high, (i, zj)
                assert low <= Fraction(float(yj)) <= high, (i, zj, yj)


@pytest.mark.parametrize("act", [a for a in ACTIVATIONS if not a.piecewise_linear], ids=str)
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
    """tanh and sigmoid where they saturate, underflow and overflow their exp."""
    z = np.array([-1e300, -800.0, -745.5, -709.9, -40.0, -1e-300, 0.0, 5e-324, 19.1, 800.0])
    for act in (Activation("tanh"), Activation("sigmoid")):
        lo, hi = act_mod.value(act, z)
        for zj, a, b in zip(z, lo, hi, strict=True):
            x = mpmath.mpf(float(zj))
            g = mpmath.tanh(x) if act.kind == "tanh" else 1 / (1 + mpmath.exp(-x))
            assert mpmath.mpf(float(a)) <= g <= mpmath.mpf(float(b)), (act.kind, zj)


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


@pytest.mark.parametrize("n_prev", [1, 9])
def test_two_sided_shared_step_matches_the_per_row_step(n_prev):
    rng = np.random.default_rng(4)
    b, n = 13, 20
    rows = rng.normal(0, 1, (2 * n, n))
    rows[rng.random(rows.shape) < 0.2] = 0.0
    rel = bounds._Relaxed(
        lo=None,
        hi=None,
        a_max=None,
        lower_slope=rng.uniform(-0.2, 1, (b, n)),
        upper_slope=rng.uniform(-0.2, 1, (b, n)),
        offset=rng.normal(0, 1, (b, n)),
        eta=rng.uniform(0, 1e-6, (b, n)),
        lower_offset=rng.normal(0, 1, (b, n)),
    )
    rel.live = np.arange(n)
    rel.compact_arrays = rel.compact()
    rel.weight = rng.normal(0, 1, (n, n_prev))
    bias = rng.normal(0, 1, n)
    m_t, d_kappa, d_abs, d_err = bounds._shared_step(rows, rel, bias, 1e-14)
    arrays = rel.compact_arrays
    lam, *want = ref.relax_rows(
        np.broadcast_to(rows, (b, *rows.shape)), *arrays[:4], bias, 1e-14, *arrays[4:]
    )
    np.testing.assert_allclose(m_t.transpose(0, 2, 1), lam @ rel.weight, rtol=1e-12, atol=1e-12)
    for g, w in zip((d_kappa, d_abs, d_err), want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("kind", ["tanh", "sigmoid"])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_fused_interval_image_matches_its_twin(kind, dtype):
    act = Activation(kind)
    rng = np.random.default_rng(6)
    cz = rng.normal(0, 1, (50, 40)) * 10.0 ** rng.uniform(-3, 2.5, (50, 40))
    rz = rng.uniform(0, 1, cz.shape) * 10.0 ** rng.uniform(-8, 1, cz.shape)
    rz[0, :4] = 0.0
    fused = act_mod.interval_image_fused(act, cz, rz, 1.0 + 2.0**-40, dtype)
    twin = act_mod.interval_image(act, cz, rz * (1.0 + 2.0**-40), dtype)
    for f, t in zip(fused, twin, strict=True):
        assert np.array_equal(f, t)  # the same operations in the same order
    c, r = fused
    lo, hi = act_mod.image(act, act_mod.down(cz - rz), act_mod.up(cz + rz), dtype)
    for i in rng.choice(c.size, 300, replace=False):  # [lo, hi] inside c -+ r, exactly
        ci, ri = Fraction(float(c.flat[i])), Fraction(float(r.flat[i]))
        assert ci - ri <= Fraction(float(lo.flat[i])) and Fraction(float(hi.flat[i])) <= ci + ri
