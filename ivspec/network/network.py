"""The network the engine bounds: dense affine layers, each followed by an activation.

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

ACTIVATIONS = (
    "identity",
    "relu",
    "leaky_relu",
    "clip",
    "hard_sigmoid",
    "tanh",
    "sigmoid",
    "softplus",
    "elu",
)
"""The activation kinds a layer may end with (``Activation.kind``)."""
FUNCTION_REL = 2.0**-44
"""What this module assumes of numpy's float64 ``tanh``, ``exp``, ``expm1`` and ``log1p``:
each result within ``FUNCTION_REL`` times its magnitude (plus ``FUNCTION_ABS``) of the
exact value. glibc's and numpy's own loops document 4 ulps or better (``2^-50``);
tests/network/test_activations.py checks the functions against mpmath."""
FUNCTION_ABS = 2.0**-1060
"""Absolute slack beside ``FUNCTION_REL``: results that underflow to subnormals or 0."""


def softmax_error(n: int) -> float:
    """What the bounds assume of onnxruntime's float32 Softmax (MLAS) over ``n`` values:
    each output within ``softmax_error(n)`` of its magnitude, plus ``SOFTMAX_ABS``, of the
    exact softmax of ``t = fl(y - max y)``, the shifted logits as it computes them. Twice
    a rounding budget: 8 ulps for its exp (onnxruntime's Exp op: 0.87), ``gamma_n`` for
    the sum, two for the reciprocal and the product: ``2 (10 + n) 2^-24``. Measured at most
    ``5.5 * 2^-24`` on random rows of 2 to 33 values (this gives 24 to 86);
    tests/network/test_heads.py checks a quarter of it. Not an exhaustive sweep
    (docs/soundness.md §10)."""
    return 2.0 * (10 + n) * 2.0**-24


SOFTMAX_ABS = 2.0**-100
"""Absolute slack beside ``SOFTMAX_REL``: outputs that underflow or are flushed."""
_APPROXIMATED = {"tanh": "Tanh", "sigmoid": "Sigmoid", "softplus": "Softplus", "elu": "Elu"}
"""Kinds onnxruntime computes with approximations (``ivspec.network.ort_error``)."""


@dataclass(frozen=True)
class Activation:
    """The elementwise function ``g`` a layer applies after its affine map.

    ``identity``; ``relu``; ``leaky_relu`` (``z`` for ``z >= 0``, else ``alpha z``; any
    ``alpha``); ``clip`` (``min(max(z, low), high)``, ``low <= high``); ``hard_sigmoid``
    (``max(0, min(1, alpha z + beta))``, ``alpha > 0``); ``tanh``; ``sigmoid``;
    ``softplus`` (``log(1 + e^z)``); ``elu`` (``z`` for ``z >= 0``, else
    ``alpha (e^z - 1)``, ``alpha > 0``). The parameters are the model's own (float32
    attributes, so exact in both precisions).
    """

    kind: str = "identity"
    alpha: float = 0.0
    """LeakyRelu's slope below 0; HardSigmoid's slope; Elu's scale below 0."""
    beta: float = 0.0
    """HardSigmoid's offset."""
    low: float = -np.inf
    """Clip's lower end."""
    high: float = np.inf
    """Clip's upper end."""

    def __post_init__(self) -> None:
        if self.kind not in ACTIVATIONS:
            raise ValueError(f"unknown activation {self.kind!r} (expected one of {ACTIVATIONS})")
        for name in ("alpha", "beta", "low", "high"):
            object.__setattr__(self, name, float(getattr(self, name)))
        if not (np.isfinite(self.alpha) and np.isfinite(self.beta)):
            raise ValueError("activation parameters must be finite")
        if self.kind == "clip" and not self.low <= self.high:
            raise ValueError("clip needs low <= high")
        if self.kind in ("hard_sigmoid", "elu") and not self.alpha > 0:
            raise ValueError(f"{self.kind} needs alpha > 0")

    @property
    def is_relu(self) -> bool:
        return self.kind == "relu"

    @property
    def is_identity(self) -> bool:
        return self.kind == "identity"

    @property
    def piecewise_linear(self) -> bool:
        """Whether ``g`` is piecewise linear (exact up to one or two roundings in onnxruntime)."""
        return self.kind not in _APPROXIMATED

    @property
    def ort_op(self) -> str | None:
        """The onnxruntime op whose measured error ``output_error`` uses, if any."""
        return _APPROXIMATED.get(self.kind)

    def describe(self) -> str:
        """A short name with the parameters: ``leaky_relu(alpha=0.01)``, ``clip[0, 6]``."""
        if self.kind in ("leaky_relu", "elu"):
            return f"{self.kind}(alpha={self.alpha:g})"
        if self.kind == "hard_sigmoid":
            return f"hard_sigmoid(alpha={self.alpha:g}, beta={self.beta:g})"
        if self.kind == "clip":
            return f"clip[{self.low:g}, {self.high:g}]"
        return self.kind

    @property
    def lipschitz(self) -> float:
        """A Lipschitz constant of ``g``."""
        if self.kind in ("leaky_relu", "elu"):
            return max(1.0, abs(self.alpha))
        if self.kind == "hard_sigmoid":
            return self.alpha
        if self.kind == "sigmoid":
            return 0.25
        return 1.0

    def __call__(self, z: np.ndarray) -> np.ndarray:
        """``g(z)`` in float64 (the exact function up to ``forward_error``)."""
        z = np.asarray(z, dtype=np.float64)
        kind = self.kind
        if kind == "identity":
            return z
        if kind == "relu":
            return np.maximum(z, 0.0)
        if kind == "leaky_relu":
            return np.where(z >= 0.0, z, self.alpha * z)
        if kind == "clip":
            return np.minimum(np.maximum(z, self.low), self.high)
        if kind == "hard_sigmoid":
            return np.maximum(np.minimum(self.alpha * z + self.beta, 1.0), 0.0)
        if kind == "tanh":
            return np.tanh(z)
        if kind == "softplus":
            return softplus(z)
        if kind == "elu":
            return elu(z, self.alpha)
        return sigmoid(z)

    def derivative(self, z: np.ndarray) -> np.ndarray:
        """``g'(z)`` in float64 (a one-sided one at the kinks): for gradients, not bounds."""
        z = np.asarray(z, dtype=np.float64)
        kind = self.kind
        if kind == "identity":
            return np.ones_like(z)
        if kind == "relu":
            return (z > 0.0).astype(np.float64)
        if kind == "leaky_relu":
            return np.where(z >= 0.0, 1.0, self.alpha)
        if kind == "clip":
            return ((z > self.low) & (z < self.high)).astype(np.float64)
        if kind == "hard_sigmoid":
            v = self.alpha * z + self.beta
            return np.where((v > 0.0) & (v < 1.0), self.alpha, 0.0)
        if kind == "tanh":
            return 1.0 - np.tanh(z) ** 2
        if kind == "softplus":
            return sigmoid(z)
        if kind == "elu":
            with np.errstate(over="ignore"):
                return np.where(z >= 0.0, 1.0, self.alpha * np.exp(np.minimum(z, 0.0)))
        s = sigmoid(z)
        return s * (1.0 - s)

    def forward_error(self, z: np.ndarray, value: np.ndarray) -> np.ndarray:
        """A bound of ``|value - g(z)|`` for ``value = self(z)`` computed in float64."""
        z = np.abs(np.asarray(z, dtype=np.float64))
        kind = self.kind
        if kind in ("identity", "relu", "clip"):
            return np.zeros_like(z)
        if kind == "leaky_relu":
            return FLOAT64_UNIT * abs(self.alpha) * z + FLOAT64_TINY
        if kind == "hard_sigmoid":
            return 3.0 * FLOAT64_UNIT * (self.alpha * z + abs(self.beta)) + FLOAT64_TINY
        return 4.0 * FUNCTION_REL * np.abs(value) + FUNCTION_ABS

    def output_error(
        self, lo: np.ndarray, hi: np.ndarray, dtype: np.dtype, top: np.ndarray | None = None
    ) -> np.ndarray:
        """A bound of ``|onnx(z) - g(z)|`` for every value ``z`` of ``dtype`` in ``[lo, hi]``
        (elementwise), ``onnx`` being onnxruntime's evaluation of this activation op
        (docs/soundness.md §9); rounded up. ``top``: a known upper bound of ``|g|`` on the
        interval (the approximated kinds; else it is evaluated), for ``elu`` of ``|g|`` on
        its part below 0 (onnxruntime returns ``z`` itself above)."""
        lo = np.asarray(lo, dtype=np.float64)
        hi = np.asarray(hi, dtype=np.float64)
        unit, tiny = _unit(dtype)
        kind = self.kind
        if kind in ("identity", "relu", "clip"):  # max, min, copies: exact
            return np.zeros(np.broadcast(lo, hi).shape)
        with np.errstate(over="ignore", invalid="ignore"):
            if kind == "leaky_relu":
                # alpha z rounds once (below 0 only); a flushed product or input loses tiny
                below = np.maximum(-lo, 0.0)
                err = unit * abs(self.alpha) * below + 2.0 * (1.0 + abs(self.alpha)) * tiny
                return err * (1.0 + 4.0 * FLOAT64_UNIT)
            if kind == "hard_sigmoid":
                # alpha z + beta: two roundings (one with FMA); min/max are exact and move
                # nothing further; flushes of the product or the input lose tiny each
                top = np.maximum(np.abs(lo), np.abs(hi))
                err = gamma(2, unit) * (self.alpha * top + abs(self.beta))
                return (err + (2.0 + self.alpha) * tiny) * (1.0 + 8.0 * FLOAT64_UNIT)
            ulps, absolute = self.ort_bound(dtype)
            if top is None:  # |g| on [lo, hi] is at most its larger end (g monotone)
                ends = (np.minimum(lo, 0.0),) if kind == "elu" else (lo, hi)  # elu: below 0
                top = np.max([np.abs(self(end)) for end in ends], axis=0)
                top = top * (1.0 + 8.0 * FUNCTION_REL) + FUNCTION_ABS
            # ulp_at(v) = 2^(e - nmant) for 2^e <= |v|, so at most |v| 2^-nmant, or the
            # subnormal spacing: an upper bound (within 2x) of ulp_at on the interval
            info = np.finfo(dtype)
            spacing = np.maximum(top * 2.0**-info.nmant, 2.0 ** (info.minexp - info.nmant))
            err = np.minimum(ulps * spacing, absolute)
            err = np.where(np.isnan(err), np.inf, err * (1.0 + 4.0 * FLOAT64_UNIT))
            if kind == "elu":  # onnxruntime's Elu returns z itself for z >= 0
                err = np.where(lo >= 0.0, 0.0, err)
            return err

    def ort_bound(self, dtype: np.dtype) -> tuple[float, float]:
        """``(U, A)`` for the approximated kinds: onnxruntime's op is within
        ``min(U s, A)`` of ``g`` for every input, ``s`` any upper bound of
        ``max(|g| 2^-nmant, 2^(emin - nmant))`` (at least the ulp): ``error_bound(ort_op)``,
        for ``elu`` scaled to its ``alpha`` by ``elu_bound``."""
        from ivspec.network.ort_error import elu_bound, error_bound

        ulps, absolute = error_bound(self.ort_op, dtype)
        if self.kind == "elu":
            ulps, absolute = elu_bound(ulps, absolute, self.alpha)
        return ulps, absolute


