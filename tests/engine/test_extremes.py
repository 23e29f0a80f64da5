"""Extreme coefficients and weights: no RuntimeWarning, and never a wrong verdict.

Bounds that overflow leave a sub-area undecided; where onnxruntime itself might
overflow the sub-area is never proven safe (docs/soundness.md §7).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import ivspec
from ivspec.engine.bounds import make_bounder
from ivspec.engine.result import Reason, Verdict
from ivspec.network import mlp_network, random_mlp
from ivspec.problem import AtomRef, Case, Problem

NET = random_mlp([3, 16, 16, 2], seed=4)
_Y = NET.forward(np.random.default_rng(0).random((20000, 3)))
_D = _Y[:, 0] - _Y[:, 1]
LOW, HIGH = float(_D.min()), float(_D.max())


def _problem(coeffs, const, n_in=3, n_out=2, strict=True, name="p"):
    case = Case(
        np.zeros((1, n_in)),
        np.ones((1, n_in)),
        np.array([coeffs], dtype=float),
        [const],
        [strict],
        AtomRef(0),
    )
    return Problem.unscaled(name, (case,))


def _check(network, problem, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any RuntimeWarning fails the test
        return ivspec.check(network, problem, timeout=20, **options).properties[0]


@pytest.mark.parametrize("scale", [1e30, 1e300, 1e-300])
@pytest.mark.parametrize("method", ["symbolic", "interval"])
def test_huge_and_tiny_atom_coefficients_give_the_right_verdicts(scale, method):
    # scale * (y0 - y1 - LOW + margin) > 0 holds everywhere; scale * (y0 - y1 - mid) breaks
    margin = 0.5 * (HIGH - LOW) + 1.0
    holds = _check(NET, _problem([scale, -scale], scale * (-LOW + margin)), method=method)
    assert holds.verdict is Verdict.VERIFIED
    breaks = _check(NET, _problem([scale, -scale], -scale * 0.5 * (LOW + HIGH)), method=method)
    assert breaks.verdict is Verdict.VIOLATED and breaks.counterexamples


def test_atom_bounds_are_the_scaled_bounds():
    # bounds of 2**400 * atom are 2**400 times the bounds of the atom, exactly
    box = (np.zeros((4, 3)), np.full((4, 3), 0.5))
    plain = make_bounder(NET, np.array([[1.0, -1.0]]), np.array([0.25])).bound(*box)
    big = make_bounder(NET, np.array([[2.0**400, -(2.0**400)]]), np.array([2.0**398])).bound(*box)
    assert np.array_equal(big.lower, plain.lower * 2.0**400)
    assert np.array_equal(big.upper, plain.upper * 2.0**400)


def test_atom_values_past_the_float64_range():
    # 1e300 * y0 - 1e308 with y0 = 1e10 x0: the atom's values pass 1e308 (no float holds
    # them), yet each box gets the bounds that decide it, and no warning escapes
    net = mlp_network([np.eye(2) * 1e10, np.eye(2)], [np.zeros(2), np.zeros(2)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for method in ("symbolic", "interval"):
            b = make_bounder(net, np.array([[1e300, 0.0]]), np.array([-1e308]), method=method)
            lo = np.array([[0.5, 0.0], [0.0, 0.0]])
            hi = np.array([[1.0, 1.0], [1e-3, 1.0]])
            bounds = b.bound(lo, hi)
            assert bounds.lower[0, 0] > 0  # atom >= 5e309 - 1e308 there
            assert bounds.upper[1, 0] < 0  # atom <= 1e307 - 1e308 there
            assert np.all(np.isfinite(bounds.lower)) and not np.any(np.isnan(bounds.upper))


def test_weights_near_float32_max_are_never_proven_safe():
    # y0 = 2e38 (x0 + x1): onnxruntime overflows to inf near x = (1, 1), a float32 network
    # whose outputs leave the float32 range there. Nothing may be proven about that corner.
    w = np.array([[2e38, 2e38]], dtype=np.float32)
    net = mlp_network([w], [np.zeros(1)])
    r = _check(
        net, _problem([-1.0], 1e39, n_in=2, n_out=1), mode="measure", max_subareas=2000
    )  # 1e39 - y0 > 0
    assert r.verdict is not Verdict.VERIFIED
    assert r.volume.safe < 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        b = make_bounder(net, np.array([[-1.0]]), np.array([1e39]))
        bounds = b.bound(np.array([[0.99, 0.99], [0.0, 0.0]]), np.array([[1.0, 1.0], [1e-3, 1e-3]]))
    assert bounds.lower[0, 0] == -np.inf and bounds.upper[0, 0] == np.inf  # may overflow
    assert np.isfinite(bounds.lower[1, 0]) and bounds.lower[1, 0] > 0  # far from it: proven


@pytest.mark.parametrize("method", ["symbolic", "interval"])
def test_deep_growth_overflows_the_bounds_without_a_wrong_answer(method):
    # 200 layers of |W| ~ 5: interval radii pass the float32 range; the property holds
    # (outputs die out) but may only be VERIFIED by finite bounds, and no warning escapes
    rng = np.random.default_rng(5)
    ws = [rng.normal(size=(4, 4)) * 1.8 for _ in range(200)] + [np.ones((1, 4))]
    bs = [np.zeros(4)] * 200 + [np.zeros(1)]
    net = mlp_network(ws, bs)
    r = _check(net, _problem([-1.0], 1e30, n_in=4, n_out=1), method=method, max_subareas=64)
    assert r.verdict in (Verdict.VERIFIED, Verdict.UNKNOWN)
    if r.verdict is Verdict.UNKNOWN:
        assert r.reason in (Reason.BUDGET, Reason.DEPTH, Reason.TIMEOUT)


_MINE = (
    "bisect.py",
    "bounds.py",
    "verify.py",
    "kernels.py",
    "reference.py",
    "onnx_loader.py",
    "ops.py",
    "check.py",
    "network.py",
)


@pytest.mark.parametrize("uniform", [None, 64])
@pytest.mark.parametrize("lo, hi", [(-1e308, 1e308), (1e308, 1.7e308), (-1e-300, 1e-300)])
def test_boxes_at_the_ends_of_the_float_range(lo, hi, uniform):
    # widths, midpoints and volumes past the float range: no warning from the engine, and
    # never VERIFIED where the network's values overflow (y < 1e9 fails for x ~ 1e308)
    net = random_mlp([2, 8, 1], seed=0)
    case = Case(
        np.full((1, 2), lo), np.full((1, 2), hi), np.array([[-1.0]]), [1e9], [True], AtomRef(0)
    )
    p = Problem("p", (case,), ("a", "b"), ("y",), np.ones(2), np.zeros(2), np.ones(1), np.zeros(1))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = ivspec.check(
            net, p, timeout=10, mode="measure", max_subareas=2000, uniform=uniform
        ).properties[0]
    ours = [w for w in caught if w.filename.endswith(_MINE)]
    assert not ours, [str(w.message) + " " + w.filename for w in ours]
    if hi < 1:
        assert r.verdict is Verdict.VERIFIED
    else:
        assert r.verdict is not Verdict.VERIFIED and r.volume.safe < 1.0


def test_volume_weights_of_boxes_past_the_float_range():
    from ivspec.engine.verify import box_weights

    lo = np.zeros((2, 2))
    hi = np.array([[1e200, 1e200], [2e200, 2e200]])  # volumes 1e400 and 4e400
    case = Case(lo, hi, np.array([[1.0]]), [0.0], [True], AtomRef(0))
    p = Problem("p", (case,), ("a", "b"), ("y",), np.ones(2), np.zeros(2), np.ones(1), np.zeros(1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (w,) = box_weights(p)
        case2 = Case(
            np.full((1, 2), -1.7e308),
            np.full((1, 2), 1.7e308),
            np.array([[1.0]]),
            [0.0],
            [True],
            AtomRef(0),
        )
        (w2,) = box_weights(
            Problem(
                "q", (case2,), ("a", "b"), ("y",), np.ones(2), np.zeros(2), np.ones(1), np.zeros(1)
            )
        )
    assert w == pytest.approx([0.2, 0.8]) and w2 == pytest.approx([1.0])


@pytest.mark.parametrize("seed", range(12))
def test_random_extreme_scales_never_give_a_wrong_verdict(seed):
    # weights scaled up to 1e21 a layer (onnxruntime's float32 values pass 3e38 on part of
    # the box for some seeds), atom coefficients from 1e-300 to 1e300, y < t with t below
    # or well above the sampled outputs: a VERIFIED property must hold, with finite
    # outputs, on every point onnxruntime is fed; a VIOLATED one has a finite witness
    rng = np.random.default_rng(seed)
    s1, s2 = 10.0 ** rng.uniform(0, 21, size=2)
    if seed >= 10:  # onnxruntime's outputs overflow on part of the box
        s1 = s2 = 10.0**18.8
    w1 = rng.normal(size=(6, 2)) * s1
    w2 = rng.normal(size=(1, 6)) * s2
    net = mlp_network([w1, w2], [rng.normal(size=6), np.zeros(1)])
    x = rng.random((3000, 2)).astype(np.float32).astype(np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        y = net.run_onnx(x)[:, 0]
    finite = np.isfinite(y)
    top = float(np.max(np.abs(y[finite]))) if finite.any() else 1.0
    t = 2.0 * top + 1.0 if seed % 2 else -0.5 * top  # holds (if finite) / fails
    k = 10.0 ** rng.uniform(-300, 300 - np.log10(abs(t) + 1.0))  # k t stays finite
    p = _problem([-k], k * t, n_in=2, n_out=1)  # k (t - y) > 0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = ivspec.check(net, p, timeout=5, max_subareas=3000).properties[0]
    assert not [w for w in caught if w.filename.endswith(_MINE)]
    if r.verdict is Verdict.VERIFIED:
        assert finite.all() and np.all(y < t)
    if r.verdict is Verdict.VIOLATED:
        ce = r.counterexamples[0]
        assert np.isfinite(ce.output).all() and ce.output[0] >= t
