"""Weights that overflow are a clean M007 naming the node or layer, never 'a bug' (M005)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from ivspec.network import load_network
from ivspec.network.onnx_loader import ModelOverflowError
from tests.network.graphs import model_bytes, node


def _overflow(data: bytes) -> ModelOverflowError:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # and no RuntimeWarning on the way
        with pytest.raises(ModelOverflowError) as info:
            load_network(data)
    assert info.value.diagnostics[0].code == "M007"
    return info.value


def test_composed_float64_weights_beyond_the_range():
    nodes = [
        node("Mul", ["x", "s"], ["h"], name="scale"),
        node("MatMul", ["h", "W"], ["y"], name="dense"),
    ]
    inits = {"s": np.full(4, 1e200), "W": np.full((4, 3), 1e200)}
    err = _overflow(model_bytes(nodes, inits, ["batch", 4], ["batch", 3], dtype=np.float64))
    assert "'dense'" in str(err) and "(MatMul)" in str(err)


def test_float32_weights_near_the_maximum_overflow_in_onnxruntime():
    nodes = [
        node("MatMul", ["x", "W"], ["h"]),
        node("Relu", ["h"], ["r"]),
        node("MatMul", ["r", "V"], ["y"]),
    ]
    inits = {"W": np.full((4, 3), 3e38), "V": np.ones((3, 2))}
    err = _overflow(model_bytes(nodes, inits, ["batch", 4], ["batch", 2]))
    assert "layer 0 ('r')" in str(err) and "onnxruntime" in str(err)


def test_float32_composition_beyond_float32_overflows_in_onnxruntime():
    nodes = [node("Mul", ["x", "s"], ["h"]), node("MatMul", ["h", "W"], ["y"])]
    inits = {"s": np.full(4, 1e30), "W": np.full((4, 3), 1e30)}
    err = _overflow(model_bytes(nodes, inits, ["batch", 4], ["batch", 3]))
    assert "layer 0 ('y')" in str(err)


def test_deep_growth_loads_without_warnings():
    # |W| grows ~10x a layer: the products of |W| in the error bound overflow (an
    # infinite bound, sound), while the network's values die out: loads, silently
    rng = np.random.default_rng(0)
    nodes, inits, cur = [], {}, "x"
    for k in range(400):
        inits[f"W{k}"] = rng.normal(size=(4, 4)) * 3
        nodes += [node("MatMul", [cur, f"W{k}"], [f"h{k}"]), node("Relu", [f"h{k}"], [f"a{k}"])]
        cur = f"a{k}"
    nodes.append(node("MatMul", [cur, "V"], ["y"]))
    inits["V"] = np.ones((4, 1))
    data = model_bytes(nodes, inits, ["batch", 4], ["batch", 1], dtype=np.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        network = load_network(data)
    assert len(network.layers) == 401
