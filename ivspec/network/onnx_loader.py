"""ONNX file -> :class:`~ivspec.network.network.Network`.

The graph is traced op by op (``ivspec.network.ops``): every tensor is an
affine function of the current layer input, so consecutive affine ops
(Sub, Div, MatMul, Add, Gemm, BatchNormalization, ...) fuse into one
:class:`AffineLayer`, and each activation (``Relu``, ``LeakyRelu``, ``Clip``,
``HardSigmoid``, ``Tanh``, ``Sigmoid``, ``Softplus``, ``Elu``) closes a layer. The
glue exporters put around an MLP (``Cast``, constant ``Shape``/``Gather``/``Concat``
chains that compute a reshape target) is folded. Whatever cannot be
represented exactly is refused with :class:`UnsupportedModelError`; the
network built is then checked against onnxruntime (``ivspec.network.check``).
The rounding argument behind ``AffineLayer.err_*`` is in docs/network.md.
"""

from __future__ import annotations

import os
import stat
import time
import warnings
from dataclasses import replace

import numpy as np

from ivspec.errors import Diagnostic, ModelError
from ivspec.floats import FLOAT32_TINY, FLOAT32_UNIT, FLOAT64_TINY, FLOAT64_UNIT, gamma
from ivspec.network import ops
from ivspec.network.network import IDENTITY, RELU, Activation, AffineLayer, Network

SUPPORTED_OPS = (
    "Add",
    "BatchNormalization",
    "Cast",
    "Clip",
    "Concat",
    "Constant",
    "ConstantOfShape",
    "Div",
    "Dropout",
    "Elu",
    "Flatten",
    "Gather",
    "Gemm",
    "HardSigmoid",
    "Identity",
    "LeakyRelu",
    "LogSoftmax",
    "MatMul",
    "Mul",
    "Relu",
    "Reshape",
    "Shape",
    "Sigmoid",
    "Slice",
    "Softmax",
    "Softplus",
    "Squeeze",
    "Sub",
    "Tanh",
    "Unsqueeze",
)
"""ONNX op types (default domain) the loader understands."""
ACTIVATION_OPS = frozenset(
    ("Clip", "Elu", "HardSigmoid", "LeakyRelu", "Relu", "Sigmoid", "Softplus", "Tanh")
)
"""The ops that close a layer with an activation."""
HEAD_OPS = frozenset(("Softmax", "LogSoftmax"))
"""Ops accepted as the model's last op only (``Network.head``): the layers end at the logits."""
_UNBOUNDED = {
    op: f"onnxruntime computes {op} with Eigen's vectorised exp, whose error is not "
    "established for ivspec's bounds (docs/soundness.md §9: Softplus and Elu are)"
    for op in ("Celu", "Selu")
}
_UNBOUNDED["HardSwish"] = (
    "how onnxruntime rounds HardSwish (x * hard_sigmoid(x), 1/6 in float32) is not modelled"
)
"""Activations refused with the reason (the message says it)."""
_F32_DEFAULTS = {"leaky": float(np.float32(0.01)), "hard_alpha": float(np.float32(0.2))}
"""The ONNX defaults of float attributes, as the float32 values onnxruntime uses."""
MIN_OPSET, MAX_OPSET = 8, 21
"""Default-domain opsets supported (inclusive)."""
_NO_ARITHMETIC = frozenset(
    ("Cast", "Dropout", "Flatten", "Identity", "Reshape", "Shape", "Squeeze", "Unsqueeze")
)
"""Ops that move elements or read shapes, without arithmetic: the only ones a float64
input passes through before the Cast that rounds it to a float32 model."""
_SHAPE_ARGS = frozenset(
    (
        "Cast",
        "Concat",
        "ConstantOfShape",
        "Gather",
        "Identity",
        "Reshape",
        "Shape",
        "Slice",
        "Squeeze",
        "Unsqueeze",
    )
)
"""Ops that take integer tensors (shapes, indices, axes)."""

MAX_MODEL_BYTES = 2 * 2**30
"""Largest model file read (2 GiB, protobuf's own limit); ``load_network(max_bytes=...)``."""
MAX_WEIGHTS = 2**27
"""Most dense float64 weights the network may hold, all layers together (1 GiB per copy;
the engine keeps a few copies); ``load_network(max_weights=...)``."""

