"""Soundness of the atom bounds against code that shares nothing with the engine.

onnxruntime (``Network.run_onnx``) on dense samples and box corners, and an exact MILP
(scipy's HiGHS, big-M ReLUs) for the true range of an atom over a box.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from ivspec.engine import bisect as bs
from ivspec.engine.bounds import AtomBounds, Bounder, make_bounder
from ivspec.network import mlp_network, random_mlp

METHODS = ("interval", "symbolic")


def _random_case(seed: int, dtype, weight_scale: float = 1.0):
    rng = np.random.default_rng(seed)
    n_in = int(rng.integers(2, 7))
    hidden = [int(rng.integers(3, 13)) for _ in range(int(rng.integers(1, 4)))]
    n_out = int(rng.integers(2, 5))
    sizes = [n_in, *hidden, n_out]
    weights = [
        rng.normal(0, weight_scale * np.sqrt(2 / a), (b, a))
        for a, b in zip(sizes, sizes[1:], strict=False)
    ]
    biases = [rng.normal(0, 0.3 * weight_scale, b) for b in sizes[1:]]
    net = mlp_network(weights, biases, dtype)
    m = int(rng.integers(1, 4))
    coeffs = rng.integers(-2, 3, (m, n_out)).astype(np.float64)
    consts = rng.normal(0, 0.5, m)
    return net, coeffs, consts, rng


def _boxes(rng, n_in: int, n_box: int, dtype):
    centre = rng.uniform(-2, 2, (n_box, n_in))
    radius = rng.uniform(0, 1, (n_box, n_in)) * 10.0 ** rng.uniform(-4, 0, (n_box, 1))
    radius[:, rng.random(n_in) < 0.2] = 0.0  # some pinned inputs
    lo, hi = centre - radius, centre + radius
    return lo.astype(dtype).astype(np.float64), hi.astype(dtype).astype(np.float64)


def _samples(rng, lo, hi, n: int):
    """Uniform points and every corner (up to 64) of each box: (B, S, n_in)."""
    n_in = lo.shape[1]
    u = rng.random((lo.shape[0], n, n_in))
    corners = np.array(list(itertools.product([0.0, 1.0], repeat=n_in)))[:64]
    u = np.concatenate([u, np.broadcast_to(corners, (lo.shape[0], *corners.shape))], axis=1)
    return lo[:, None, :] + u * (hi - lo)[:, None, :]


def _onnx_atoms(net, coeffs, consts, x):
    b, s, n_in = x.shape
    y = net.run_onnx(x.reshape(-1, n_in).astype(net.dtype)).reshape(b, s, -1)
    return y @ coeffs.T + consts


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("seed", range(8))
def test_onnx_samples_lie_inside_the_bounds(seed, dtype):
    net, coeffs, consts, rng = _random_case(seed, dtype)
    lo, hi = _boxes(rng, net.n_inputs, 24, dtype)
    x = _samples(rng, lo, hi, 40)
    values = _onnx_atoms(net, coeffs, consts, x)
    results = {}
    for method in METHODS:
        res = Bounder(net, coeffs, consts, method).bound(lo, hi)
        assert res.lower.shape == res.upper.shape == (24, coeffs.shape[0])
        assert np.all(values >= res.lower[:, None, :]), method
        assert np.all(values <= res.upper[:, None, :]), method
        assert np.all(res.influence >= 0) and np.all(res.influence[hi == lo] == 0)
        results[method] = res
    # symbolic is never looser than interval, box by box and atom by atom
    assert np.all(results["symbolic"].lower >= results["interval"].lower)
    assert np.all(results["symbolic"].upper <= results["interval"].upper)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("seed", range(8))
def test_a_parents_hidden_bounds_keep_its_childrens_bounds_sound(seed, dtype):
    # children bounded with their parent's hidden bounds as ``prior``: onnxruntime's values
    # stay inside, the hidden bounds only shrink, and a prior that knows nothing changes
    # nothing
    net, coeffs, consts, rng = _random_case(seed, dtype)
    lo, hi = _boxes(rng, net.n_inputs, 24, dtype)
    bounder = Bounder(net, coeffs, consts)
    parent = bounder.bound(lo, hi)
    assert parent.hidden[0].shape == (24, bounder.n_hidden)
    assert np.all(parent.hidden[0] <= parent.hidden[1])
    dims = np.argmax(hi - lo, axis=1)
    clo, chi = bs.split(lo, hi, dims)
    prior = tuple(np.repeat(h, 2, axis=0) for h in parent.hidden)
    kids = bounder.bound(clo, chi, prior=prior)
    values = _onnx_atoms(net, coeffs, consts, _samples(rng, clo, chi, 40))
    assert np.all(values >= kids.lower[:, None, :]) and np.all(values <= kids.upper[:, None, :])
    assert np.all(kids.hidden[0] >= prior[0]) and np.all(kids.hidden[1] <= prior[1])
    nothing = (np.full_like(prior[0], -np.inf), np.full_like(prior[1], np.inf))
    plain, blind = bounder.bound(clo, chi), bounder.bound(clo, chi, prior=nothing)
    assert np.array_equal(plain.lower, blind.lower) and np.array_equal(plain.upper, blind.upper)
    assert Bounder(net, coeffs, consts, "interval").bound(lo, hi).hidden is None


def test_relaxation_influence_weighs_unstable_neurons_by_the_inputs_they_read():
    # hidden neuron 0 reads input 0 only, neuron 1 input 1 only; on the box neuron 0 is
    # unstable (range [-1, 1]) and neuron 1 active ([1, 2]): all the looseness is input 0's
    net = mlp_network([np.eye(2), np.ones((1, 2))], [np.array([0.0, 1.0]), np.zeros(1)])
    bounder = Bounder(net, np.ones((1, 1)), np.zeros(1))
    lo, hi = np.array([[-1.0, 0.0], [-1.0, 0.0]]), np.array([[1.0, 1.0], [1.0, 0.0]])
    res = bounder.bound(lo, hi)
    score = bounder.relaxation_influence(lo, hi, res.hidden)
    assert score[0, 0] == pytest.approx(0.5) and score[0, 1] == 0.0  # height 1 * 1 / 2
    assert score[1, 1] == 0.0  # a pinned input widens nothing
    # a second layer reads neuron 0 through |W|: its own unstable neuron counts for input 0
    deep = mlp_network(
        [np.eye(2), np.array([[1.0, 0.0]]), np.ones((1, 1))],
        [np.array([0.0, 1.0]), np.array([-0.25]), np.zeros(1)],
    )
    bounder = Bounder(deep, np.ones((1, 1)), np.zeros(1))
    res = bounder.bound(lo[:1], hi[:1])
    deeper = bounder.relaxation_influence(lo[:1], hi[:1], res.hidden)
    assert deeper[0, 0] > score[0, 0] and deeper[0, 1] == 0.0
    assert Bounder(net, np.ones((1, 1)), np.zeros(1), "interval").n_hidden == 0


def _magnitude(net, coeffs, consts, x):
    a = np.abs(x)
    for layer in net.layers:
        a = a @ np.abs(layer.weight).T + np.abs(layer.bias)
    return a @ np.abs(coeffs).T + np.abs(consts)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_zero_width_boxes_give_the_value(method, dtype):
    """Large weights make onnxruntime's rounding visible; the bounds must still hold it."""
    for seed in range(4):
        net, coeffs, consts, rng = _random_case(100 + seed, dtype, weight_scale=30.0)
        x = rng.uniform(-3, 3, (32, net.n_inputs)).astype(dtype).astype(np.float64)
        res = Bounder(net, coeffs, consts, method).bound(x, x)
        value = _onnx_atoms(net, coeffs, consts, x[:, None, :])[:, 0, :]
        assert np.all(res.lower <= value) and np.all(value <= res.upper)
        scale = 1.0 + _magnitude(net, coeffs, consts, x)  # what rounding errors scale with
        tol = 1e-4 if dtype == np.float32 else 1e-12
        assert np.all(res.upper - res.lower <= tol * scale)
        assert np.all(res.influence == 0)


