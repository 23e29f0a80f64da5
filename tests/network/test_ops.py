"""Each supported op form, built with onnx.helper, loads and matches onnxruntime."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.network import load_network
from tests.network.graphs import const_node, model_bytes, node

RNG = np.random.default_rng(7)
W1 = RNG.normal(size=(4, 6))  # MatMul layout (in, out)
B1 = RNG.normal(size=6)
W2 = RNG.normal(size=(6, 3))
B2 = RNG.normal(size=3)


def agree(data: bytes, n_in: int, dtype=np.float32, rows: int = 16):
    net = load_network(data)
    x = RNG.uniform(-2, 2, size=(rows, n_in)).astype(dtype).astype(np.float64)
    y_ort, y = net.run_onnx(x), net.forward(x)
    tol = 1e-4 if np.dtype(dtype) == np.float32 else 1e-12
    np.testing.assert_allclose(y, y_ort, rtol=tol, atol=tol)
    return net


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_matmul_add_relu_fuses_into_dense_layers(dtype):
    nodes = [
        node("MatMul", ["x", "W1"], ["h"]),
        node("Add", ["h", "B1"], ["z"]),
        node("Relu", ["z"], ["a"]),
        node("MatMul", ["a", "W2"], ["h2"]),
        node("Add", ["h2", "B2"], ["y"]),
    ]
    data = model_bytes(
        nodes, {"W1": W1, "B1": B1, "W2": W2, "B2": B2}, ["batch", 4], ["batch", 3], dtype=dtype
    )
    net = agree(data, 4, dtype)
    assert [layer.relu for layer in net.layers] == [True, False]
    assert net.dtype == np.dtype(dtype)
    assert net.input_shape == (None, 4) and net.output_shape == (None, 3)
    assert net.ops == ("Add", "MatMul", "Relu")
    np.testing.assert_array_equal(net.layers[0].weight, W1.astype(dtype).T)


@pytest.mark.parametrize("alpha,beta,trans_b", [(1.0, 1.0, 1), (0.5, 2.0, 0), (-1.5, 0.25, 1)])
def test_gemm_alpha_beta_trans_b(alpha, beta, trans_b):
    w = W1.T if trans_b else W1
    nodes = [node("Gemm", ["x", "W", "B"], ["y"], alpha=alpha, beta=beta, transB=trans_b)]
    net = agree(model_bytes(nodes, {"W": w, "B": B1}, [1, 4], [1, 6]), 4)
    assert len(net.layers) == 1
    np.testing.assert_allclose(net.layers[0].weight, alpha * W1.astype(np.float32).T)


def test_gemm_trans_a_on_a_column_input():
    # x is a column [4, 1]; A^T is the row the weight multiplies
    nodes = [node("Gemm", ["x", "W", "B"], ["y"], transA=1)]
    net = agree(model_bytes(nodes, {"W": W1, "B": B1}, [4, 1], [1, 6]), 4)
    assert net.input_shape == (4, 1) and net.n_inputs == 4 and net.n_outputs == 6


def test_gemm_without_bias_opset_13():
    nodes = [node("Gemm", ["x", "W"], ["y"], transB=1)]
    agree(model_bytes(nodes, {"W": W1.T}, ["n", 4], ["n", 6], opset=13), 4)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_normalisation_mul_div_sub_fuse_into_one_layer(dtype):
    mean, std, scale = RNG.normal(size=4), RNG.uniform(0.5, 2, size=4), RNG.normal(size=6)
    nodes = [
        node("Sub", ["x", "mean"], ["c"]),
        node("Div", ["c", "std"], ["n"]),
        node("MatMul", ["n", "W1"], ["h"]),
        node("Mul", ["h", "scale"], ["m"]),
        node("Sub", ["offset", "m"], ["y"]),
    ]  # constant - tensor
    inits = {"mean": mean, "std": std, "W1": W1, "scale": scale, "offset": B1}
    net = agree(model_bytes(nodes, inits, ["batch", 4], ["batch", 6], dtype=dtype), 4, dtype)
    assert len(net.layers) == 1 and not net.layers[0].relu
    assert net.ops == ("Div", "MatMul", "Mul", "Sub")


def test_matmul_with_constant_on_the_left():
    nodes = [node("MatMul", ["W", "x"], ["y"])]
    net = agree(model_bytes(nodes, {"W": W1.T}, [4, 1], [6, 1]), 4)
    np.testing.assert_array_equal(net.layers[0].weight, W1.T.astype(np.float32))


def test_matmul_with_a_vector_weight_gives_one_output():
    nodes = [node("MatMul", ["x", "w"], ["y"])]
    net = agree(model_bytes(nodes, {"w": W2[:, 0]}, ["batch", 6], ["batch"]), 6)
    assert net.n_outputs == 1


@pytest.mark.parametrize("opset", [8, 21])
def test_shape_ops_and_constants(opset):
    # [1, 4, 1] -> Squeeze -> [1, 4]?  via Reshape, Unsqueeze, Identity, Dropout, Constant
    axes = {"axes": [2]} if opset < 13 else {}
    axes_in = [] if opset < 13 else ["ax2"]
    nodes = [
        const_node("W", W1),
        node("Squeeze", ["x", *axes_in], ["s"], **axes),  # [1, 4]
        node(
            "Unsqueeze",
            ["s", *(["ax0"] if opset >= 13 else [])],
            ["u"],
            **({"axes": [0]} if opset < 13 else {}),
        ),  # [1, 1, 4]
        node("Reshape", ["u", "shape"], ["r"]),  # [1, 4]
        node("Identity", ["r"], ["i"]),
        node("MatMul", ["i", "W"], ["h"]),
        node("Dropout", ["h"], ["d"]),
        node("Add", ["d", "B1"], ["z"]),
        node("Relu", ["z"], ["a"]),
        node("Flatten", ["a"], ["f"], axis=1),
        node("Gemm", ["f", "W2t", "B2"], ["y"], transB=1),
    ]
    inits = {
        "B1": B1,
        "W2t": W2.T,
        "B2": B2,
        "shape": np.array([1, -1], dtype=np.int64),
        "ax2": np.array([2], dtype=np.int64),
        "ax0": np.array([0], dtype=np.int64),
    }
    net = agree(model_bytes(nodes, inits, [1, 4, 1], [1, 3], opset=opset), 4)
    assert net.opset == opset and len(net.layers) == 2
    assert "Constant" in net.ops and "Dropout" in net.ops


def test_extra_unit_dimensions_like_acasxu_and_mnist():
    nodes = [node("Flatten", ["x"], ["f"]), node("MatMul", ["f", "W"], ["y"])]
    w = RNG.normal(size=(12, 2))
    net = agree(model_bytes(nodes, {"W": w}, [1, 12, 1], [1, 2]), 12)
    assert net.input_shape == (1, 12, 1) and net.n_inputs == 12


def test_batchnorm_folds_before_and_after_relu():
    c = 6
    bn = {
        f"{k}{i}": v
        for i in (0, 1)
        for k, v in (
            ("s", RNG.normal(size=c if i else 4)),
            ("b", RNG.normal(size=c if i else 4)),
            ("m", RNG.normal(size=c if i else 4)),
            ("v", RNG.uniform(0.2, 3, size=c if i else 4)),
        )
    }
    nodes = [
        node("BatchNormalization", ["x", "s0", "b0", "m0", "v0"], ["n"], epsilon=1e-3),
        node("MatMul", ["n", "W1"], ["h"]),
        node("Relu", ["h"], ["a"]),
        node("BatchNormalization", ["a", "s1", "b1", "m1", "v1"], ["n2"]),
        node("MatMul", ["n2", "W2"], ["y"]),
    ]
    net = agree(
        model_bytes(nodes, {**bn, "W1": W1, "W2": W2}, ["batch", 4], ["batch", 3], opset=15), 4
    )
    assert len(net.layers) == 2


def test_double_relu_is_one_layer_boundary_and_trailing_relu():
    nodes = [
        node("MatMul", ["x", "W1"], ["h"]),
        node("Relu", ["h"], ["a"]),
        node("Relu", ["a"], ["y"]),
    ]
    net = agree(model_bytes(nodes, {"W1": W1}, ["batch", 4], ["batch", 6]), 4)
    assert [layer.relu for layer in net.layers] == [True]


def test_constant_folding_of_constant_arithmetic():
    nodes = [
        node("Mul", ["s", "t"], ["st"]),
        node("Mul", ["x", "st"], ["m"]),
        node("MatMul", ["m", "W1"], ["y"]),
    ]
    inits = {"s": np.full(4, 0.5), "t": RNG.normal(size=4), "W1": W1}
    agree(model_bytes(nodes, inits, ["batch", 4], ["batch", 6]), 4)


def test_network_keeps_bytes_source_and_sha(tmp_path):
    nodes = [node("Gemm", ["x", "W", "B"], ["y"], transB=1)]
    data = model_bytes(nodes, {"W": W1.T, "B": B1}, ["batch", 4], ["batch", 6])
    path = tmp_path / "m.onnx"
    path.write_bytes(data)
    net = load_network(path)
    assert net.onnx_bytes == data and net.source == str(path)
    assert net.input_name == "x" and net.output_name == "y"
    import hashlib

    assert net.sha256 == hashlib.sha256(data).hexdigest()


def test_constant_on_the_left_of_a_column_input_like_mnist_fc():
    # input [1, 6, 1]: W @ x + b with column biases, as some VNN-COMP exports do
    w1, b1 = RNG.normal(size=(5, 6)), RNG.normal(size=(5, 1))
    w2, b2 = RNG.normal(size=(3, 5)), RNG.normal(size=(3, 1))
    nodes = [
        node("MatMul", ["W1", "x"], ["h"]),
        node("Add", ["h", "B1"], ["z"]),
        node("Relu", ["z"], ["a"]),
        node("MatMul", ["W2", "a"], ["h2"]),
        node("Add", ["h2", "B2"], ["y"]),
    ]
    net = agree(
        model_bytes(nodes, {"W1": w1, "B1": b1, "W2": w2, "B2": b2}, [1, 6, 1], [1, 3, 1]), 6
    )
    assert (net.n_inputs, net.n_outputs) == (6, 3)


def test_image_input_normalised_by_scalars_then_reshaped():
    w = RNG.normal(size=(16, 4))
    nodes = [
        node("Sub", ["x", "mean"], ["c"]),
        node("Div", ["c", "std"], ["n"]),
        node("Reshape", ["n", "shape"], ["f"]),
        node("MatMul", ["f", "W"], ["y"]),
    ]
    inits = {
        "mean": np.array(0.1307),
        "std": np.array(0.3081),
        "W": w,
        "shape": np.array([-1, 16], dtype=np.int64),
    }
    net = agree(model_bytes(nodes, inits, [1, 1, 4, 4], [1, 4]), 16)
    assert net.input_shape == (1, 1, 4, 4) and len(net.layers) == 1


def test_weights_through_identity_of_an_initializer():
    nodes = [node("Identity", ["W0"], ["W"]), node("Gemm", ["x", "W", "B"], ["y"], transB=1)]
    agree(model_bytes(nodes, {"W0": W1.T, "B": B1}, ["batch", 4], ["batch", 6]), 4)
