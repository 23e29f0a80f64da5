"""Soundness of both bounders on networks with the activations other than ReLU.

Against what shares no code with the engine: onnxruntime on dense samples and the corners
of random boxes of random networks, each activation at a few widths and both precisions
(float32 only where onnxruntime has no float64 kernel); zero-width boxes with large
weights, where onnxruntime's rounding and its approximate functions are visible; the
linear functions at the samples; and whole checks: a VERIFIED property is never violated
by 10^6 points through onnxruntime, a VIOLATED one's counterexample replays.
"""

from __future__ import annotations

import numpy as np
import pytest

import ivspec
from ivspec.engine import bounds
from ivspec.engine.bounds import Bounder
from ivspec.network import mlp_network
from ivspec.network.network import Activation
from tests.engine import test_bounds as tb

ACTIVATIONS = {
    "tanh": Activation("tanh"),
    "sigmoid": Activation("sigmoid"),
    "leaky": Activation("leaky_relu", alpha=0.01),
    "leaky3": Activation("leaky_relu", alpha=3.0),
    "relu6": Activation("clip", low=0.0, high=6.0),
    "hardtanh": Activation("clip", low=-1.0, high=1.0),
    "hard_sigmoid": Activation("hard_sigmoid", alpha=0.2, beta=0.5),
    "softplus": Activation("softplus"),
    "elu": Activation("elu", alpha=1.0),
    "selu_alpha": Activation("elu", alpha=float(np.float32(1.6732632))),  # a concave kink
}
WIDTHS = {"narrow": [4], "two": [8, 8], "wide": [32, 16], "odd": [7, 5]}
"""Hidden widths; "odd" (for Softplus and Elu) leaves onnxruntime calls whose last elements
are not a packet of 4, which Eigen computes with libm's functions instead."""
EIGEN = ("softplus", "elu", "selu_alpha")
METHODS = ("interval", "symbolic")


def _dtypes(name):
    # onnxruntime has no float64 HardSigmoid, Softplus or Elu
    float32_only = ACTIVATIONS[name].kind in ("hard_sigmoid", "softplus", "elu")
    return [np.float32] if float32_only else [np.float32, np.float64]


def _net(name, hidden, dtype, seed, weight_scale=1.0):
    rng = np.random.default_rng(seed)
    n_in, n_out = int(rng.integers(2, 6)), 3
    sizes = [n_in, *hidden, n_out]
    weights = [
        rng.normal(0, weight_scale * 1.5 / np.sqrt(a), (b, a))
        for a, b in zip(sizes, sizes[1:], strict=False)
    ]
    biases = [rng.normal(0, 0.5 * weight_scale, b) for b in sizes[1:]]
    net = mlp_network(weights, biases, dtype, ACTIVATIONS[name])
    coeffs = rng.integers(-2, 3, (3, n_out)).astype(np.float64)
    return net, coeffs, rng.normal(0, 0.5, 3), rng


CASES = [
    (a, w, d) for a in ACTIVATIONS for w in WIDTHS for d in _dtypes(a) if w != "odd" or a in EIGEN
]


@pytest.mark.parametrize(
    "name, width, dtype", CASES, ids=[f"{a}-{w}-{np.dtype(d).name}" for a, w, d in CASES]
)
def test_onnx_samples_lie_inside_both_bounds(name, width, dtype):
    net, coeffs, consts, rng = _net(name, WIDTHS[width], dtype, seed=len(name) + len(width))
    lo, hi = tb._boxes(rng, net.n_inputs, 16, dtype)
    lo[:4] *= 3.0  # some boxes far into the saturated parts
    hi[:4] *= 3.0
    x = tb._samples(rng, lo, hi, 60)
    values = tb._onnx_atoms(net, coeffs, consts, x)
    results = {}
    for method in METHODS:
        res = Bounder(net, coeffs, consts, method).bound(lo, hi, linear=True)
        assert np.all(np.isfinite(res.lower)) and np.all(np.isfinite(res.upper))
        assert np.all(values >= res.lower[:, None, :]), method
        assert np.all(values <= res.upper[:, None, :]), method
        results[method] = res
    if width == "odd":  # one row per call: each layer's last elements take libm's path
        rows = x[:1].reshape(-1, net.n_inputs).astype(net.dtype)
        alone = np.stack([net.run_onnx(row[None])[0] for row in rows]) @ coeffs.T + consts
        for res in results.values():
            assert np.all(alone >= res.lower[0]) and np.all(alone <= res.upper[0])
    sym, itv = results["symbolic"], results["interval"]
    assert np.all(sym.lower >= itv.lower) and np.all(sym.upper <= itv.upper)
    # the linear functions hold at the samples (float64, with a margin for their evaluation)
    fn = sym.linear
    low = np.einsum("bsn,bmn->bsm", x, fn.lower_coef) + fn.lower_const[:, None, :]
    up = np.einsum("bsn,bmn->bsm", x, fn.upper_coef) + fn.upper_const[:, None, :]
    slack = 1e-12 * (1 + np.abs(low) + np.abs(up))
    assert np.all(values >= low - slack) and np.all(values <= up + slack)
    # children bounded with the parent's hidden bounds stay sound
    bounder = Bounder(net, coeffs, consts)
    dims = np.argmax(hi - lo, axis=1)
    clo, chi = tb.bs.split(lo, hi, dims)
    prior = tuple(np.repeat(h, 2, axis=0) for h in sym.hidden)
    kids = bounder.bound(clo, chi, prior=prior)
    kid_values = tb._onnx_atoms(net, coeffs, consts, tb._samples(rng, clo, chi, 30))
    assert np.all(kid_values >= kids.lower[:, None, :])
    assert np.all(kid_values <= kids.upper[:, None, :])