IDENTITY = Activation("identity")
RELU = Activation("relu")


def softplus(z: np.ndarray) -> np.ndarray:
    """``log(1 + e^z)`` in float64, without overflow: ``max(z, 0) + log1p(e^-|z|)``
    (relative error at most ``3 FUNCTION_REL``: exp's, log1p's and the sum's)."""
    z = np.asarray(z, dtype=np.float64)
    return np.maximum(z, 0.0) + np.log1p(np.exp(-np.abs(z)))


def elu(z: np.ndarray, alpha: float) -> np.ndarray:
    """``z`` for ``z >= 0``, else ``alpha (e^z - 1)`` by ``expm1``, in float64 (relative
    error below 0 at most ``2 FUNCTION_REL``: expm1's and the product's)."""
    z = np.asarray(z, dtype=np.float64)
    return np.where(z >= 0.0, z, alpha * np.expm1(np.minimum(z, 0.0)))


def sigmoid(z: np.ndarray) -> np.ndarray:
    """The logistic function in float64, without overflow: ``1 / (1 + e^-z)`` for ``z >= 0``,
    ``e^z / (1 + e^z)`` below (relative error a few ``FUNCTION_REL``)."""
    z = np.asarray(z, dtype=np.float64)
    e = np.exp(-np.abs(z))
    return np.where(z >= 0.0, 1.0 / (1.0 + e), e / (1.0 + e))


