"""The linear functions behind the bounds (``bound(..., linear=True)``, ``bound_margin``).

Checked against what shares no code with the engine: onnxruntime on thousands of points
of every box (atom values and linear functions evaluated in float64 with a proven error
margin, the closest points again in exact rationals), and the exact MILP extremes of
``test_milp_soundness`` on small networks.
"""

from __future__ import annotations

import warnings
from fractions import Fraction

import numpy as np
import pytest

from ivspec.engine import bounds
from ivspec.engine.bounds import Bounder, margin_weights
from ivspec.floats import FLOAT64_UNIT, fed_box, gamma
from ivspec.network import mlp_network, random_mlp
from ivspec.problem import And, AtomRef, Case, Or
from tests.engine import test_bounds as tb

SAMPLES = 2000


def _dot(a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """``sum_k a_k b_k + c`` in float64 over the last axis, and a bound of its error."""
    terms = a * b
    k = terms.shape[-1]
    value = terms.sum(axis=-1) + c
    error = 2.0 * gamma(k + 2, FLOAT64_UNIT) * (np.abs(terms).sum(axis=-1) + np.abs(c))
    return value, error + (k + 2) * 2.0**-1022


def _exact(coef, x, const) -> Fraction:
    terms = (Fraction(float(a)) * Fraction(float(b)) for a, b in zip(coef, x, strict=True))
    return sum(terms, Fraction(0)) + Fraction(float(const))


def _points(rng, lo, hi):
    """(B, S, n) float64 points of each box (uniform, not float32 values) and its corners."""
    return tb._samples(rng, lo, hi, SAMPLES)


def _check_side(x, value, value_err, coef, const, side, y_exact):
    """``coef @ x + const`` (per box b, row i) is below (side=+1) / above (side=-1) the
    value at every point: in float64 with both error margins, and, at the point where the
    float64 gap is smallest, in exact rationals (``y_exact(b, s, i)`` the exact value)."""
    lin, lin_err = _dot(x[:, :, None, :], coef[:, None, :, :], const[:, None, :])
    gap = side * (value - lin)
    assert np.all(gap >= -(value_err + lin_err)), side
    worst = gap.reshape(gap.shape[0], -1, gap.shape[2]).argmin(axis=1)
    for b in range(gap.shape[0]):
        for i in range(gap.shape[2]):
            s = worst[b, i]
            exact_lin = _exact(coef[b, i], x[b, s], const[b, i])
            assert side * (y_exact(b, s, i) - exact_lin) >= 0


def _atom_exact(y, coeffs, consts):
    return lambda b, s, i: _exact(coeffs[i], y[b, s], consts[i])


def _margin_exact(y, coeffs, consts, w):
    def exact(b, s, _):
        parts = (
            Fraction(float(w[b, i])) * _exact(coeffs[i], y[b, s], consts[i])
            for i in range(len(consts))
        )
        return sum(parts, Fraction(0))

    return exact


def _onnx(net, x):
    b, s, n = x.shape
    return net.run_onnx(x.reshape(-1, n).astype(net.dtype)).reshape(b, s, -1)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("seed", range(6))
def test_linear_bounds_hold_at_sampled_points(seed, dtype):
    net, coeffs, consts, rng = tb._random_case(seed, dtype)
    lo, hi = tb._boxes(rng, net.n_inputs, 12, np.float64)  # corners need not be float32
    x = _points(rng, lo, hi)
    y = _onnx(net, x)
    value, value_err = _dot(y[:, :, None, :], coeffs[None, None], consts)
    for method in tb.METHODS:
        bounder = Bounder(net, coeffs, consts, method)
        plain = bounder.bound(lo, hi)
        res = bounder.bound(lo, hi, linear=True)
        assert plain.linear is None
        for name in ("lower", "upper", "influence"):  # linear=True changes no bound
            assert np.array_equal(getattr(plain, name), getattr(res, name)), name
        fn = res.linear
        assert fn.lower_coef.shape == fn.upper_coef.shape == (12, coeffs.shape[0], net.n_inputs)
        exact = _atom_exact(y, coeffs, consts)
        _check_side(x, value, value_err, fn.lower_coef, fn.lower_const, 1, exact)
        _check_side(x, value, value_err, fn.upper_coef, fn.upper_const, -1, exact)
        if method == "interval":
            assert np.all(fn.lower_coef == 0) and np.all(fn.upper_coef == 0)
            assert np.array_equal(fn.lower_const, res.lower)
            assert np.array_equal(fn.upper_const, res.upper)


def _box_min(coef, const, lo, hi):
    """Minimum over each box of ``coef @ x + const`` (per box, row), in float64."""
    return np.minimum(coef * lo[:, None, :], coef * hi[:, None, :]).sum(axis=2) + const


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_linear_minimum_is_the_symbolic_bound(dtype):
    """The lower function's minimum over the box is the backward pass's bound, up to the
    fold of the input rounding: never above the symbolic bound, which may also take the
    last layer's interval step (then it is below, and the bound is the tighter), and equal
    to it on most boxes. Likewise for the upper function's maximum."""
    matches = total = 0
    for seed in range(4):
        net, coeffs, consts, rng = tb._random_case(20 + seed, dtype)
        lo, hi = tb._boxes(rng, net.n_inputs, 16, np.float64)
        bounder = Bounder(net, coeffs, consts, "symbolic")
        res = bounder.bound(lo, hi, linear=True)
        fn = res.linear
        sym_lo, sym_hi, _ = bounds.symbolic_bounds(bounder.layers, *fed_box(lo, hi, dtype))
        low = _box_min(fn.lower_coef, fn.lower_const, lo, hi)
        high = -_box_min(-fn.upper_coef, -fn.upper_const, lo, hi)
        tol = (1e-5 if dtype == np.float32 else 1e-12) * (1.0 + np.abs(sym_lo) + np.abs(sym_hi))
        assert np.all(low <= sym_lo + tol) and np.all(high >= sym_hi - tol)
        assert np.all(low <= res.lower + tol) and np.all(high >= res.upper - tol)
        matches += np.sum(low >= sym_lo - tol) + np.sum(high <= sym_hi + tol)
        total += 2 * low.size
    assert matches >= 0.8 * total


def _simplex(rng, b, m, kind):
    if kind == "one-hot":
        return np.eye(m)[rng.integers(0, m, b)]
    if kind == "uniform":
        return np.full((b, m), 1.0 / m)
    w = rng.exponential(size=(b, m))
    return w / w.sum(axis=1, keepdims=True)


def _or_case(lo, hi, coeffs, consts):
    m = coeffs.shape[0]
    formula = Or(tuple(AtomRef(i) for i in range(m))) if m > 1 else AtomRef(0)
    return Case(lo[:1], hi[:1], coeffs, consts, np.ones(m, bool), formula)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("kind", ["one-hot", "uniform", "random", "centre", "lower"])
def test_margin_bounds_hold_at_sampled_points(kind, dtype):
    for seed in range(3):
        net, coeffs, consts, rng = tb._random_case(40 + seed, dtype)
        lo, hi = tb._boxes(rng, net.n_inputs, 10, np.float64)
        bounder = Bounder(net, coeffs, consts, "symbolic")
        m = coeffs.shape[0]
        if kind in ("centre", "lower"):
            lower = bounder.bound(lo, hi).lower if kind == "lower" else None
            w = margin_weights(bounder, _or_case(lo, hi, coeffs, consts), lo, hi, lower)
            assert np.all(w >= 0) and np.allclose(w.sum(axis=1), 1.0)
        else:
            w = _simplex(rng, lo.shape[0], m, kind)
        res = bounder.bound_margin(lo, hi, w)
        assert res.lower.shape == (10, 1) and res.linear.lower_coef.shape == (10, 1, net.n_inputs)
        assert np.all(res.lower <= res.upper) and np.all(np.isfinite(res.lower))
        x = _points(rng, lo, hi)
        y = _onnx(net, x)
        atoms, atom_err = _dot(y[:, :, None, :], coeffs[None, None], consts)
        value, err = _dot(atoms, w[:, None, :], np.zeros(()))
        value_err = err + np.einsum("bsi,bi->bs", atom_err, w)
        value, value_err = value[:, :, None], value_err[:, :, None]
        assert np.all(value + value_err >= res.lower[:, None, :])
        assert np.all(value - value_err <= res.upper[:, None, :])

        fn = res.linear
        exact = _margin_exact(y, coeffs, consts, w)
        _check_side(x, value, value_err, fn.lower_coef, fn.lower_const, 1, exact)
        _check_side(x, value, value_err, fn.upper_coef, fn.upper_const, -1, exact)


def test_a_one_hot_margin_is_its_atoms_symbolic_bound():
    """Weight 1 on atom i starts the backward pass from that atom's row (exactly), so the
    margin's bound is the atom's backward-pass bound up to the start step's rounding
    allowance: never tighter than the symbolic bound (which may also take the interval
    step), and equal to it on most boxes."""
    net, coeffs, consts, rng = tb._random_case(3, np.float32)
    lo, hi = tb._boxes(rng, net.n_inputs, 20, np.float64)
    bounder = Bounder(net, coeffs, consts, "symbolic")
    sym_lo, sym_hi, _ = bounds.symbolic_bounds(bounder.layers, *fed_box(lo, hi, np.float32))
    matches = 0
    for i in range(coeffs.shape[0]):
        w = np.zeros((20, coeffs.shape[0]))
        w[:, i] = 1.0
        res = bounder.bound_margin(lo, hi, w)
        tol = 1e-5 * (1.0 + np.abs(sym_lo[:, i]) + np.abs(sym_hi[:, i]))
        assert np.all(res.lower[:, 0] <= sym_lo[:, i] + tol)
        assert np.all(res.upper[:, 0] >= sym_hi[:, i] - tol)
        matches += np.sum(res.lower[:, 0] >= sym_lo[:, i] - tol)
        matches += np.sum(res.upper[:, 0] <= sym_hi[:, i] + tol)
    assert matches >= 0.8 * 2 * sym_lo.size


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_a_margin_proves_an_or_no_single_atom_proves(dtype):
    """y = (x, -x) through an active hidden layer, x in [-1, 1]: neither atom y_j + 0.1 > 0
    holds on the whole box, their Or does, and the margin (y0 + y1)/2 + 0.1 = 0.1 proves it
    where the winning atom changes inside the box."""
    net = mlp_network(
        [np.array([[1.0], [-1.0]]), np.eye(2)], [np.full(2, 2.0), np.full(2, -2.0)], dtype
    )
    coeffs, consts = np.eye(2), np.full(2, 0.1)
    lo, hi = np.array([[-1.0]]), np.array([[1.0]])
    bounder = Bounder(net, coeffs, consts, "symbolic")
    atoms = bounder.bound(lo, hi)
    assert np.all(atoms.lower <= 0)
    w = margin_weights(bounder, _or_case(lo, hi, coeffs, consts), lo, hi)
    np.testing.assert_allclose(w, 0.5)
    res = bounder.bound_margin(lo, hi, w)
    assert 0 < res.lower[0, 0] <= 0.1 <= res.upper[0, 0]
    assert _box_min(res.linear.lower_coef, res.linear.lower_const, lo, hi)[0, 0] > 0


def test_void_boxes_have_no_linear_bound():
    # y0 = 2e38 (x0 + x1): onnxruntime may overflow near (1, 1) (test_extremes)
    net = mlp_network([np.array([[2e38, 2e38]], dtype=np.float32)], [np.zeros(1)])
    bounder = Bounder(net, np.array([[-1.0]]), np.array([1e39]))
    lo = np.array([[0.99, 0.99], [0.0, 0.0]])
    hi = np.array([[1.0, 1.0], [1e-3, 1e-3]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for res in (
            bounder.bound(lo, hi, linear=True),
            bounder.bound_margin(lo, hi, np.ones((2, 1))),
        ):
            fn = res.linear
            assert res.lower[0, 0] == -np.inf and res.upper[0, 0] == np.inf
            assert np.all(fn.lower_coef[0] == 0) and np.all(fn.upper_coef[0] == 0)
            assert fn.lower_const[0, 0] == -np.inf and fn.upper_const[0, 0] == np.inf
            assert res.lower[1, 0] > 0 and np.all(np.isfinite(fn.lower_coef[1]))
            assert _box_min(fn.lower_coef, fn.lower_const, lo, hi)[1, 0] > 0  # proven there too


def test_scaled_atoms_give_scaled_linear_bounds():
    """An atom bounded as ``2**-e`` times itself (huge coefficients) gets its linear
    functions scaled back exactly."""
    net = random_mlp([3, 6, 2], seed=2)
    box = (np.zeros((4, 3)), np.full((4, 3), 0.5))
    plain = Bounder(net, np.array([[1.0, -1.0]]), np.array([0.25]))
    big = Bounder(net, np.array([[2.0**400, -(2.0**400)]]), np.array([2.0**398]))
    one = np.ones((4, 1))
    pairs = [(plain.bound(*box, linear=True), big.bound(*box, linear=True))]
    pairs.append((plain.bound_margin(*box, one), big.bound_margin(*box, one)))
    for (small, huge), exact in zip(pairs, (True, False), strict=True):
        for name in ("lower_coef", "lower_const", "upper_coef", "upper_const"):
            want = getattr(small.linear, name) * 2.0**400
            if exact:  # the same folded layers, scaled exactly
                assert np.array_equal(getattr(huge.linear, name), want), name
            else:  # the margin's start row 2**400 @ W' differs only in underflow allowances
                np.testing.assert_allclose(getattr(huge.linear, name), want, rtol=1e-12)


def test_linear_results_do_not_depend_on_jobs():
    net, coeffs, consts, rng = tb._random_case(7, np.float32)
    lo, hi = tb._boxes(rng, net.n_inputs, 300, np.float32)
    w = _simplex(rng, 300, coeffs.shape[0], "random")
    one, two = Bounder(net, coeffs, consts, jobs=1), Bounder(net, coeffs, consts, jobs=2)
    one._chunk = two._chunk = 64  # several chunks, so the threads share the work
    for a, b in (
        (one.bound(lo, hi, linear=True), two.bound(lo, hi, linear=True)),
        (one.bound_margin(lo, hi, w), two.bound_margin(lo, hi, w)),
    ):
        for name in ("lower_coef", "lower_const", "upper_coef", "upper_const"):
            assert np.array_equal(getattr(a.linear, name), getattr(b.linear, name))


def test_bad_margin_arguments_are_rejected():
    net = random_mlp([3, 4, 2])
    box = (np.zeros((2, 3)), np.ones((2, 3)))
    with pytest.raises(ValueError, match="symbolic"):
        Bounder(net, np.eye(2), np.zeros(2), "interval").bound_margin(*box, np.ones((2, 2)))
    bounder = Bounder(net, np.eye(2), np.zeros(2))
    with pytest.raises(ValueError, match="weights"):
        bounder.bound_margin(*box, np.ones((2, 3)))
    with pytest.raises(ValueError, match="weights"):
        bounder.bound_margin(*box, np.full((2, 2), np.nan))
    both = And((AtomRef(0), AtomRef(1)))
    case = Case(box[0][:1], box[1][:1], np.eye(2), np.zeros(2), np.ones(2, bool), both)
    with pytest.raises(ValueError, match="Or"):
        margin_weights(bounder, case, *box)


# ---- the exact extremes (the MILP of test_milp_soundness) lie within the linear bounds ----


@pytest.mark.parametrize("seed", range(8))
def test_linear_bounds_contain_the_milp_extremes(seed):
    pytest.importorskip("scipy.optimize")
    from tests.engine import test_milp_soundness as milp

    net, _, weights, biases, lo, hi, coeffs, consts, _ = milp._instance(seed)
    box = (lo[None], hi[None])
    bounder = Bounder(net, coeffs, consts, "symbolic")
    fn = bounder.bound(*box, linear=True).linear
    low = _box_min(fn.lower_coef, fn.lower_const, *box)[0]
    high = -_box_min(-fn.upper_coef, -fn.upper_const, *box)[0]
    tol = 1e-7 * (1.0 + np.abs(consts).max())  # HiGHS's feasibility tolerance
    for i in range(coeffs.shape[0]):
        true_min = -milp._milp_clause(weights, biases, lo, hi, coeffs, consts, [i])
        true_max = milp._milp_clause(weights, biases, lo, hi, -coeffs, -consts, [i])
        assert low[i] <= true_min + tol and high[i] >= true_max - tol, (i, low, true_min)
    w = np.full((1, coeffs.shape[0]), 1.0 / coeffs.shape[0])
    res = bounder.bound_margin(*box, w)
    combined, offset = w[0] @ coeffs, np.array([w[0] @ consts])
    true_min = -milp._milp_clause(weights, biases, lo, hi, combined[None], offset, [0])
    true_max = milp._milp_clause(weights, biases, lo, hi, -combined[None], -offset, [0])
    fn = res.linear
    assert _box_min(fn.lower_coef, fn.lower_const, *box)[0, 0] <= true_min + tol
    assert -_box_min(-fn.upper_coef, -fn.upper_const, *box)[0, 0] >= true_max - tol
    assert res.lower[0, 0] <= true_min + tol and res.upper[0, 0] >= true_max - tol