_ELEM_TYPES = {1: np.dtype(np.float32), 11: np.dtype(np.float64)}  # TensorProto FLOAT, DOUBLE
_F64_SUBNORMAL = 2.0**-1074
_SLACK = 1.0 + 2.0**-40
"""Covers the float64 rounding of the error terms' own evaluation."""


class UnsupportedModelError(ModelError):
    """The model uses an op, an attribute or a structure the loader cannot represent exactly."""

    def __init__(
        self, message: str, op: str | None = None, node: str | None = None, help: str | None = None
    ) -> None:
        self.op = op
        self.node = node
        self.supported = SUPPORTED_OPS
        super().__init__(Diagnostic("M002", message, help=help or _SUPPORTED_HELP))


class ModelMismatchError(ModelError):
    """The network built disagrees with onnxruntime beyond the rounding bound."""

    def __init__(self, message: str, difference: float, bound: float) -> None:
        self.difference = difference
        self.bound = bound
        super().__init__(
            Diagnostic(
                "M005",
                message,
                help="this is a bug in ivspec's ONNX loader; please report it with the model",
            )
        )


class ModelTooLargeError(ModelError):
    """The model (its file, or the dense layers it becomes) is beyond the stated limit."""

    def __init__(self, message: str, needed: int, limit: int, help: str) -> None:
        self.needed = needed
        self.limit = limit
        super().__init__(Diagnostic("M006", message, help=help))


class ModelOverflowError(ModelError):
    """The model's weights, composed, or onnxruntime's values on ordinary inputs, overflow."""

    def __init__(self, message: str) -> None:
        super().__init__(
            Diagnostic(
                "M007",
                message,
                help="ivspec's bounds do not cover overflow to infinity; rescale the weights",
            )
        )


def _gib(entries: int) -> str:
    return f"{entries * 8 / 2**30:.2f} GiB"


_SUPPORTED_HELP = (
    f"supported ops: {', '.join(SUPPORTED_OPS)}; opsets {MIN_OPSET}-{MAX_OPSET}; "
    "one float32 or float64 input and output"
)


def _unreadable(label: str, reason: str) -> ModelError:
    return ModelError(
        Diagnostic(
            "M001", f"cannot read model {label}: {reason}", help="give the path of an .onnx file"
        )
    )


def load_network(
    source: str | os.PathLike | bytes,
    *,
    max_bytes: int = MAX_MODEL_BYTES,
    max_weights: int = MAX_WEIGHTS,
) -> Network:
    """Read an ONNX model (a path or the file's bytes) as a :class:`Network`.

    Raises :class:`~ivspec.errors.ModelError` when the file is missing, not a
    regular file or not ONNX (M001), :class:`UnsupportedModelError` for anything
    outside what is supported (naming the op, the node and what is supported),
    :class:`ModelTooLargeError` for a file over ``max_bytes`` or a network of more
    than ``max_weights`` dense weights, :class:`ModelOverflowError` when weights
    overflow, and :class:`ModelMismatchError` when the result disagrees with
    onnxruntime. Memory is linear in the model's size. ``Network.load_seconds``
    records how long all of this took.
    """
    start = time.perf_counter()
    if isinstance(source, (bytes, bytearray, memoryview)):
        data, path, label = bytes(source), None, "<bytes>"
        if len(data) > max_bytes:
            raise _file_too_large(label, len(data), max_bytes)
    else:
        path = os.fspath(source)
        label = path
        data = _read_model_file(path, max_bytes)
    model = _parse(data, label)
    builder = _Builder(model, data, label, path, max_weights)
    network = builder.build()
    from ivspec.network.check import check_against_onnxruntime

    check_against_onnxruntime(network, label, tuple(builder.boundaries))
    if approximated := {layer.activation.ort_op for layer in network.layers} - {None}:
        from ivspec.network.ort_error import check_runtime

        message = check_runtime(ops=approximated)
        if message is not None:
            warnings.warn(f"{label}: {message}", RuntimeWarning, stacklevel=2)
    object.__setattr__(network, "load_seconds", time.perf_counter() - start)
    return network


def _file_too_large(label: str, size: int, limit: int) -> ModelTooLargeError:
    return ModelTooLargeError(
        f"model {label} is {size:,} bytes, more than the limit of {limit:,} bytes",
        needed=size,
        limit=limit,
        help="ivspec reads models of up to 2 GiB (load_network(max_bytes=...) sets the limit)",
    )


