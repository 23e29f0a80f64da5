"""The fused ReLU pass (ivspec/engine/fused.py) against the numpy symbolic pass.

With every hidden neuron given backward rows (the fused pass does; numpy gives them to the
neurons loose on some box of the chunk), the two compute the same terms in other orders:
every result agrees to about 1e-12. Soundness against onnxruntime is sampled for both paths
in test_bounds.py and the MILP tests, which run through the Bounder (the fused pass for
ReLU networks).
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from ivspec.engine import bounds as bd
from ivspec.engine import fused
from ivspec.engine.bounds import Bounder
from ivspec.floats import fed_box
from ivspec.network import random_mlp
from tests.engine import test_bounds as tb


@pytest.fixture
def every_neuron_tightened(monkeypatch):
    """numpy's pass with backward rows for every neuron of every hidden layer."""

    def tighten(layers, relaxed, k, ilo, ihi, eps, c0, r0, fused_steps):
        every = np.arange(layers[k].n_out)
        clo, chi, _ = bd._backward(layers, relaxed, k, eps, c0, r0, fused_steps, every)
        return np.maximum(ilo, clo), np.minimum(ihi, chi)

    monkeypatch.setattr(bd, "_tighten", tighten)


def _close(a, b, rtol=1e-11):
    """Equal where both are finite (to rtol, relative to 1 + |b|), infinite at the same
    places."""
    a, b = np.asarray(a), np.asarray(b)
    assert np.array_equal(np.isfinite(a), np.isfinite(b))
    both = np.isfinite(a)
    assert np.all(np.abs(a[both] - b[both]) <= rtol * (1.0 + np.abs(b[both])))
    assert np.array_equal(a[~both], b[~both])


def _close_linear(parts, fn):
    want = (fn.lower_coef, fn.lower_const, fn.upper_coef, fn.upper_const)
    for g, w in zip(parts, want, strict=True):
        _close(g, w)


def _numpy(layers, flo, fhi, limit, prior=None):
    with np.errstate(over="ignore", invalid="ignore"):
        return bd._symbolic(layers, flo, fhi, True, None, limit, True, prior=prior)


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_fused_equals_numpy_with_every_neuron_tightened(every_neuron_tightened, seed, dtype):
    net, coeffs, consts, rng = tb._random_case(seed, dtype)
    if len(net.layers) < 2:
        pytest.skip("one layer: the numpy pass alone")
    lo, hi = tb._boxes(rng, net.n_inputs, 48, dtype)
    bounder = Bounder(net, coeffs, consts)
    assert bounder._fused is not None
    flo, fhi = fed_box(lo, hi, net.dtype)
    want = _numpy(bounder.layers, flo, fhi, bounder._limit)
    with np.errstate(over="ignore", invalid="ignore"):
        got = fused.symbolic_relu(bounder._fused, flo, fhi, bounder._limit)
    for g, w in zip(got[:3], want[:3], strict=True):  # bounds, |Lambda| at the input
        _close(g, w)
    _close_linear(got[3], want[3])
    for g, w in zip(got[4], want[4], strict=True):  # hidden bounds
        _close(g, w)


def test_fused_void_boxes_are_the_numpy_ones():
    # huge boxes overflow (bounds past the limit): void, as numpy makes them
    net = random_mlp([3, 6, 6, 2], seed=1, dtype=np.float32)
    bounder = Bounder(net, np.array([[1.0, -1.0]]), np.zeros(1))
    lo = np.array([[-1.0, -1.0, -1.0], [-3e38, 0.0, 0.0], [0.0, 0.0, 0.0]])
    hi = np.array([[1.0, 1.0, 1.0], [3e38, 0.0, 0.0], [0.0, 0.0, 0.0]])
    flo, fhi = fed_box(lo, hi, net.dtype)
    want = _numpy(bounder.layers, flo, fhi, bounder._limit)
    with np.errstate(over="ignore", invalid="ignore"):
        got = fused.symbolic_relu(bounder._fused, flo, fhi, bounder._limit)
    assert np.isneginf(got[0][1]).all() and np.isposinf(got[1][1]).all()
    for g, w in zip(got[:3], want[:3], strict=True):
        _close(g, w)
    _close_linear(got[3], want[3])


def test_fused_is_used_for_relu_networks_only():
    relu = random_mlp([3, 4, 2], seed=0)
    wide = random_mlp([3, fused.MAX_WIDTH + 1, 2], seed=0)
    one = random_mlp([3, 2], seed=0)
    assert fused.supports(Bounder(relu, np.eye(2), np.zeros(2)).layers)
    assert not fused.supports(Bounder(wide, np.eye(2), np.zeros(2)).layers)
    assert not fused.supports(Bounder(one, np.eye(2), np.zeros(2)).layers)
    assert Bounder(relu, np.eye(2), np.zeros(2), method="interval")._fused is None


