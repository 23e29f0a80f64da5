"""Small ReLU MLPs built in code: an ONNX file and its `Network`, for tests and benchmarks."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ivspec.network.network import AffineLayer, Network

_ONNX_TYPES = {np.dtype(np.float32): 1, np.dtype(np.float64): 11}  # TensorProto.FLOAT, DOUBLE


def mlp_onnx_bytes(
    weights: Sequence[np.ndarray],
    biases: Sequence[np.ndarray],
    dtype: np.dtype = np.float32,
    opset: int = 17,
) -> bytes:
    """An ONNX graph ``Gemm(transB=1) -> Relu -> ... -> Gemm`` with a symbolic batch dimension."""
    import onnx
    from onnx import helper, numpy_helper

    dtype = np.dtype(dtype)
    elem = _ONNX_TYPES[dtype]
    nodes, inits = [], []
    current = "input"
    for k, (w, b) in enumerate(zip(weights, biases, strict=True)):
        inits.append(numpy_helper.from_array(np.asarray(w, dtype=dtype), f"W{k}"))
        inits.append(numpy_helper.from_array(np.asarray(b, dtype=dtype), f"B{k}"))
        out = "output" if k == len(weights) - 1 else f"z{k}"
        nodes.append(helper.make_node("Gemm", [current, f"W{k}", f"B{k}"], [out], transB=1))
        if k < len(weights) - 1:
            nodes.append(helper.make_node("Relu", [out], [f"a{k}"]))
            current = f"a{k}"
    n_in, n_out = np.shape(weights[0])[1], np.shape(weights[-1])[0]
    graph = helper.make_graph(
        nodes,
        "mlp",
        [helper.make_tensor_value_info("input", elem, ["batch", n_in])],
        [helper.make_tensor_value_info("output", elem, ["batch", n_out])],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model.SerializeToString()


def mlp_network(
    weights: Sequence[np.ndarray], biases: Sequence[np.ndarray], dtype: np.dtype = np.float32
) -> Network:
    """The `Network` of :func:`mlp_onnx_bytes`, weights rounded to ``dtype`` first."""
    dtype = np.dtype(dtype)
    weights = [np.asarray(w, dtype=dtype) for w in weights]
    biases = [np.asarray(b, dtype=dtype) for b in biases]
    layers = [
        AffineLayer.dense(w, b, relu=k < len(weights) - 1, dtype=dtype)
        for k, (w, b) in enumerate(zip(weights, biases, strict=True))
    ]
    return Network(
        layers=tuple(layers),
        onnx_bytes=mlp_onnx_bytes(weights, biases, dtype),
        input_name="input",
        output_name="output",
        input_shape=(None, weights[0].shape[1]),
        output_shape=(None, weights[-1].shape[0]),
        dtype=dtype,
        opset=17,
        ops=("Gemm", "Relu"),
    )


def random_mlp(sizes: Sequence[int], seed: int = 0, dtype: np.dtype = np.float32) -> Network:
    """A random MLP with layer sizes ``sizes`` (inputs first), He-style initialisation."""
    rng = np.random.default_rng(seed)
    weights, biases = [], []
    for n_in, n_out in zip(sizes, sizes[1:], strict=False):
        weights.append(rng.normal(0.0, np.sqrt(2.0 / n_in), size=(n_out, n_in)))
        biases.append(rng.normal(0.0, 0.1, size=n_out))
    return mlp_network(weights, biases, dtype)
