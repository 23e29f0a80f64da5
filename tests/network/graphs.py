"""Build small ONNX graphs with onnx.helper for the loader tests."""

from __future__ import annotations

import numpy as np
import onnx
from onnx import helper, numpy_helper

_IR = {
    8: 3,
    9: 4,
    10: 5,
    11: 6,
    12: 7,
    13: 7,
    14: 7,
    15: 8,
    16: 8,
    17: 8,
    18: 8,
    19: 9,
    20: 9,
    21: 10,
}
ELEM = {np.dtype(np.float32): 1, np.dtype(np.float64): 11}


def model_bytes(
    nodes,
    inits,
    in_shape,
    out_shape=None,
    opset=13,
    dtype=np.float32,
    in_name="x",
    out_name="y",
    extra_inputs=(),
    extra_outputs=(),
    elem=None,
) -> bytes:
    """A one-input, one-output graph; ``inits`` maps names to arrays (floats cast to ``dtype``)."""
    dtype = np.dtype(dtype)
    elem = elem or ELEM[dtype]
    tensors = []
    for name, value in inits.items():
        value = np.asarray(value)
        if value.dtype.kind == "f":
            value = value.astype(dtype)
        tensors.append(numpy_helper.from_array(value, name))
    inputs = [helper.make_tensor_value_info(in_name, elem, in_shape), *extra_inputs]
    if _IR.get(opset, 10) < 4:  # IR 3: initializers are graph inputs too
        inputs += [
            helper.make_tensor_value_info(t.name, t.data_type, list(t.dims)) for t in tensors
        ]
    outputs = [helper.make_tensor_value_info(out_name, elem, out_shape), *extra_outputs]
    graph = helper.make_graph(nodes, "g", inputs, outputs, initializer=tensors)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)])
    model.ir_version = _IR.get(opset, 10)
    return model.SerializeToString()


def const_node(name: str, value, dtype=np.float32):
    value = np.asarray(value)
    if value.dtype.kind == "f":
        value = value.astype(dtype)
    return helper.make_node(
        "Constant", [], [name], name=f"const_{name}", value=numpy_helper.from_array(value, name)
    )


def node(op: str, inputs, outputs, name: str | None = None, **attrs):
    return helper.make_node(
        op, list(inputs), list(outputs), name=name or f"{op}_{outputs[0]}", **attrs
    )


def run(data: bytes, x: np.ndarray) -> np.ndarray:
    import onnxruntime as ort

    session = ort.InferenceSession(data, providers=["CPUExecutionProvider"])
    name = session.get_inputs()[0].name
    return session.run(None, {name: x})[0]


def check_model(data: bytes) -> None:
    onnx.checker.check_model(onnx.load_model_from_string(data))


def view_batch_nodes(src: str, dst: str, opset: int = 13, prefix: str = "view") -> list:
    """``dst = src.view(src.size(0), -1)`` as torch.onnx exports it with a dynamic batch:
    Shape -> Gather(0) -> Unsqueeze -> Concat([-1]) -> Reshape."""
    p = prefix
    unsqueeze = (
        [
            const_node(f"{p}_axes", np.array([0], dtype=np.int64)),
            node("Unsqueeze", [f"{p}_n", f"{p}_axes"], [f"{p}_n1"]),
        ]
        if opset >= 13
        else [node("Unsqueeze", [f"{p}_n"], [f"{p}_n1"], axes=[0])]
    )
    return [
        node("Shape", [src], [f"{p}_shape"]),
        const_node(f"{p}_zero", np.array(0, dtype=np.int64)),
        node("Gather", [f"{p}_shape", f"{p}_zero"], [f"{p}_n"], axis=0),
        *unsqueeze,
        const_node(f"{p}_rest", np.array([-1], dtype=np.int64)),
        node("Concat", [f"{p}_n1", f"{p}_rest"], [f"{p}_target"], axis=0),
        node("Reshape", [src, f"{p}_target"], [dst]),
    ]


def keras_dense(sizes, activation: str, seed: int = 0, src: str = "x", dst: str = "y"):
    """A Keras ``Dense`` stack as tf2onnx writes it: per layer a MatMul, an Add (the
    BiasAdd) and ``activation`` (none after the last). Returns (nodes, initializers)."""
    rng = np.random.default_rng(seed)
    nodes, inits, h = [], {}, src
    for i, (n_in, n_out) in enumerate(zip(sizes, sizes[1:], strict=False)):
        scope = f"sequential/dense_{i}"
        inits[f"{scope}/kernel"] = rng.normal(0, 1 / np.sqrt(n_in), (n_in, n_out))
        inits[f"{scope}/bias"] = rng.normal(0, 0.1, n_out)
        last = i == len(sizes) - 2
        nodes.append(
            node("MatMul", [h, f"{scope}/kernel"], [f"{scope}/MatMul:0"], name=f"{scope}/MatMul")
        )
        out = dst if last else f"{scope}/BiasAdd:0"
        nodes.append(
            node("Add", [f"{scope}/MatMul:0", f"{scope}/bias"], [out], name=f"{scope}/BiasAdd")
        )
        if not last:
            nodes.append(
                node(activation, [out], [f"{scope}/{activation}:0"], name=f"{scope}/{activation}")
            )
            h = f"{scope}/{activation}:0"
    return nodes, inits