def test_next_up_and_down_are_nextafter():
    # the kernel's fast nextafter against numpy's on random magnitudes and on both sides of
    # every binade's edge, the subnormals, the largest float and the infinities
    rng = np.random.default_rng(0)
    edges = np.ldexp(1.0, np.arange(-1074, 1024))
    with np.errstate(over="ignore"):
        _compare_nextafter(rng, edges)


def _compare_nextafter(rng, edges):
    values = [
        rng.standard_normal(200_000) * 10.0 ** rng.uniform(-308, 308, 200_000),
        np.ldexp(rng.uniform(1, 2, 200_000), rng.integers(-1074, 1024, 200_000)),
        *(f(edges) for f in (lambda e: e, lambda e: np.nextafter(e, 0), lambda e: -e)),
        np.nextafter(edges, np.inf),
        -np.nextafter(edges, 0),
        np.array([0.0, -0.0, 5e-324, np.finfo(np.float64).max, np.inf, -np.inf, 1.0, 3.0]),
    ]
    x = np.concatenate(values)
    x = np.concatenate([x, -x])
    up, down = np.empty_like(x), np.empty_like(x)
    _both_ways(x, up, down)
    assert np.array_equal(up, np.nextafter(x, np.inf))
    assert np.array_equal(down, np.nextafter(x, -np.inf))


@numba.njit
def _both_ways(x, up, down):  # pragma: no cover - compiled
    for i in range(x.size):
        up[i] = fused._next_up(x[i])
        down[i] = fused._next_down(x[i])


@pytest.mark.parametrize("sizes", [[4, 12, 12, 12, 3], [5, 40, 40, 40, 3]])
def test_fused_with_a_prior_equals_numpy_box_by_box(sizes):
    # a child with its parent's bounds: rows for the neurons loose on the box, and for those
    # the prior does not know (-inf, +inf, NaN); box by box (a chunk of one) the numpy pass
    # gives rows to the loose ones, so where the prior knows every neuron the two agree
    # (three hidden layers of 40: the steps' rows as columns)
    net = random_mlp(sizes, seed=7, dtype=np.float32)
    rng = np.random.default_rng(7)
    lo, hi = tb._boxes(rng, sizes[0], 12, np.float32)
    bounder = Bounder(net, np.eye(3), np.zeros(3))
    flo, fhi = fed_box(lo, hi, net.dtype)
    parent = _numpy(bounder.layers, flo - 0.01, fhi + 0.01, bounder._limit)[4]
    with np.errstate(over="ignore", invalid="ignore"):
        got = fused.symbolic_relu(bounder._fused, flo, fhi, bounder._limit, parent, False)
    assert got[3] is None
    for b in range(lo.shape[0]):
        one = slice(b, b + 1)
        prior = tuple(p[one] for p in parent)
        want = _numpy(bounder.layers, flo[one], fhi[one], bounder._limit, prior)
        for g, w in zip(got[:3], want[:3], strict=True):
            _close(g[one], w)
        for g, w in zip(got[4], want[4], strict=True):
            _close(g[one], w)
    # a prior that knows nothing is no prior
    nothing = (np.full_like(parent[0], -np.inf), np.full_like(parent[1], np.nan))
    with np.errstate(over="ignore", invalid="ignore"):
        blind = fused.symbolic_relu(bounder._fused, flo, fhi, bounder._limit, nothing)
        plain = fused.symbolic_relu(bounder._fused, flo, fhi, bounder._limit)
    for g, w in zip(blind[:3], plain[:3], strict=True):
        assert np.array_equal(g, w)


def test_a_deep_network_gets_fewer_boxes_a_call():
    # the deadline is checked between calls: a call's work stays under FUSED_WORK
    small = Bounder(random_mlp([9, 64, 64, 12], seed=0), np.eye(12), np.zeros(12))
    deep = Bounder(random_mlp([5, *[100] * 5, 2], seed=0), np.eye(2), np.zeros(2))
    huge = Bounder(random_mlp([5, *[200] * 6, 2], seed=0), np.eye(2), np.zeros(2))
    assert small._chunk == bd.FUSED_CHUNK
    assert 1 < deep._chunk < bd.FUSED_CHUNK
    assert deep._chunk * fused.work_per_box(deep.layers) <= bd.FUSED_WORK
    assert huge._chunk == 1  # one box is past the budget: one a call
