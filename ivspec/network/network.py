"""The network the engine bounds: dense affine layers, each optionally followed by ReLU.

A :class:`Network` is what an ONNX file becomes (``load_network``). It keeps the
file's bytes, so a counterexample can always be replayed by onnxruntime on the
original model, and a bound on how far onnxruntime's floating-point evaluation
of every layer may stray from the exact affine map (``AffineLayer.err_*``), so
the engine can bound the network that really runs, not an idealised one.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ivspec.floats import FLOAT32_TINY, FLOAT32_UNIT, FLOAT64_TINY, FLOAT64_UNIT, gamma


@dataclass(frozen=True, eq=False)
class AffineLayer:
    """``z = weight @ a + bias``, then ``relu(z)`` when ``relu`` is set.

    Rounding contract, for every input vector ``a`` that onnxruntime feeds this
    layer (the rounded output of the layer before)::

        |onnx(a) - (weight @ a + bias)| <= err_rel * (err_weight @ |a| + err_bias) + err_abs

    elementwise, where ``onnx(a)`` is the value onnxruntime computes for the
    ops this layer was built from (before the ReLU, which is exact). For one
    Gemm or MatMul+Add of inner size n, ``err_weight = |weight|``,
    ``err_bias = |bias|`` and ``err_rel = gamma(n + 2, u)``; a layer fused from
    several ops carries the product of their absolute matrices instead.
    """

    weight: np.ndarray
    """(n_out, n_in) float64, exactly the model's values (composed where ops were fused)."""
    bias: np.ndarray
    """(n_out,) float64."""
    relu: bool
    """Whether a ReLU follows this affine map."""
    err_weight: np.ndarray
    """(n_out, n_in) float64, >= 0: magnitude of every rounding path from input to output."""
    err_bias: np.ndarray
    """(n_out,) float64, >= 0: magnitude of the constant paths."""
    err_rel: float
    """Relative error factor of onnxruntime's evaluation (a gamma_n)."""
    err_abs: float
    """Absolute slack per output for underflow (flush-to-zero)."""
    peak: float | None = None
    """Every value onnxruntime computes inside this layer (each op's output, each partial
    sum) is, before rounding, at most ``peak * max|a| + peak_bias`` in magnitude: how the
    engine tells where onnxruntime might overflow. None: the final paths' own bound (max
    row sum of ``err_weight``, max ``err_bias``), right for a single Gemm or MatMul + Add."""
    peak_bias: float | None = None

    def __post_init__(self) -> None:
        if self.peak is None:
            rows = self.err_weight.sum(axis=1) if self.err_weight.size else np.zeros(1)
            object.__setattr__(self, "peak", float(np.max(rows, initial=0.0)))
        if self.peak_bias is None:
            object.__setattr__(self, "peak_bias", float(np.max(self.err_bias, initial=0.0)))

    @property
    def n_in(self) -> int:
        return self.weight.shape[1]

    @property
    def n_out(self) -> int:
        return self.weight.shape[0]

    @classmethod
    def dense(
        cls, weight: np.ndarray, bias: np.ndarray, relu: bool, dtype: np.dtype
    ) -> AffineLayer:
        """One Gemm (or MatMul + Add) evaluated by onnxruntime in ``dtype``."""
        weight = np.asarray(weight, dtype=np.float64)
        bias = np.asarray(bias, dtype=np.float64)
        unit, tiny = _unit(dtype)
        n = weight.shape[1]
        return cls(
            weight=weight,
            bias=bias,
            relu=relu,
            err_weight=np.abs(weight),
            err_bias=np.abs(bias),
            err_rel=gamma(n + 2, unit),
            err_abs=(2 * n + 2) * tiny,  # each product and each partial sum may flush to zero
        )


def _unit(dtype: np.dtype) -> tuple[float, float]:
    dtype = np.dtype(dtype)
    if dtype == np.float32:
        return FLOAT32_UNIT, FLOAT32_TINY
    if dtype == np.float64:
        return FLOAT64_UNIT, FLOAT64_TINY
    raise ValueError(f"unsupported model precision {dtype}")


@dataclass(frozen=True, eq=False)
class Network:
    """A feed-forward ReLU network read from an ONNX file, with the file kept."""

    layers: tuple[AffineLayer, ...]
    onnx_bytes: bytes
    """The original file: counterexamples are confirmed by onnxruntime on these bytes."""
    input_name: str
    output_name: str
    input_shape: tuple[int | None, ...]
    """The ONNX input shape; None marks a symbolic dimension (usually the batch)."""
    output_shape: tuple[int | None, ...]
    dtype: np.dtype = field(default_factory=lambda: np.dtype(np.float32))
    """The precision onnxruntime computes in (float32 or float64)."""
    source: str | None = None
    """Path the network was read from, if any."""
    opset: int | None = None
    ops: tuple[str, ...] = ()
    """The ONNX op types found in the graph, sorted."""
    load_seconds: float | None = None
    """Seconds ``load_network`` took (reading, tracing, the onnxruntime check); None when
    the network was not loaded from ONNX."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "layers", tuple(self.layers))
        object.__setattr__(self, "dtype", np.dtype(self.dtype))
        if not self.layers:
            raise ValueError("a network needs at least one layer")
        for before, after in zip(self.layers, self.layers[1:], strict=False):
            if before.n_out != after.n_in:
                raise ValueError("consecutive layers do not fit together")

    @property
    def n_inputs(self) -> int:
        return self.layers[0].n_in

    @property
    def n_outputs(self) -> int:
        return self.layers[-1].n_out

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.onnx_bytes).hexdigest()

    def forward(self, x: np.ndarray) -> np.ndarray:
        """Exact-weight float64 evaluation of a batch (B, n_inputs) -> (B, n_outputs)."""
        a = np.atleast_2d(np.asarray(x, dtype=np.float64))
        for layer in self.layers:
            a = a @ layer.weight.T + layer.bias
            if layer.relu:
                a = np.maximum(a, 0.0)
        return a

    def run_onnx(self, x: np.ndarray) -> np.ndarray:
        """onnxruntime on the original file: (B, n_inputs) -> (B, n_outputs) as float64.

        Inputs are cast to the model's precision first; callers that confirm
        counterexamples must pass values already representable in it. They are fed in
        the type the file declares (a float32 model may take float64 and cast it).
        """
        session = _session(self.onnx_bytes)
        x = np.atleast_2d(np.asarray(x)).astype(self.dtype).astype(declared_input(session))
        batch = self.input_shape[0] if self.input_shape else 1
        if not self.input_shape:
            raise ValueError("a scalar input cannot be batched")
        if batch is None or batch <= 0:
            feed = x.reshape((x.shape[0], *[d or 1 for d in self.input_shape[1:]]))
            out = session.run([self.output_name], {self.input_name: feed})[0]
            return np.asarray(out, dtype=np.float64).reshape(x.shape[0], -1)
        rows = []
        shape = tuple(d or 1 for d in self.input_shape)
        for row in x:
            out = session.run([self.output_name], {self.input_name: row.reshape(shape)})[0]
            rows.append(np.asarray(out, dtype=np.float64).reshape(-1))
        return np.stack(rows)


def declared_input(session) -> np.dtype:
    """The element type a session's (only) input declares: float32 or float64."""
    return np.dtype(np.float64 if session.get_inputs()[0].type == "tensor(double)" else np.float32)


@lru_cache(maxsize=16)
def _session(onnx_bytes: bytes):
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.log_severity_level = 3
    return ort.InferenceSession(onnx_bytes, options, providers=["CPUExecutionProvider"])
