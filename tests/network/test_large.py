"""Wide models load in memory linear in their size; a model too large gets a clean M006."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from ivspec.network import load_network
from ivspec.network.onnx_loader import ModelTooLargeError
from tests.network.graphs import model_bytes, node


def _peak_bytes(data: bytes, **kwargs):
    """(the network, or the ModelTooLargeError it raised; peak bytes allocated on the way)."""
    tracemalloc.start()
    try:
        try:
            outcome = load_network(data, **kwargs)
        except ModelTooLargeError as exc:
            outcome = exc
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return outcome, peak


def test_wide_normalised_input_loads_in_linear_memory():
    # (x - m) / d on 4096 inputs, then a Gemm to 5: the old loader built 4096 x 4096
    # identity and composition matrices (~400 MB); linear is a few times 4096 x 5.
    n = 4096
    rng = np.random.default_rng(0)
    nodes = [
        node("Sub", ["x", "m"], ["s"]),
        node("Div", ["s", "d"], ["t"]),
        node("Gemm", ["t", "W", "b"], ["y"], transB=1),
    ]
    inits = {
        "m": rng.uniform(size=n),
        "d": rng.uniform(1, 2, size=n),
        "W": rng.normal(size=(5, n)),
        "b": np.zeros(5),
    }
    network, peak = _peak_bytes(model_bytes(nodes, inits, ["batch", n], ["batch", 5]))
    assert [(la.n_in, la.n_out) for la in network.layers] == [(n, 5)]
    assert peak < 60 * n * 5 * 8, peak  # 60 copies of the weight matrix, not n x n


def test_image_shaped_input_through_every_relabelling_op():
    # [1, 3, 32, 32] -> BatchNorm -> Mul -> Identity -> Reshape -> Squeeze -> Unsqueeze
    # -> Flatten -> Gemm: every op on the 3,072 inputs keeps one scaled copy per element
    c, h = 3, 32
    n = c * h * h
    rng = np.random.default_rng(1)
    inits = {
        "sc": rng.uniform(0.5, 2, c),
        "bb": rng.normal(size=c),
        "mu": rng.normal(size=c),
        "var": rng.uniform(0.5, 2, c),
        "k": np.float32(0.5),
        "shape": np.array([1, 1, n], np.int64),
        "axes": np.array([0], np.int64),
        "W": rng.normal(size=(n, 4)) * 0.02,
        "b": rng.normal(size=4),
    }
    nodes = [
        node("BatchNormalization", ["x", "sc", "bb", "mu", "var"], ["bn"]),
        node("Mul", ["bn", "k"], ["m"]),
        node("Identity", ["m"], ["i"]),
        node("Reshape", ["i", "shape"], ["r"]),
        node("Squeeze", ["r", "axes"], ["s"]),
        node("Unsqueeze", ["s", "axes"], ["u"]),
        node("Flatten", ["u"], ["f"], axis=2),
        node("Gemm", ["f", "W", "b"], ["y"]),
    ]
    data = model_bytes(nodes, inits, [1, c, h, h], [1, 4])
    network, peak = _peak_bytes(data)
    assert network.n_inputs == n and network.n_outputs == 4 and len(network.layers) == 1
    assert peak < 60 * n * 4 * 8, peak


def test_composition_that_would_grow_is_split_into_layers():
    # 64 -> 2 -> 64 without a ReLU between: composed, 64 x 64 > both weights (128 each);
    # the loader keeps two layers (the load-time check validates the split).
    rng = np.random.default_rng(2)
    nodes = [
        node("Gemm", ["x", "A", "a"], ["h"], transB=1),
        node("MatMul", ["h", "B"], ["z"]),
        node("Relu", ["z"], ["r"]),
        node("Gemm", ["r", "C", "c"], ["y"], transB=1),
    ]
    inits = {
        "A": rng.normal(size=(2, 64)),
        "a": rng.normal(size=2),
        "B": rng.normal(size=(2, 64)),
        "C": rng.normal(size=(3, 64)),
        "c": np.zeros(3),
    }
    network = load_network(model_bytes(nodes, inits, ["batch", 64], ["batch", 3]))
    shapes = [(la.n_in, la.n_out, la.relu) for la in network.layers]
    assert shapes == [(64, 2, False), (2, 64, True), (64, 3, False)]
    x = rng.uniform(-1, 1, size=(5, 64)).astype(np.float32)
    assert np.allclose(network.forward(x), network.run_onnx(x), rtol=1e-4, atol=1e-4)


def test_composition_that_does_not_grow_is_fused():
    rng = np.random.default_rng(3)
    nodes = [node("MatMul", ["x", "A"], ["h"]), node("MatMul", ["h", "B"], ["y"])]
    inits = {"A": rng.normal(size=(4, 16)), "B": rng.normal(size=(16, 3))}
    network = load_network(model_bytes(nodes, inits, ["batch", 4], ["batch", 3]))
    assert [(la.n_in, la.n_out) for la in network.layers] == [(4, 3)]


def test_model_too_large_for_the_engine_is_m006_with_the_numbers():
    # y = 2 x on 20,000 inputs is a 20,000 x 20,000 diagonal layer as the engine holds it
    n = 20_000
    data = model_bytes(
        [node("Mul", ["x", "k"], ["y"])], {"k": np.float32(2.0)}, ["batch", n], ["batch", n]
    )
    err, peak = _peak_bytes(data)
    assert isinstance(err, ModelTooLargeError)
    assert err.diagnostics[0].code == "M006"
    assert err.needed == n * n and err.limit == 2**27
    assert "400,000,000" in str(err) and "134,217,728" in str(err)
    assert peak < 50 * n * 8  # refused before anything quadratic is allocated


def test_max_weights_is_a_parameter():
    w = np.ones((8, 8), np.float32)
    data = model_bytes([node("MatMul", ["x", "W"], ["y"])], {"W": w}, ["batch", 8], ["batch", 8])
    with pytest.raises(ModelTooLargeError) as info:
        load_network(data, max_weights=63)
    assert "64 weights" in str(info.value) and "limit of 63" in str(info.value)
    assert load_network(data, max_weights=64).n_inputs == 8


def test_huge_declared_input_is_m006_before_anything_is_allocated():
    # a 10**9-element input and a scalar Mul: nothing in the file is large
    data = model_bytes(
        [node("Mul", ["x", "k"], ["y"])], {"k": np.float32(2.0)}, [1, 10**9], [1, 10**9]
    )
    err, peak = _peak_bytes(data)
    assert isinstance(err, ModelTooLargeError)
    assert "the input 'x' has 1,000,000,000 elements" in str(err)
    assert peak < 2**24


def test_broadcast_to_a_huge_tensor_is_m006():
    # x [1, 40000] + c [40000, 1] broadcasts to 1.6e9 elements
    data = model_bytes(
        [node("Add", ["x", "c"], ["y"], name="wide")],
        {"c": np.zeros((40000, 1))},
        [1, 40000],
        [40000, 40000],
    )
    with pytest.raises(ModelTooLargeError) as info:
        load_network(data)
    assert "node 'wide' (Add) makes a tensor of 1,600,000,000 elements" in str(info.value)
