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
