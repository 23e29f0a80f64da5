"""Small MLPs built in code: an ONNX file and its `Network`, for tests and benchmarks."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from ivspec.network.network import RELU, Activation, AffineLayer, Network

_ONNX_TYPES = {np.dtype(np.float32): 1, np.dtype(np.float64): 11}  # TensorProto.FLOAT, DOUBLE
_OPS = {
    "relu": "Relu",
    "leaky_relu": "LeakyRelu",
    "clip": "Clip",
    "hard_sigmoid": "HardSigmoid",
    "tanh": "Tanh",
    "sigmoid": "Sigmoid",
    "softplus": "Softplus",
    "elu": "Elu",
}


def _activation_node(act: Activation, src: str, dst: str, k: int, dtype, inits: list):
    """The ONNX node computing ``act`` (Clip's bounds as initializers, opset 11 and later)."""
    from onnx import helper, numpy_helper

    op = _OPS[act.kind]
    if act.kind in ("leaky_relu", "elu"):
        return helper.make_node(op, [src], [dst], alpha=act.alpha)
    if act.kind == "hard_sigmoid":
        return helper.make_node(op, [src], [dst], alpha=act.alpha, beta=act.beta)
    if act.kind == "clip":
        names = []
        for value, what in ((act.low, "min"), (act.high, "max")):
            if np.isfinite(value):
                inits.append(numpy_helper.from_array(np.asarray(value, dtype=dtype), f"{what}{k}"))
                names.append(f"{what}{k}")
            else:
                names.append("")
        return helper.make_node(op, [src, *names], [dst])
    return helper.make_node(op, [src], [dst])


def float32_parameters(act: Activation) -> Activation:
    """``act`` with its parameters rounded to float32, as an ONNX file stores attributes."""
    return replace(
        act,
        **{k: float(np.float32(getattr(act, k))) for k in ("alpha", "beta", "low", "high")},
    )


def mlp_onnx_bytes(
    weights: Sequence[np.ndarray],
    biases: Sequence[np.ndarray],
    dtype: np.dtype = np.float32,
    opset: int = 17,
    activation: Activation = RELU,
) -> bytes:
    """An ONNX graph ``Gemm(transB=1) -> act -> ... -> Gemm`` with a symbolic batch dimension
    (``act`` the ONNX op of ``activation``: ``Relu`` by default)."""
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
            nodes.append(_activation_node(activation, out, f"a{k}", k, dtype, inits))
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
    weights: Sequence[np.ndarray],
    biases: Sequence[np.ndarray],
    dtype: np.dtype = np.float32,
    activation: Activation = RELU,
) -> Network:
    """The `Network` of :func:`mlp_onnx_bytes`, weights rounded to ``dtype`` and the
    activation's parameters to float32 first."""
    dtype = np.dtype(dtype)
    weights = [np.asarray(w, dtype=dtype) for w in weights]
    biases = [np.asarray(b, dtype=dtype) for b in biases]
    activation = float32_parameters(activation)
    last = len(weights) - 1
    layers = [
        AffineLayer.dense(w, b, activation if k < last else False, dtype=dtype)
        for k, (w, b) in enumerate(zip(weights, biases, strict=True))
    ]
    return Network(
        layers=tuple(layers),
        onnx_bytes=mlp_onnx_bytes(weights, biases, dtype, activation=activation),
        input_name="input",
        output_name="output",
        input_shape=(None, weights[0].shape[1]),
        output_shape=(None, weights[-1].shape[0]),
        dtype=dtype,
        opset=17,
        ops=tuple(sorted({"Gemm", _OPS[activation.kind]})),
    )


def random_mlp(
    sizes: Sequence[int],
    seed: int = 0,
    dtype: np.dtype = np.float32,
    activation: Activation = RELU,
) -> Network:
    """A random MLP with layer sizes ``sizes`` (inputs first), He-style initialisation."""
    rng = np.random.default_rng(seed)
    weights, biases = [], []
    for n_in, n_out in zip(sizes, sizes[1:], strict=False):
        weights.append(rng.normal(0.0, np.sqrt(2.0 / n_in), size=(n_out, n_in)))
        biases.append(rng.normal(0.0, 0.1, size=n_out))
    return mlp_network(weights, biases, dtype, activation)
