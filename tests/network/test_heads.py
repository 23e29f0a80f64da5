"""A final Softmax or LogSoftmax: loaded as a head on the logits, refused anywhere else; and
onnxruntime's Softmax and LogSoftmax within what the bounds assume of them."""

from __future__ import annotations

import numpy as np
import onnxruntime as ort
import pytest
from onnx import helper

from ivspec.network import UnsupportedModelError, load_network
from ivspec.network.check import error_bound
from ivspec.network.network import SOFTMAX_ABS, softmax_error
from tests.network.graphs import model_bytes, node

RNG = np.random.default_rng(5)
W = RNG.normal(0, 1.0, (4, 6))
W2 = RNG.normal(0, 1.0, (6, 3))


def _model(head_nodes, opset=13, out=("batch", 3), dtype=np.float32, in_shape=("batch", 4)):
    nodes = [
        node("MatMul", ["x", "W"], ["h"]),
        node("Tanh", ["h"], ["a"]),
        node("MatMul", ["a", "W2"], ["z"]),
        *head_nodes,
    ]
    return model_bytes(nodes, {"W": W, "W2": W2}, list(in_shape), list(out), opset, dtype)


@pytest.mark.parametrize("head", ["Softmax", "LogSoftmax"])
@pytest.mark.parametrize("opset, axis", [(11, None), (11, 1), (13, None), (13, -1), (13, 1)])
def test_a_final_head_loads_on_the_logits(head, opset, axis):
    attrs = {} if axis is None else {"axis": axis}
    net = load_network(_model([node(head, ["z"], ["y"], **attrs)], opset))
    assert net.head == head and len(net.layers) == 2 and net.n_outputs == 3
    x = np.random.default_rng(1).uniform(-3, 3, (100, 4)).astype(np.float32).astype(np.float64)
    y = net.run_onnx(x)
    assert np.all(np.abs(y - net.forward(x)) <= error_bound(net, x))
    if head == "Softmax":
        np.testing.assert_allclose(y.sum(axis=1), 1.0, rtol=1e-5)
    assert np.array_equal(np.argmax(y, axis=1), np.argmax(net.logits(x), axis=1))


def test_a_head_straight_after_an_activation():
    nodes = [node("MatMul", ["x", "W"], ["h"]), node("Relu", ["h"], ["a"])]
    nodes.append(node("Softmax", ["a"], ["y"]))
    net = load_network(model_bytes(nodes, {"W": W}, ["batch", 4], ["batch", 6]))
    assert net.head == "Softmax" and len(net.layers) == 1 and net.layers[0].relu


@pytest.mark.parametrize(
    "head_nodes, why",
    [
        ([node("Softmax", ["z"], ["s"]), node("Identity", ["s"], ["y"])], "last op"),
        ([node("Softmax", ["z"], ["s"]), node("Softmax", ["s"], ["y"])], "last op"),
        ([node("Softmax", ["z"], ["y"], axis=0)], "does not run over every value"),
        ([node("Softmax", ["z"], ["y"], axis=5)], "out of range"),
    ],
)
def test_a_head_elsewhere_is_refused(head_nodes, why):
    with pytest.raises(UnsupportedModelError, match=why):
        load_network(_model(head_nodes))


def test_a_head_over_part_of_a_row_is_refused():
    nodes = [
        node("MatMul", ["x", "W"], ["h"]),
        node("Reshape", ["h", "shape"], ["r"]),
        node("Softmax", ["r"], ["y"], axis=2),
    ]
    inits = {"W": W, "shape": np.array([1, 2, 3], dtype=np.int64)}
    with pytest.raises(UnsupportedModelError, match="does not run over every value"):
        load_network(model_bytes(nodes, inits, [1, 4], [1, 2, 3]))


def test_a_float64_head_is_refused():
    with pytest.raises(UnsupportedModelError, match="float64 Softmax"):
        load_network(_model([node("Softmax", ["z"], ["y"])], opset=13, dtype=np.float64))


def _session(op: str, n: int):
    graph = helper.make_graph(
        [helper.make_node(op, ["x"], ["y"], axis=-1)],
        "g",
        [helper.make_tensor_value_info("x", 1, [None, n])],
        [helper.make_tensor_value_info("y", 1, [None, n])],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    return ort.InferenceSession(model.SerializeToString(), options)


def _rows(rng, n: int, count: int) -> np.ndarray:
    """Rows of every scale, ties, one far above the rest, saturated and underflowing ones."""
    scale = 10.0 ** rng.uniform(-4, 2, (count, 1))
    x = rng.normal(size=(count, n)) * scale
    x[: count // 8, 1:] = x[: count // 8, :1]  # ties
    x[count // 8 : count // 4, 0] += 120.0  # the others underflow
    return x.astype(np.float32)


@pytest.mark.parametrize("n", [2, 3, 5, 12, 33])
def test_onnxruntime_softmax_is_within_the_assumed_error(n):
    """``softmax_error``: each output within ``rho s + eta`` of the exact softmax ``s`` of
    ``t = fl(y - max)``; found 4 times below it. LogSoftmax: ``fl(t_i - L)`` with one ``L``
    within ``log n + 2^-10`` of 0 and within ``rho (1 + L)`` of ``log sum e^t``."""
    rho = softmax_error(n) / 4
    rng = np.random.default_rng(n)
    x = _rows(rng, n, 200_000)
    t = (x - x.max(axis=1, keepdims=True)).astype(np.float32).astype(np.float64)
    e = np.exp(t)
    exact = e / e.sum(axis=1, keepdims=True)
    p = _session("Softmax", n).run(None, {"x": x})[0].astype(np.float64)
    assert np.all(np.abs(p - exact) <= rho * exact + SOFTMAX_ABS)
    out = _session("LogSoftmax", n).run(None, {"x": x})[0].astype(np.float64)
    log_sum = np.log(e.sum(axis=1, keepdims=True))
    big = t[:, :1] - out[:, :1]  # L as computed, from the first column (exact up to u |out|)
    assert np.all(np.abs(big) <= np.log(n) + 2.0**-10)
    assert np.all(np.abs(big - log_sum) <= rho * (1 + log_sum) + 2**-23 * np.abs(out[:, :1]))
    assert np.all(
        np.abs(out - (t - log_sum)) <= 2**-23 * (np.abs(t) + log_sum) + rho * (1 + log_sum)
    )