@pytest.mark.parametrize("name", list(ACTIVATIONS))
def test_zero_width_boxes_hold_onnxruntimes_value(name):
    """Large weights make onnxruntime's rounding (and its approximate functions) visible."""
    for dtype in _dtypes(name):
        net, coeffs, consts, rng = _net(name, [12, 12], dtype, seed=5, weight_scale=30.0)
        x = rng.uniform(-3, 3, (32, net.n_inputs)).astype(dtype).astype(np.float64)
        value = tb._onnx_atoms(net, coeffs, consts, x[:, None, :])[:, 0, :]
        for method in METHODS:
            res = Bounder(net, coeffs, consts, method).bound(x, x)
            assert np.all(res.lower <= value) and np.all(value <= res.upper), method
            scale = 1.0 + tb._magnitude(net, coeffs, consts, x)
            tol = 1e-4 if dtype == np.float32 else 1e-9
            assert np.all(res.upper - res.lower <= tol * scale), method


@pytest.mark.parametrize("name", ["tanh", "relu6", "softplus", "selu_alpha"])
def test_fused_and_reference_paths_agree(name):
    net, coeffs, _, rng = _net(name, [24, 24], np.float32, seed=9)
    layers = bounds.engine_layers(net, coeffs, np.zeros(3))
    lo = rng.uniform(-1, 1, (40, net.n_inputs))
    hi = lo + rng.uniform(0, 0.3, lo.shape)
    fast = bounds.symbolic_bounds(layers, lo, hi, fused=True)
    slow = bounds.symbolic_bounds(layers, lo, hi, fused=False)
    for f, s in zip(fast, slow, strict=True):
        np.testing.assert_allclose(f, s, rtol=1e-10, atol=1e-10)
    # one combined margin (§8) through the same relaxations holds at the samples
    values = tb._onnx_atoms(net, coeffs, np.zeros(3), tb._samples(rng, lo, hi, 40))
    w = rng.dirichlet(np.ones(3), 40)
    res = Bounder(net, coeffs, np.zeros(3)).bound_margin(lo, hi, w)
    combined = np.einsum("bsm,bm->bs", values, w)
    assert np.all(combined >= res.lower) and np.all(combined <= res.upper)


SPEC = """
inputs x[2] in [-1, 1]
outputs y[3]
property near: x0 in [-1, 1] and x1 in [-1, 1] => y0 - y1 < {top}
property below: x0 in [-1, 1] and x1 in [-1, 1] => y0 - y1 < {low}
"""


@pytest.mark.parametrize("name", list(ACTIVATIONS))
def test_verified_is_never_violated_and_violated_replays(name):
    """One net per activation: a property proven close to the sampled maximum is never
    violated by 10^6 points through onnxruntime; one below it is VIOLATED with a
    counterexample that replays."""
    rng = np.random.default_rng(21)
    weights = [
        rng.normal(0, 1.2, (12, 2)),
        rng.normal(0, 0.5, (12, 12)),
        rng.normal(0, 0.5, (3, 12)),
    ]
    biases = [rng.normal(0, 0.3, 12), rng.normal(0, 0.3, 12), rng.normal(0, 0.3, 3)]
    net = mlp_network(weights, biases, np.float32, ACTIVATIONS[name])
    x = rng.uniform(-1, 1, (20_000, 2)).astype(np.float32).astype(np.float64)
    y = net.run_onnx(x)
    d = y[:, 0] - y[:, 1]
    spread = float(d.max() - d.min())
    top, low = float(d.max()) + 0.1 * spread, float(d.max()) - 0.1 * spread
    report = ivspec.check(net, ivspec.parse_spec(SPEC.format(top=top, low=low)), timeout=30)
    near, below = report.properties
    assert near.verdict is ivspec.Verdict.VERIFIED, near.verdict
    x = rng.uniform(-1, 1, (1_000_000, 2)).astype(np.float32).astype(np.float64)
    y = net.run_onnx(x)
    assert np.all(y[:, 0] - y[:, 1] < top)
    assert below.verdict is ivspec.Verdict.VIOLATED and below.counterexamples
    for cex in below.counterexamples:
        point = np.asarray(cex.input, dtype=np.float64)[None]
        replay = net.run_onnx(point)[0]
        assert not replay[0] - replay[1] < low and np.array_equal(replay, cex.output)
