"""The rounding contract of every fused layer holds for onnxruntime's evaluation.

Checked against things that do not share the loader's code: exact rational
arithmetic for the real affine map, onnxruntime's own intermediate tensors,
and a propagation of the per-layer bounds written here from the contract.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import helper

from ivspec.network import load_network
from ivspec.network.check import check_against_onnxruntime
from ivspec.network.network import AffineLayer
from tests.conftest import require_shared
from tests.network.graphs import model_bytes, node

RNG = np.random.default_rng(11)


def exact_affine(layer: AffineLayer, a: np.ndarray) -> np.ndarray:
    """``weight @ a + bias`` for each row of ``a``, in exact rationals, rounded at the end."""
    w = [[Fraction(v) for v in row] for row in layer.weight.tolist()]
    b = [Fraction(v) for v in layer.bias.tolist()]
    out = []
    for row in a.tolist():
        r = [Fraction(v) for v in row]
        out.append(
            [
                float(sum((wi * ri for wi, ri in zip(wrow, r, strict=False)), bi))
                for wrow, bi in zip(w, b, strict=False)
            ]
        )
    return np.asarray(out)


def contract(layer: AffineLayer, a: np.ndarray) -> np.ndarray:
    """The contract's right-hand side, evaluated in float64 and inflated generously."""
    bound = layer.err_rel * (np.abs(a) @ layer.err_weight.T + layer.err_bias) + layer.err_abs
    return bound * (1 + 1e-9)


def propagated(layers, x: np.ndarray) -> np.ndarray:
    """Bound on |onnxruntime - forward| from the per-layer contracts (ReLU is 1-Lipschitz)."""
    a = np.asarray(x, dtype=np.float64)
    d = np.zeros_like(a)
    for layer in layers:
        w = np.abs(layer.weight)
        own = 1e-15 * layer.n_in * (np.abs(a) @ w.T + np.abs(layer.bias))  # forward's rounding
        d = (d @ w.T + contract(layer, np.abs(a) + d) + own) * (1 + 1e-9)
        a = a @ layer.weight.T + layer.bias
        if layer.relu:
            a = np.maximum(a, 0)
    return d


def run_with(data: bytes, x: np.ndarray, names: list[str]) -> list[np.ndarray]:
    model = onnx.load_model_from_string(data)
    elem = model.graph.input[0].type.tensor_type.elem_type
    for name in names:
        if name not in {o.name for o in model.graph.output}:
            model.graph.output.append(helper.make_tensor_value_info(name, elem, None))
    session = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    outs = session.run(names, {model.graph.input[0].name: x})
    return [np.asarray(o, dtype=np.float64).reshape(x.shape[0], -1) for o in outs]


def fused_chain(dtype, n: int = 16) -> bytes:
    """Sub, Div, Mul, MatMul, Add, Mul, Gemm(alpha, beta), BatchNorm, Relu, MatMul, Add, Div."""
    big = RNG.normal(size=(n, n)) * 50
    big[:, 1] = -big[:, 0] * (1 + 1e-6)  # near-cancelling columns
    inits = {
        "mean": RNG.normal(size=n) * 10,
        "std": RNG.uniform(0.1, 3, n),
        "s": RNG.normal(size=n),
        "W1": big,
        "b1": RNG.normal(size=n) * 100,
        "c": RNG.uniform(-2, 2, n),
        "W2": RNG.normal(size=(8, n)),
        "b2": RNG.normal(size=8),
        "bs": RNG.normal(size=8),
        "bb": RNG.normal(size=8),
        "bm": RNG.normal(size=8),
        "bv": RNG.uniform(0.01, 4, 8),
        "W3": RNG.normal(size=(8, 5)) * 3,
        "b3": RNG.normal(size=5),
        "d": RNG.uniform(0.2, 5, 5),
    }
    nodes = [
        node("Sub", ["x", "mean"], ["t0"]),
        node("Div", ["t0", "std"], ["t1"]),
        node("Mul", ["t1", "s"], ["t2"]),
        node("MatMul", ["t2", "W1"], ["t3"]),
        node("Add", ["t3", "b1"], ["t4"]),
        node("Mul", ["c", "t4"], ["t5"]),
        node("Gemm", ["t5", "W2", "b2"], ["t6"], alpha=0.3, beta=1.7, transB=1),
        node("BatchNormalization", ["t6", "bs", "bb", "bm", "bv"], ["t7"], epsilon=1e-4),
        node("Relu", ["t7"], ["a1"]),
        node("MatMul", ["a1", "W3"], ["t8"]),
        node("Add", ["t8", "b3"], ["t9"]),
        node("Div", ["t9", "d"], ["y"]),
    ]
    return model_bytes(nodes, inits, ["batch", n], ["batch", 5], dtype=dtype, opset=15)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_contract_of_fused_layers_on_onnxruntime_intermediates(dtype):
    data = fused_chain(dtype)
    net = load_network(data)
    assert len(net.layers) == 2  # eight ops fused into the first layer, three into the second
    x = (RNG.uniform(-1, 1, (300, 16)) * 10.0 ** RNG.integers(-3, 4, (300, 1))).astype(dtype)
    a1, y = run_with(data, x, ["a1", "y"])
    worst = 0.0
    for layer, a, out in ((net.layers[0], x.astype(np.float64), a1), (net.layers[1], a1, y)):
        exact = exact_affine(layer, a[:60])
        if layer.relu:
            exact = np.maximum(exact, 0)
        err = np.abs(out[:60] - exact)
        bound = contract(layer, a[:60]) + 1e-16 * np.abs(exact)  # + rounding of `exact`
        assert np.all(err <= bound), float(np.max(err / bound))
        worst = max(worst, float(np.max(err / bound)))
    assert worst > 1e-6  # the bound is not vacuous: rounding is visible against it


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_end_to_end_propagated_bound_on_fused_models(dtype):
    data = fused_chain(dtype)
    net = load_network(data)
    x = RNG.uniform(-1, 1, (500, 16)).astype(dtype).astype(np.float64)
    diff = np.abs(net.run_onnx(x) - net.forward(x))
    assert np.all(diff <= propagated(net.layers, x))


def test_end_to_end_propagated_bound_on_acasxu():
    path = require_shared("benchmarks", "acasxu", "onnx", "ACASXU_run2a_1_1_batch_2000.onnx")
    net = load_network(path)
    x = RNG.uniform(-0.5, 0.5, (200, 5)).astype(np.float32).astype(np.float64)
    diff = np.abs(net.run_onnx(x) - net.forward(x))
    assert np.all(diff <= propagated(net.layers, x))


def test_load_check_catches_a_slightly_wrong_network():
    from dataclasses import replace

    from ivspec.network import ModelMismatchError

    data = fused_chain(np.float32)
    net = load_network(data)
    first = net.layers[0]
    weight = first.weight.copy()
    weight[0, 2] *= 1 + 1e-2
    wrong = replace(net, layers=(replace(first, weight=weight), *net.layers[1:]))
    with pytest.raises(ModelMismatchError) as info:
        check_against_onnxruntime(wrong, "m.onnx", ("x", "a1", "y"))
    assert "disagrees with onnxruntime by" in str(info.value)
    assert info.value.difference > info.value.bound