@dataclass(frozen=True, eq=False)
class AffineLayer:
    """``z = weight @ a + bias``, then ``activation(z)``.

    Rounding contract, for every input vector ``a`` that onnxruntime feeds this
    layer (the rounded output of the layer before)::

        |onnx(a) - (weight @ a + bias)| <= err_rel * (err_weight @ |a| + err_bias) + err_abs

    elementwise, where ``onnx(a)`` is the value onnxruntime computes for the
    ops this layer was built from (before the activation, whose own error is
    ``Activation.output_error``). For one
    Gemm or MatMul+Add of inner size n, ``err_weight = |weight|``,
    ``err_bias = |bias|`` and ``err_rel = gamma(n + 2, u)``; a layer fused from
    several ops carries the product of their absolute matrices instead.
    """

    weight: np.ndarray
    """(n_out, n_in) float64, exactly the model's values (composed where ops were fused)."""
    bias: np.ndarray
    """(n_out,) float64."""
    activation: Activation
    """What follows the affine map (``IDENTITY`` for nothing; ``True``/``False`` are read as
    ``RELU``/``IDENTITY``)."""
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
        if isinstance(self.activation, (bool, np.bool_)):
            object.__setattr__(self, "activation", RELU if self.activation else IDENTITY)
        if not isinstance(self.activation, Activation):
            raise TypeError("activation must be an Activation")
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

    @property
    def relu(self) -> bool:
        """Whether the activation is ReLU."""
        return self.activation.kind == "relu"

    @classmethod
    def dense(
        cls,
        weight: np.ndarray,
        bias: np.ndarray,
        activation: Activation | bool,
        dtype: np.dtype,
    ) -> AffineLayer:
        """One Gemm (or MatMul + Add) evaluated by onnxruntime in ``dtype``, then
        ``activation`` (``True``: ReLU, ``False``: none)."""
        weight = np.asarray(weight, dtype=np.float64)
        bias = np.asarray(bias, dtype=np.float64)
        unit, tiny = _unit(dtype)
        n = weight.shape[1]
        return cls(
            weight=weight,
            bias=bias,
            activation=activation,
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
    """A feed-forward network read from an ONNX file, with the file kept."""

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
    head: str | None = None
    """``"Softmax"`` or ``"LogSoftmax"`` when the model ends with one: the layers then
    compute its input, the logits, and the model's outputs are the head of them. The
    engine bounds decisions on the logits (docs/soundness.md §10)."""

    def __post_init__(self) -> None:
        if self.head not in (None, *HEADS):
            raise ValueError(f"unknown head {self.head!r} (expected one of {HEADS})")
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
        """Exact-weight float64 evaluation of a batch (B, n_inputs) -> (B, n_outputs): the
        model's outputs (through its head, if it has one)."""
        return apply_head(self.head, self.logits(x))

    def logits(self, x: np.ndarray) -> np.ndarray:
        """The layers' float64 evaluation: the outputs, or the head's input if there is one."""
        a = np.atleast_2d(np.asarray(x, dtype=np.float64))
        for layer in self.layers:
            a = layer.activation(a @ layer.weight.T + layer.bias)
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


HEADS = ("Softmax", "LogSoftmax")
"""The last ops a network may end with (``Network.head``)."""


def apply_head(head: str | None, y: np.ndarray) -> np.ndarray:
    """``head`` of logits ``y`` (B, n) in float64 (shifted by the row maximum first)."""
    if head is None:
        return y
    with np.errstate(over="ignore", invalid="ignore"):
        t = y - y.max(axis=1, keepdims=True)
        if head == "LogSoftmax":
            return t - np.log(np.exp(t).sum(axis=1, keepdims=True))
        e = np.exp(t)
        return e / e.sum(axis=1, keepdims=True)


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
