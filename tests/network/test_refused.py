"""Every refused model raises a typed ModelError naming what is wrong; never a wrong network."""

from __future__ import annotations

import numpy as np
import pytest
from onnx import helper

from ivspec.errors import ModelError
from ivspec.network import SUPPORTED_OPS, UnsupportedModelError, load_network
from tests.network.graphs import model_bytes, node

W = np.arange(12, dtype=np.float32).reshape(4, 3) / 10


def refused(data: bytes) -> UnsupportedModelError:
    with pytest.raises(UnsupportedModelError) as info:
        load_network(data)
    return info.value


def test_unsupported_op_names_op_node_and_supported_list():
    nodes = [node("MatMul", ["x", "W"], ["h"]), node("Erf", ["h"], ["y"], name="squash")]
    err = refused(model_bytes(nodes, {"W": W}, ["batch", 4], ["batch", 3]))
    assert err.op == "Erf" and err.node == "squash"
    text = err.render()
    assert "'Erf'" in text and "'squash'" in text
    assert all(op in text for op in SUPPORTED_OPS)


@pytest.mark.parametrize("op", ["Selu", "Celu", "HardSwish"])
def test_activations_without_an_error_bound_are_refused_saying_why(op):
    nodes = [node("MatMul", ["x", "W"], ["h"]), node(op, ["h"], ["y"], name="act")]
    err = refused(model_bytes(nodes, {"W": W}, ["batch", 4], ["batch", 3], opset=14))
    assert err.op == op and err.node == "act"
    assert f"unsupported op '{op}'" in str(err)
    assert "not established" in str(err) or "not modelled" in str(err)


def test_two_inputs():
    extra = helper.make_tensor_value_info("x2", 1, ["batch", 4])
    nodes = [node("Add", ["x", "x2"], ["s"]), node("MatMul", ["s", "W"], ["y"])]
    err = refused(model_bytes(nodes, {"W": W}, ["batch", 4], ["batch", 3], extra_inputs=[extra]))
    assert "2 inputs" in str(err) and "'x2'" in str(err)


def test_two_outputs():
    extra = helper.make_tensor_value_info("h", 1, ["batch", 3])
    nodes = [node("MatMul", ["x", "W"], ["h"]), node("Relu", ["h"], ["y"])]
    err = refused(model_bytes(nodes, {"W": W}, ["batch", 4], ["batch", 3], extra_outputs=[extra]))
    assert "2 outputs" in str(err)


@pytest.mark.parametrize("op", ["MatMul", "Mul", "Add"])
def test_non_constant_weight(op):
    nodes = [node(op, ["x", "x"], ["y"], name="selfmul")]
    err = refused(model_bytes(nodes, {}, [4, 4], [4, 4]))
    assert err.op == op and err.node == "selfmul"
    assert "depend on the network input" in str(err)


def test_gemm_weight_from_the_input():
    nodes = [node("Gemm", ["W", "x"], ["y"], name="g")]
    err = refused(model_bytes(nodes, {"W": W.T}, [4, 3], [3, 3]))
    assert err.op == "Gemm" and err.node == "g" and "B input" in str(err)


def test_division_by_the_input():
    nodes = [node("Div", ["one", "x"], ["y"], name="inv")]
    err = refused(model_bytes(nodes, {"one": np.ones(4)}, ["batch", 4], ["batch", 4]))
    assert err.node == "inv" and "divides by" in str(err)


def test_branching_graph():
    nodes = [
        node("MatMul", ["x", "W"], ["h"]),
        node("Relu", ["h"], ["a"]),
        node("Add", ["a", "B"], ["s"]),
        node("Sub", ["h", "B"], ["y"], name="skip"),
    ]
    err = refused(model_bytes(nodes, {"W": W, "B": np.ones(3)}, ["batch", 4], ["batch", 3]))
    assert "branches" in str(err) and err.node == "skip"


def test_dropout_mask_used():
    nodes = [
        node("MatMul", ["x", "W"], ["h"]),
        node("Dropout", ["h"], ["d", "mask"], name="dr"),
        node("Mul", ["d", "mask"], ["y"]),
    ]
    err = refused(model_bytes(nodes, {"W": W}, ["batch", 4], ["batch", 3]))
    assert err.node == "dr" and "mask" in str(err)


@pytest.mark.parametrize("elem,name", [(10, "FLOAT16"), (7, "INT64")])
def test_non_float_types(elem, name):
    nodes = [node("Identity", ["x"], ["y"])]
    err = refused(model_bytes(nodes, {}, ["batch", 4], ["batch", 4], elem=elem))
    assert name in str(err)


@pytest.mark.parametrize("opset", [7, 22])
def test_opset_out_of_range(opset):
    nodes = [node("MatMul", ["x", "W"], ["y"])]
    err = refused(model_bytes(nodes, {"W": W}, ["batch", 4], ["batch", 3], opset=opset))
    assert f"opset {opset}" in str(err)


def test_weight_of_another_precision():
    from onnx import numpy_helper

    nodes = [
        helper.make_node(
            "Constant",
            [],
            ["W"],
            name="w64",
            value=numpy_helper.from_array(W.astype(np.float64), "W"),
        ),
        node("MatMul", ["x", "W"], ["y"], name="mm"),
    ]
    err = refused(model_bytes(nodes, {}, ["batch", 4], ["batch", 3]))
    assert err.node == "mm" and "float64" in str(err)


def test_garbage_bytes():
    with pytest.raises(ModelError) as info:
        load_network(b"\x00\xffthis is not a model" * 10)
    assert "not an ONNX model" in str(info.value)
    assert not isinstance(info.value, UnsupportedModelError)


def test_missing_file(tmp_path):
    path = tmp_path / "nope.onnx"
    with pytest.raises(ModelError) as info:
        load_network(path)
    assert str(path) in str(info.value) and "no such file" in str(info.value)


def test_text_file_is_not_a_model(tmp_path):
    path = tmp_path / "props.onnx"
    path.write_text("property p: x0 in [0, 1] => y0 > 0\n")
    with pytest.raises(ModelError) as info:
        load_network(path)
    assert str(path) in str(info.value)


def test_directory(tmp_path):
    with pytest.raises(ModelError) as info:
        load_network(tmp_path)
    assert str(tmp_path) in str(info.value)


def test_subnormal_weights_are_refused():
    tiny = W.copy()
    tiny[0, 0] = np.float32(1e-40)  # subnormal in float32
    nodes = [node("MatMul", ["x", "W"], ["y"], name="mm")]
    err = refused(model_bytes(nodes, {"W": tiny}, ["batch", 4], ["batch", 3]))
    assert err.node == "mm" and "subnormal" in str(err)


@pytest.mark.parametrize("op", ["Conv", "LSTM", "GRU", "RNN", "Attention", "Einsum"])
def test_convolutional_recurrent_and_attention_models_are_refused_naming_the_op(op):
    domain = "com.microsoft" if op == "Attention" else ""
    nodes = [helper.make_node(op, ["x", "W"], ["y"], name="layer", domain=domain)]
    err = refused(model_bytes(nodes, {"W": W}, ["batch", 4], ["batch", 3]))
    shown = f"{domain}.{op}" if domain else op
    assert err.node == "layer" and f"unsupported op '{shown}'" in str(err)