def test_symbolic_is_much_tighter_than_interval_on_a_deep_net():
    net = random_mlp([4, 24, 24, 24, 3], seed=3)
    coeffs = np.array([[1.0, -1.0, 0.0], [0.0, 1.0, -1.0]])
    lo = np.full((4, 4), -0.5)
    hi = np.full((4, 4), 0.5)
    sym = Bounder(net, coeffs, np.zeros(2), "symbolic").bound(lo, hi)
    itv = Bounder(net, coeffs, np.zeros(2), "interval").bound(lo, hi)
    assert np.all((sym.upper - sym.lower) < 0.5 * (itv.upper - itv.lower))


def test_results_do_not_depend_on_jobs_and_barely_on_batching():
    net, coeffs, consts, rng = _random_case(7, np.float32)
    lo, hi = _boxes(rng, net.n_inputs, 300, np.float32)
    for method in METHODS:
        one = Bounder(net, coeffs, consts, method, jobs=1).bound(lo, hi)
        two = Bounder(net, coeffs, consts, method, jobs=2).bound(lo, hi)
        assert np.array_equal(one.lower, two.lower) and np.array_equal(one.upper, two.upper)
        # BLAS may sum a lone row in another order: equal up to rounding, both sound
        single = Bounder(net, coeffs, consts, method).bound(lo[5:6], hi[5:6])
        np.testing.assert_allclose(single.lower, one.lower[5:6], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(single.upper, one.upper[5:6], rtol=1e-5, atol=1e-6)


def test_an_output_relu_is_folded_after_it():
    """A model whose last op is a ReLU: atoms of relu(z) are bounded, not of z."""
    from ivspec.network.network import AffineLayer, Network

    base = random_mlp([3, 8, 2], seed=5, dtype=np.float64)
    last = base.layers[-1]
    layers = (base.layers[0], AffineLayer.dense(last.weight, last.bias - 5.0, True, np.float64))
    net = Network(layers, b"", "input", "output", (None, 3), (None, 2), dtype=np.float64)
    lo, hi = np.zeros((1, 3)), np.full((1, 3), 0.1)
    for method in METHODS:
        res = Bounder(net, np.eye(2), np.zeros(2), method).bound(lo, hi)
        assert np.all(res.lower >= -1e-12)  # relu outputs are nonnegative
        assert np.all(res.upper <= 1e-12)  # and here all zero: the pre-activations are < -4


def test_bad_arguments_are_rejected():
    net = random_mlp([3, 4, 2])
    with pytest.raises(ValueError, match="method"):
        Bounder(net, np.eye(2), np.zeros(2), "magic")
    with pytest.raises(ValueError, match="coeffs"):
        Bounder(net, np.eye(3), np.zeros(3))
    bounder = make_bounder(net, np.eye(2), np.zeros(2), "interval", 1)
    with pytest.raises(ValueError, match="lo <= hi"):
        bounder.bound(np.ones((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"\(B, 3\)"):
        bounder.bound(np.zeros((1, 2)), np.zeros((1, 2)))
    assert isinstance(bounder.bound(np.zeros((2, 3)), np.ones((2, 3))), AtomBounds)


# ---- exact MILP (scipy HiGHS, big-M ReLUs): the true range lies inside the bounds ----


def _naive_preactivation_bounds(weights, biases, lo, hi):
    out, a_lo, a_hi = [], lo, hi
    for w, b in zip(weights[:-1], biases[:-1], strict=False):
        c, r = (a_lo + a_hi) / 2, (a_hi - a_lo) / 2
        zc, zr = w @ c + b, np.abs(w) @ r
        pad = 1e-7 * (1 + np.abs(zc) + zr)
        out.append((zc - zr - pad, zc + zr + pad))
        a_lo, a_hi = np.maximum(out[-1][0], 0), np.maximum(out[-1][1], 0)
    return out


def _milp_range(weights, biases, lo, hi, objective, offset):
    """(min, max) over the box of ``objective @ net(x) + offset``, exactly (HiGHS)."""
    from scipy.optimize import Bounds, LinearConstraint, milp

    pre = _naive_preactivation_bounds(weights, biases, lo, hi)
    sizes = [w.shape[1] for w in weights]
    # variables: x, then per hidden layer (z, a, d)
    n_var = sizes[0] + sum(3 * w.shape[0] for w in weights[:-1])
    rows, lb, ub = [], [], []
    var_lo = np.full(n_var, -np.inf)
    var_hi = np.full(n_var, np.inf)
    integ = np.zeros(n_var)
    var_lo[: sizes[0]], var_hi[: sizes[0]] = lo, hi
    prev = np.arange(sizes[0])
    pos = sizes[0]
    for (w, b), (zl, zu) in zip(zip(weights[:-1], biases[:-1], strict=False), pre, strict=False):
        n = w.shape[0]
        z, a, d = (np.arange(pos + k * n, pos + (k + 1) * n) for k in range(3))
        pos += 3 * n
        var_lo[z], var_hi[z] = zl, zu
        var_lo[a], var_hi[a] = 0, np.maximum(zu, 0)
        var_lo[d], var_hi[d], integ[d] = 0, 1, 1
        for i in range(n):
            row = np.zeros(n_var)
            row[z[i]], row[prev] = 1.0, -w[i]
            rows.append(row), lb.append(b[i]), ub.append(b[i])  # z = W a + b
            row = np.zeros(n_var)
            row[a[i]], row[z[i]] = 1.0, -1.0
            rows.append(row), lb.append(0.0), ub.append(np.inf)  # a >= z
            row = np.zeros(n_var)
            row[a[i]], row[z[i]], row[d[i]] = 1.0, -1.0, -zl[i]
            rows.append(row), lb.append(-np.inf), ub.append(-zl[i])  # a <= z - l (1 - d)
            row = np.zeros(n_var)
            row[a[i]], row[d[i]] = 1.0, -max(zu[i], 0.0)
            rows.append(row), lb.append(-np.inf), ub.append(0.0)  # a <= u d
        prev = a
    cost = np.zeros(n_var)
    cost[prev] = objective @ weights[-1]
    const = objective @ biases[-1] + offset
    cons = LinearConstraint(np.array(rows), lb, ub) if rows else ()
    out = []
    for sign in (1.0, -1.0):
        res = milp(sign * cost, constraints=cons, integrality=integ, bounds=Bounds(var_lo, var_hi))
        assert res.success
        out.append(sign * res.fun + const)
    return out


@pytest.mark.parametrize("seed", range(6))
def test_the_exact_range_lies_inside_the_bounds(seed):
    rng = np.random.default_rng(1000 + seed)
    n_in = int(rng.integers(2, 5))
    sizes = [n_in, *[int(rng.integers(3, 8)) for _ in range(int(rng.integers(1, 3)))], 3]
    weights = [rng.normal(0, 1, (b, a)) for a, b in zip(sizes, sizes[1:], strict=False)]
    biases = [rng.normal(0, 0.3, b) for b in sizes[1:]]
    net = mlp_network(weights, biases, np.float64)
    weights = [layer.weight for layer in net.layers]
    biases = [layer.bias for layer in net.layers]
    coeffs = np.array([[1.0, -1.0, 0.0], [0.5, 0.0, -2.0]])
    consts = np.array([0.1, -0.3])
    lo = rng.uniform(-1, 0, (3, n_in))
    hi = lo + rng.uniform(0.05, 1.0, (3, n_in))
    tol = 1e-6
    for method in METHODS:
        res = Bounder(net, coeffs, consts, method).bound(lo, hi)
        for b in range(3):
            for i in range(2):
                low, high = _milp_range(weights, biases, lo[b], hi[b], coeffs[i], consts[i])
                assert res.lower[b, i] <= low + tol * (1 + abs(low))
                assert res.upper[b, i] >= high - tol * (1 + abs(high))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("seed", range(4))
def test_bounds_without_the_whole_network_interval_pass_stay_sound(seed, dtype):
    # measure mode's bounds (whole_interval=False): onnxruntime's values stay inside, and
    # the linear functions are the same as with the pass
    net, coeffs, consts, rng = _random_case(seed, dtype)
    lo, hi = _boxes(rng, net.n_inputs, 24, dtype)
    values = _onnx_atoms(net, coeffs, consts, _samples(rng, lo, hi, 40))
    bounder = Bounder(net, coeffs, consts)
    lean = bounder.bound(lo, hi, linear=True, whole_interval=False)
    full = bounder.bound(lo, hi, linear=True)
    assert np.all(values >= lean.lower[:, None, :]) and np.all(values <= lean.upper[:, None, :])
    assert np.all(lean.lower <= full.lower) and np.all(lean.upper >= full.upper)
    assert np.array_equal(lean.linear.lower_coef, full.linear.lower_coef)