def _read_model_file(path: str, max_bytes: int) -> bytes:
    """The bytes of a regular file of at most ``max_bytes``, checked before reading.

    Opened without blocking, so a FIFO is refused at once instead of waiting for a
    writer; a folder, a device (``/dev/zero``) or a socket is refused by its type.
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise _unreadable(path, "no such file") from None
    except IsADirectoryError:
        raise _unreadable(path, "it is a folder, not a file") from None
    except OSError as exc:
        raise _unreadable(path, exc.strerror or str(exc)) from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = (
                "a folder"
                if stat.S_ISDIR(info.st_mode)
                else "a FIFO (named pipe)"
                if stat.S_ISFIFO(info.st_mode)
                else "a device"
                if stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode)
                else "a socket"
                if stat.S_ISSOCK(info.st_mode)
                else "a special file"
            )
            raise _unreadable(path, f"it is {kind}, not a regular file")
        if info.st_size > max_bytes:
            raise _file_too_large(path, info.st_size, max_bytes)
        chunks, total = [], 0
        while True:
            chunk = os.read(fd, min(1 << 24, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > max_bytes:  # the file grew while read
                raise _file_too_large(path, total, max_bytes)
        return b"".join(chunks)
    except OSError as exc:
        raise _unreadable(path, exc.strerror or str(exc)) from None
    finally:
        os.close(fd)


def _parse(data: bytes, label: str):
    import onnx
    from google.protobuf.message import DecodeError

    model = onnx.ModelProto()
    try:
        model.ParseFromString(data)
    except (DecodeError, ValueError, RuntimeError):
        raise _unreadable(label, "not an ONNX model") from None
    if model.ir_version <= 0 or not model.HasField("graph") or not model.graph.output:
        raise _unreadable(label, "not an ONNX model")
    return model


def opset_of(model) -> int | None:
    """The default-domain opset a model imports, or None."""
    for imp in model.opset_import:
        if imp.domain in ("", "ai.onnx"):
            return int(imp.version)
    return None


class _Builder:
    def __init__(
        self, model, data: bytes, label: str, path: str | None, max_weights: int = MAX_WEIGHTS
    ) -> None:
        self.model = model
        self.max_weights = max_weights
        self.weights = 0
        """Dense weights of the layers made so far."""
        self.graph = model.graph
        self.data = data
        self.label = label
        self.path = path
        self.layers: list[AffineLayer] = []
        self.boundaries: list[str] = []
        """ONNX tensor names between layers: the input, then each layer's output."""
        self.base = 0
        self.head: str | None = None
        """The Softmax or LogSoftmax the model ends with, once read; its output is the layer
        input ``head_base``, which no op may read."""
        self.head_base = -2

    def fail(
        self, message: str, op: str | None = None, node: str | None = None, help: str | None = None
    ) -> UnsupportedModelError:
        return UnsupportedModelError(f"{self.label}: {message}", op=op, node=node, help=help)

    def build(self) -> Network:
        from onnx import numpy_helper

        graph = self.graph
        opset = opset_of(self.model)
        if opset is None:
            raise self.fail("the model imports no default-domain (ai.onnx) opset")
        if not MIN_OPSET <= opset <= MAX_OPSET:
            raise self.fail(
                f"opset {opset} is not supported (supported: {MIN_OPSET} to {MAX_OPSET})"
            )
        self.opset = opset
        for tensor in graph.initializer:
            if tensor.data_location == 1:  # EXTERNAL
                raise self.fail(
                    f"initializer '{tensor.name}' keeps its data in an external "
                    "file; save the model with its weights inside"
                )
        if graph.sparse_initializer:
            raise self.fail("sparse initializers are not supported")
        init_names = {t.name for t in graph.initializer}
        inputs = [i for i in graph.input if i.name not in init_names]
        if len(inputs) != 1:
            names = ", ".join(repr(i.name) for i in inputs) or "none"
            raise self.fail(
                f"the model has {len(inputs)} inputs ({names}); exactly one is supported"
            )
        if len(graph.output) != 1:
            names = ", ".join(repr(o.name) for o in graph.output)
            raise self.fail(
                f"the model has {len(graph.output)} outputs ({names}); exactly one is supported"
            )
        inp, out = inputs[0], graph.output[0]
        in_type, self.dtype = self._elem_type(inp, "input"), self._elem_type(out, "output")
        if in_type != self.dtype and not (in_type == np.float64 and self.dtype == np.float32):
            raise self.fail("the output's element type differs from the input's")
        input_shape = self._shape(inp, "input")
        if not input_shape:
            raise self.fail(f"the input '{inp.name}' is a scalar; a vector or tensor is needed")
        self.unit, self.tiny = (
            (FLOAT32_UNIT, FLOAT32_TINY)
            if self.dtype == np.float32
            else (FLOAT64_UNIT, FLOAT64_TINY)
        )

        values: dict[str, ops.Traced] = {}
        for tensor in graph.initializer:
            values[tensor.name] = ops.constant(numpy_helper.to_array(tensor))
        concrete = tuple(d or 1 for d in input_shape)
        self._elements(int(np.prod(concrete, dtype=np.int64)), f"the input '{inp.name}' has")
        batch = 0 if input_shape[0] is None else None  # a leading symbolic dimension
        values[inp.name] = ops.layer_input(concrete, 0, batch)
        if in_type != self.dtype:  # a float32 model fed float64: a Cast must round the input
            values[inp.name] = replace(values[inp.name], dtype=in_type)
        self.boundaries.append(inp.name)
        for index, node in enumerate(graph.node):
            self._node(node, index, values)

        if out.name not in values:
            raise self.fail(f"no node computes the output '{out.name}'")
        result = values[out.name]
        if self.head is not None and result.base != self.head_base:
            raise self.fail(f"a {self.head} is supported only as the op computing the output")
        if result.is_const:
            raise self.fail("the output does not depend on the input")
        if result.dtype is not None:
            raise self.fail(
                "the input is float64 and the output float32, but no Cast rounds the input "
                "to float32"
            )
        self._current(result, None, None)
        if result.touched or not self.layers:
            self.layers.append(self._layer(result, IDENTITY, where=f"'{out.name}'"))
            self.boundaries.append(out.name)
        output_shape = self._shape(out, "output")
        size = int(np.prod(result.shape, dtype=np.int64))
        declared = [d for d in output_shape if d is not None]
        if output_shape and None not in output_shape and int(np.prod(declared)) != size:
            raise self.fail(
                f"the output is declared with shape {output_shape} but the graph "
                f"computes {size} values"
            )
        return Network(
            layers=tuple(self.layers),
            onnx_bytes=self.data,
            input_name=inp.name,
            output_name=out.name,
            input_shape=input_shape,
            output_shape=output_shape or result.shape,
            dtype=self.dtype,
            source=self.path,
            opset=opset,
            ops=tuple(sorted({n.op_type for n in graph.node})),
            head=self.head,
        )

    # -- graph signature --------------------------------------------------------------------

    def _elem_type(self, info, what: str) -> np.dtype:
        from onnx import TensorProto

        if not info.type.HasField("tensor_type"):
            raise self.fail(f"the {what} '{info.name}' is not a tensor")
        elem = info.type.tensor_type.elem_type
        if elem not in _ELEM_TYPES:
            name = (
                TensorProto.DataType.Name(elem)
                if elem in TensorProto.DataType.values()
                else str(elem)
            )
            raise self.fail(
                f"the {what} '{info.name}' has element type {name}; float32 and "
                "float64 models are supported"
            )
        return _ELEM_TYPES[elem]

    def _shape(self, info, what: str) -> tuple[int | None, ...]:
        tensor_type = info.type.tensor_type
        if not tensor_type.HasField("shape"):
            if what == "output":
                return ()
            raise self.fail(f"the {what} '{info.name}' has no shape")
        dims = []
        for dim in tensor_type.shape.dim:
            dims.append(
                int(dim.dim_value) if dim.HasField("dim_value") and dim.dim_value > 0 else None
            )
        return tuple(dims)

    # -- nodes ------------------------------------------------------------------------------

    def _node(self, node, index: int, values: dict[str, ops.Traced]) -> None:
        from onnx import helper, numpy_helper

        op = node.op_type
        name = node.name or f"#{index}"
        if node.domain not in ("", "ai.onnx"):
            raise self.fail(f"unsupported op '{node.domain}.{op}' in node '{name}'", op, name)
        if op in _UNBOUNDED:
            raise self.fail(f"unsupported op '{op}' in node '{name}': {_UNBOUNDED[op]}", op, name)
        if op not in SUPPORTED_OPS:
            raise self.fail(f"unsupported op '{op}' in node '{name}'", op, name)

        def refuse(reason: str) -> UnsupportedModelError:
            return self.fail(f"node '{name}' ({op}) is not supported: {reason}", op, name)

        attrs = {a.name: helper.get_attribute_value(a) for a in node.attribute}
        args: list[ops.Traced | None] = []

        def reserve(entries: int) -> None:
            self._reserve(entries, f"node '{name}' ({op})")

        def split(value: ops.Traced) -> ops.Traced:
            # close the layer at the operand: composing it would grow the matrix
            for tensor_name, held in zip(node.input, args, strict=False):
                if held is value and tensor_name:
                    break
            else:
                return value
            self.layers.append(self._layer(value, IDENTITY, where=f"'{tensor_name}'"))
            self.boundaries.append(tensor_name)
            self.base += 1
            fresh = ops.layer_input(value.shape, self.base, value.batch)
            values[tensor_name] = fresh
            return fresh

        def elements(count: int) -> None:
            self._elements(count, f"node '{name}' ({op}) makes a tensor of")

        ctx = ops.Context(
            refuse, self.dtype, self.opset, attrs, self.tiny, reserve, split, elements
        )
        for tensor_name in node.input:
            if not tensor_name:
                args.append(None)
                continue
            if tensor_name not in values:
                raise self.fail(
                    f"node '{name}' ({op}) reads '{tensor_name}', which no earlier node computes",
                    op,
                    name,
                )
            value = values[tensor_name]
            if self.head is not None and value.base == self.head_base:
                raise self.fail(
                    f"node '{name}' ({op}) reads the output of the model's {self.head}, which "
                    "is supported only as the model's last op",
                    op,
                    name,
                )
            if not value.is_const:
                self._current(value, op, name)
                if value.dtype is not None and op not in _NO_ARITHMETIC:
                    raise refuse(
                        "it computes in float64 on the network input, before the Cast to "
                        "float32 the rest of the model computes in; ivspec models one "
                        "precision per network"
                    )
            args.append(value)

        outputs = [o for o in node.output]
        self._inputs = list(node.input)
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is checked below
            result, outputs = self._apply(op, ctx, attrs, args, outputs, refuse, numpy_helper)
        if len([o for o in outputs if o]) != 1 or not outputs[0]:
            raise refuse("only its first output may be used")
        if not result.is_const and not _finite(result):
            raise ModelOverflowError(
                f"{self.label}: node '{name}' ({op}) overflows: the affine map it computes "
                f"('{outputs[0]}', composed with the ops before it since the last layer) has "
                "weights beyond the float64 range"
            )
        values[outputs[0]] = result if result.is_const else result.with_peak()

    def _apply(self, op, ctx, attrs, args, outputs, refuse, numpy_helper):
        def arg(i: int) -> ops.Traced | None:
            return args[i] if i < len(args) else None

        def need(i: int, what: str) -> ops.Traced:
            value = arg(i)
            if value is None:
                raise refuse(f"its {what} is missing")
            if value.integer and op not in _SHAPE_ARGS:
                raise refuse(f"its {what} is an integer tensor")
            return value

        if op == "Constant":
            result = self._constant(attrs, refuse, numpy_helper)
        elif op in ("Add", "Sub", "Mul", "Div"):
            result = ops.elementwise(ctx, op, need(0, "first operand"), need(1, "second operand"))
        elif op == "MatMul":
            result = ops.matmul(ctx, need(0, "first operand"), need(1, "second operand"))
        elif op == "Gemm":
            result = ops.gemm(ctx, need(0, "A input"), need(1, "B input"), arg(2))
        elif op == "BatchNormalization":
            if len([o for o in outputs if o]) > 1:
                raise refuse("it computes training statistics (more than one output)")
            params = [need(i, what) for i, what in enumerate(("scale", "B", "mean", "var"), 1)]
            result = ops.batchnorm(ctx, need(0, "input"), params)
        elif op in HEAD_OPS:
            result = self._read_head(op, need(0, "input"), ctx, refuse)
        elif op in ACTIVATION_OPS:
            before = len(self.layers)
            act = self._activation(op, ctx, args, refuse)
            result = self._activate(need(0, "input"), act, refuse, outputs[0] if outputs else "")
            if len(self.layers) > before:
                self.boundaries.append(outputs[0] if outputs else "")
        elif op == "Flatten":
            result = ops.flatten(ctx, need(0, "input"))
        elif op == "Reshape":
            result = ops.reshape_op(ctx, need(0, "input"), arg(1))
        elif op == "Squeeze":
            result = ops.squeeze(ctx, need(0, "input"), arg(1))
        elif op == "Unsqueeze":
            result = ops.unsqueeze(ctx, need(0, "input"), arg(1))
        elif op == "Identity":
            result = need(0, "input")
        elif op == "Cast":
            result = self._cast(ctx, need(0, "input"), attrs, refuse)
        elif op == "Shape":
            result = ops.shape_of(ctx, need(0, "input"))
        elif op == "Gather":
            result = ops.gather(ctx, need(0, "data"), need(1, "indices"))
        elif op == "Concat":
            result = ops.concat(ctx, [need(i, f"input {i}") for i in range(len(args))])
        elif op == "Slice":
            result = self._slice(ctx, args, need)
        elif op == "ConstantOfShape":
            value = attrs.get("value")
            value = np.zeros(1, np.float32) if value is None else numpy_helper.to_array(value)
            result = ops.constant_of_shape(ctx, need(0, "shape"), value)
        else:  # Dropout
            result = self._dropout(ctx, need(0, "input"), arg(2), outputs, refuse)
            outputs = outputs[:1]
        return result, outputs

    def _cast(self, ctx, x: ops.Traced, attrs: dict, refuse) -> ops.Traced:
        from onnx import TensorProto, helper

        to = attrs.get("to")
        if to is None:
            raise refuse("it has no target type ('to')")
        to = int(to)
        name = TensorProto.DataType.Name(to) if to in TensorProto.DataType.values() else str(to)
        try:
            target = np.dtype(helper.tensor_dtype_to_np_dtype(to))
        except (KeyError, TypeError, ValueError):
            raise refuse(f"its target type {name} is not supported") from None
        if target.kind not in "iubf":  # bfloat16, float8, strings: no numpy arithmetic
            raise refuse(f"its target type {name} is not supported")
        return ops.cast(ctx, x, target, name)

    def _slice(self, ctx, args, need) -> ops.Traced:
        data = need(0, "data")
        if self.opset < 10:  # starts, ends, axes as attributes
            attrs = ctx.attrs
            if "starts" not in attrs or "ends" not in attrs:
                raise ctx.refuse("it has no starts or ends")
            axes = attrs.get("axes")
            return ops.slice_constant(
                ctx,
                data,
                [int(v) for v in attrs["starts"]],
                [int(v) for v in attrs["ends"]],
                None if axes is None else [int(v) for v in axes],
                None,
            )

        def ints(i: int, what: str) -> list[int] | None:
            value = args[i] if i < len(args) else None
            return None if value is None else ctx.ints(value, what)

        starts, ends = ints(1, "starts"), ints(2, "ends")
        if starts is None or ends is None:
            raise ctx.refuse("its starts or ends are missing")
        return ops.slice_constant(ctx, data, starts, ends, ints(3, "axes"), ints(4, "steps"))

    def _constant(self, attrs: dict, refuse, numpy_helper) -> ops.Traced:
        if "value" in attrs:
            return ops.constant(numpy_helper.to_array(attrs["value"]))
        if "value_float" in attrs:
            return ops.constant(np.asarray(attrs["value_float"], dtype=np.float32))
        if "value_floats" in attrs:
            return ops.constant(np.asarray(attrs["value_floats"], dtype=np.float32))
        if "value_int" in attrs:
            return ops.constant(np.asarray(attrs["value_int"], dtype=np.int64))
        if "value_ints" in attrs:
            return ops.constant(np.asarray(attrs["value_ints"], dtype=np.int64))
        raise refuse(f"its value ({', '.join(attrs) or 'none'}) is not a dense numeric tensor")

    def _dropout(self, ctx, x, training, outputs, refuse) -> ops.Traced:
        if len(outputs) > 1 and outputs[1]:
            used = any(outputs[1] in n.input for n in self.graph.node) or any(
                o.name == outputs[1] for o in self.graph.output
            )
            if used:
                raise refuse("its mask output is used")
        if training is not None:
            flags = np.asarray(training.const).reshape(-1)
            if not training.is_const or np.any(flags != 0):
                raise refuse("training_mode is not a constant false")
        if int(ctx.attrs.get("is_test", 1)) == 0 and self.opset < 7:
            raise refuse("is_test=0 is training mode")
        return x

    def _current(self, value: ops.Traced, op: str | None, node: str | None) -> None:
        if value.base != self.base:
            where = f" in node '{node}' ({op})" if node else ""
            raise self.fail(
                f"the graph branches{where}: a tensor from before an activation is used "
                "after it; only a chain of layers is supported",
                op,
                node,
            )

    def _activation(self, op: str, ctx, args, refuse) -> Activation:
        """The activation an op computes, from its attributes (and Clip's bound inputs)."""
        attrs = ctx.attrs
        if op == "Relu":
            return RELU
        if op == "Tanh":
            return Activation("tanh")
        if op == "Sigmoid":
            return Activation("sigmoid")
        if op in ("Softplus", "Elu") and self.dtype != np.float32:
            raise refuse("onnxruntime has no float64 kernel for it")
        if op == "Softplus":
            return Activation("softplus")
        if op == "Elu":
            alpha = float(attrs.get("alpha", 1.0))
            if not np.isfinite(alpha):
                raise refuse(f"its alpha {alpha:g} is not finite")
            if alpha < 0.0:
                raise refuse(f"its alpha {alpha:g} is negative (Elu is then not monotone)")
            # alpha 0 computes 0 * (e^z - 1) = -0 below 0: ReLU's values exactly
            return RELU if alpha == 0.0 else Activation("elu", alpha=alpha)
        if op == "LeakyRelu":
            alpha = float(attrs.get("alpha", _F32_DEFAULTS["leaky"]))
            if not np.isfinite(alpha):
                raise refuse("its alpha is not finite")
            # alpha 0 computes max(z, 0) and alpha 1 the identity, exactly
            return (
                RELU
                if alpha == 0.0
                else IDENTITY
                if alpha == 1.0
                else Activation("leaky_relu", alpha=alpha)
            )
        if op == "HardSigmoid":
            alpha = float(attrs.get("alpha", _F32_DEFAULTS["hard_alpha"]))
            beta = float(attrs.get("beta", 0.5))
            if not (np.isfinite(alpha) and np.isfinite(beta)) or alpha <= 0.0:
                raise refuse(f"its alpha {alpha:g} is not positive (or beta not finite)")
            return Activation("hard_sigmoid", alpha=alpha, beta=beta)
        # Clip: attributes before opset 11, optional constant inputs since
        if self.opset < 11:
            low, high = float(attrs.get("min", -np.inf)), float(attrs.get("max", np.inf))
        else:
            low, high = (
                self._clip_bound(args, i, what, refuse) for i, what in ((1, "min"), (2, "max"))
            )
            low = -np.inf if low is None else low
            high = np.inf if high is None else high
        if np.isnan(low) or np.isnan(high) or not low <= high:
            raise refuse(f"its bounds [{low:g}, {high:g}] are not an interval")
        if low == -np.inf and high == np.inf:
            return IDENTITY
        if low == 0.0 and high == np.inf:
            return RELU
        return Activation("clip", low=low, high=high)

    @staticmethod
    def _clip_bound(args, i: int, what: str, refuse) -> float | None:
        value = args[i] if i < len(args) else None
        if value is None:
            return None
        if not value.is_const:
            raise refuse(f"its {what} depends on the input")
        data = np.asarray(value.const, dtype=np.float64).reshape(-1)
        if data.size != 1:
            raise refuse(f"its {what} is not a scalar")
        return float(data[0])

    def _read_head(self, op: str, x: ops.Traced, ctx, refuse) -> ops.Traced:
        """A final Softmax or LogSoftmax over every value of a batch row: the layers end at
        its input (the logits), which the load-time check compares layer by layer."""
        if x.is_const:
            raise refuse("its input is a constant")
        if self.dtype != np.float32:
            raise refuse(
                "a float64 Softmax: how onnxruntime rounds it is established for float32 "
                "models only (docs/soundness.md §10)"
            )
        shape, rank = x.shape, len(x.shape)
        axis = int(ctx.attrs.get("axis", 1 if self.opset < 13 else -1))
        if not -rank <= axis < rank:
            raise refuse(f"its axis {axis} is out of range for rank {rank}")
        axis %= rank
        batch = x.batch if isinstance(x.batch, int) and x.batch >= 0 else None
        if self.opset < 13:  # over everything from ``axis`` on, per index before it
            whole = all(d == 1 for d in shape[:axis]) and (batch is None or batch < axis)
        else:  # along ``axis`` alone
            others = [d for i, d in enumerate(shape) if i != axis]
            whole = all(d == 1 for d in others) and batch != axis
        if not whole:
            raise refuse(f"its axis {axis} does not run over every value of a row of shape {shape}")
        if x.touched or not self.layers:  # the logits: the layer that ends here
            self.layers.append(self._layer(x, IDENTITY, where=f"the {op}'s input"))
            self.boundaries.append(self._inputs[0])
        self.head = op
        self.base += 1
        self.head_base = self.base
        return ops.layer_input(x.shape, self.base, x.batch)

    def _activate(self, x: ops.Traced, act: Activation, refuse, out: str) -> ops.Traced:
        if x.is_const:
            raise refuse("its input is a constant")
        if act.is_identity:
            return x
        if act.is_relu and not x.touched and self.layers and self.layers[-1].relu:
            return x  # relu(relu(z)) == relu(z)
        self.layers.append(self._layer(x, act, where=f"'{out}'"))
        self.base += 1
        return ops.layer_input(x.shape, self.base, x.batch)

    # -- layers -----------------------------------------------------------------------------

    def _elements(self, count: int, what: str) -> None:
        limit = max(1, self.max_weights // 4)
        if count > limit:
            raise ModelTooLargeError(
                f"{self.label}: {what} {count:,} elements, more than the limit of {limit:,} "
                "(a quarter of the weight limit)",
                needed=count,
                limit=limit,
                help="ivspec's engine holds every input box and layer densely; "
                "load_network(max_weights=...) sets the limit",
            )

    def _reserve(self, entries: int, what: str) -> None:
        if self.weights + entries > self.max_weights:
            before = (
                f", on top of the {self.weights:,} of the layers before it" if self.weights else ""
            )
            raise ModelTooLargeError(
                f"{self.label}: {what} needs a dense matrix of {entries:,} weights "
                f"({_gib(entries)}){before}: more than the limit of {self.max_weights:,} "
                f"({_gib(self.max_weights)})",
                needed=self.weights + entries,
                limit=self.max_weights,
                help="ivspec's engine holds every layer as a dense matrix, several times "
                "over; load_network(max_weights=...) sets the limit",
            )

    def _layer(self, x: ops.Traced, activation: Activation, where: str = "") -> AffineLayer:
        n_a = x.n_a
        n_out = int(np.prod(x.shape, dtype=np.int64))
        self._reserve(n_out * n_a, f"layer {len(self.layers)} (ending at {where}, {n_out} x {n_a})")
        if x.gathered:  # one scaled copy per output: a sparse matrix, written out
            weight = np.zeros((n_out, n_a))
            weight[np.arange(n_out), x.lin.src.reshape(-1)] = x.lin.scale.reshape(-1)
            err_weight = np.abs(weight)
        else:
            weight = np.ascontiguousarray(x.lin.reshape(n_a, -1).T, dtype=np.float64)
            err_weight = np.array(x.abs_lin.reshape(n_a, -1).T, dtype=np.float64)
        bias = np.array(x.const, dtype=np.float64).reshape(-1)
        err_bias = np.array(x.abs_const, dtype=np.float64).reshape(-1)
        if not (
            np.all(np.isfinite(weight))
            and np.all(np.isfinite(bias))
            and np.all(np.isfinite(err_weight))
            and np.all(np.isfinite(err_bias))
        ):
            raise ModelOverflowError(
                f"{self.label}: layer {len(self.layers)} (ending at "
                f"{where}) has weights beyond the float64 range"
            )
        self.weights += n_out * n_a
        err_rel, err_abs = 0.0, 0.0
        if x.touched:
            g = gamma(x.rounds, self.unit)
            g64 = gamma(x.rounds64, FLOAT64_UNIT)
            # onnxruntime vs the exact composition (g) plus our float64 composition (g64);
            # err_* computed in float64 underestimate the exact magnitudes by at most 1 - g64.
            err_rel = (g + g64) / (1.0 - g64) * _SLACK
            if err_rel > 0 and x.rounds64:
                # gradual underflow of the float64 composition: absolute, per weight
                floor = x.rounds64 * _F64_SUBNORMAL / err_rel
                err_weight = err_weight + floor
                err_bias = err_bias + floor
            ftz = float(np.max(x.ftz)) if x.ftz.size else 0.0
            err_abs = ftz * (1.0 + g) * _SLACK
        x = x.with_peak()
        return AffineLayer(
            weight=weight,
            bias=bias,
            activation=activation,
            err_weight=err_weight,
            err_bias=err_bias,
            err_rel=err_rel,
            err_abs=err_abs,
            peak=x.peak,
            peak_bias=x.peak_bias,
        )


def _finite(t: ops.Traced) -> bool:
    parts = [t.const, t.abs_const, t.ftz, t.abs_lin, t.lin.scale if t.gathered else t.lin]
    return all(p is None or bool(np.all(np.isfinite(p))) for p in parts)
