"""The ONNX ops the loader understands, traced symbolically.

Every tensor of the graph becomes a :class:`Traced` value: an affine function
``lin . a + const`` of the current layer input ``a`` (the network input, or
the output of the last activation), or a constant when ``lin`` is None. Beside the
exact value it carries what the rounding contract of
:class:`~ivspec.network.network.AffineLayer` needs (docs/network.md):

- ``abs_lin``, ``abs_const``: the sums of the magnitudes of every path from
  the layer input (resp. from the model's constants) to each element;
- ``ftz``: an absolute slack for underflow, per element;
- ``rounds``: roundings in the model's precision along the worst path;
- ``rounds64``: roundings of the float64 arithmetic that composes the weights.

Each handler below implements one op on these values; a handler refuses
(``ctx.refuse``) anything it cannot represent exactly.

Memory stays linear in the model's size: until the first ``MatMul``/``Gemm`` of
a layer, ``lin`` is a :class:`Gather` (every element one scaled copy of one
input element), never a dense identity; a dense ``lin`` is made only by a
matrix product, as large as its weight; where composing two products would
grow the matrix, the loader closes the layer first (``Context.split``).

Shapes are traced with every symbolic dimension as 1. A leading symbolic one is
the batch: ``Traced.batch`` follows its axis through the relabelling ops and the
products, so that ``Shape`` can fold it into reshape targets soundly
(``Traced.batch_entries``, the entries of a shape computation that are the batch
size). Constant shape computations (``Shape``, ``Gather``, ``Slice``, ``Concat``,
``ConstantOfShape``, ``Cast`` between integer types) are folded exactly.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

ELEMENTWISE_ROUNDS = 2
"""Roundings counted for one elementwise op (Div may become Mul by a rounded reciprocal)."""
BATCHNORM_ROUNDS = 10
"""Roundings counted for a BatchNormalization (eps, sqrt, divisions, scale, shift, folding)."""
BATCHNORM_ROUNDS64 = 8
"""float64 roundings of folding one BatchNormalization."""
UNTRACKED = -1
"""``Traced.batch`` of a tensor whose runtime shape is no longer known for every batch size
(an op merged, contracted or broadcast the batch axis): ``Shape`` refuses it."""


@dataclass(frozen=True, eq=False)
class Gather:
    """A linear map that copies and scales: ``out.flat[i] = scale.flat[i] * a[src.flat[i]]``.

    Its path magnitudes are ``|scale|`` (one path per element), so it needs no ``abs_lin``.
    """

    src: np.ndarray
    """int64, the tensor's shape: which element of the layer input each element copies."""
    scale: np.ndarray
    """float64, the tensor's shape."""
    n: int
    """Size of the layer input."""

    @property
    def size(self) -> int:
        return int(self.src.size)

    def reshape(self, shape) -> Gather:
        return Gather(self.src.reshape(shape), self.scale.reshape(shape), self.n)

    def scaled(self, factor) -> Gather:
        return Gather(self.src, self.scale * factor, self.n)

    def injective(self) -> bool:
        return np.unique(self.src).size == self.src.size


@dataclass(frozen=True, eq=False)
class Traced:
    """One tensor of the graph: ``lin . a + const`` (or a constant) with its error bookkeeping."""

    shape: tuple[int, ...]
    """Concrete shape (symbolic dimensions traced as 1)."""
    const: np.ndarray
    """``shape``: the constant part, float64 (int64 for integer tensors)."""
    lin: np.ndarray | Gather | None = None
    """``(n_a, *shape)`` float64, or a :class:`Gather`: the linear part in the layer input;
    None for a constant."""
    abs_lin: np.ndarray | None = None
    """``(n_a, *shape)`` >= 0: path magnitudes from the layer input (None for a Gather)."""
    abs_const: np.ndarray | None = None
    """``shape`` >= 0: path magnitudes of the constants (>= ``|const|``)."""
    ftz: np.ndarray | None = None
    """``shape`` >= 0: absolute underflow slack accumulated so far."""
    rounds: int = 0
    rounds64: int = 0
    base: int = -1
    """Index of the layer input ``lin`` refers to; -1 for constants."""
    integer: bool = False
    """An integer tensor (shapes, axes): usable only as an op's static argument."""
    dtype: np.dtype | None = None
    """The ONNX element type of a constant as numpy sees it (float32, float64, int64...);
    for a tensor that depends on the input, None (the model's precision), or float64 for
    the network input before the Cast that rounds it to a float32 model's precision."""
    batch: int | None = None
    """For a tensor that depends on the input: the axis of the input's symbolic batch
    dimension (traced as 1; every batch row is the traced function of its input row),
    None when the input has none, or ``UNTRACKED``. Always None for a constant."""
    batch_entries: np.ndarray | None = None
    """For an integer constant: bool, ``shape``, True where the entry is the batch size
    (``const`` holds 1 there, as traced); None when no entry is."""
    touched: bool = False
    """Whether an arithmetic op was applied since the layer input (reshapes do not count)."""
    peak: float = 0.0
    """Largest path magnitude per unit of ``max|a|`` of any tensor since the layer input."""
    peak_bias: float = 0.0
    """Largest constant path magnitude of any tensor since the layer input."""

    def with_peak(self) -> Traced:
        """``self`` with ``peak``, ``peak_bias`` raised to cover its own elements."""
        if self.lin is None or not self.abs_const.size:
            return self
        if self.gathered:
            lin = float(np.max(np.abs(self.lin.scale)))
        else:
            lin = float(np.max(self.abs_lin.reshape(self.n_a, -1).sum(axis=0)))
        return replace(
            self,
            peak=max(self.peak, lin),
            peak_bias=max(self.peak_bias, float(np.max(self.abs_const))),
        )

    @property
    def is_const(self) -> bool:
        return self.lin is None

    @property
    def n_a(self) -> int:
        if self.lin is None:
            return 0
        return self.lin.n if isinstance(self.lin, Gather) else self.lin.shape[0]

    @property
    def gathered(self) -> bool:
        return isinstance(self.lin, Gather)

    def mag(self) -> np.ndarray:
        return self.abs_const if self.abs_const is not None else np.abs(self.const)


def is_exact_copy(t: Traced) -> bool:
    """Whether ``t`` is distinct input elements times +-1 and nothing else, so composing
    with it (scaling it, or a matrix product) is exact in float64."""
    if not t.gathered or t.rounds64 or np.any(t.const):
        return False
    return bool(np.all(np.abs(t.lin.scale) == 1.0)) and t.lin.injective()


def constant(value: np.ndarray) -> Traced:
    """A model constant (initializer or Constant node): exact, no rounding yet."""
    value = np.asarray(value)
    if value.dtype.kind == "f":
        as64 = value.astype(np.float64)
        return Traced(
            value.shape, as64, abs_const=np.abs(as64), ftz=np.zeros(value.shape), dtype=value.dtype
        )
    if value.dtype.kind in "iub":
        return Traced(value.shape, value.astype(np.int64), integer=True, dtype=value.dtype)
    return Traced(value.shape, np.zeros(value.shape), integer=True, dtype=value.dtype)


def layer_input(shape: tuple[int, ...], base: int, batch: int | None = None) -> Traced:
    """The identity function of a fresh layer input of ``shape`` (linear in its size), its
    batch axis ``batch`` (see ``Traced.batch``)."""
    n = int(np.prod(shape, dtype=np.int64))
    lin = Gather(np.arange(n, dtype=np.int64).reshape(shape), np.ones(shape), n)
    return Traced(
        shape,
        np.zeros(shape),
        lin=lin,
        abs_const=np.zeros(shape),
        ftz=np.zeros(shape),
        base=base,
        peak=1.0,
        batch=batch,
    )


class Context:
    """What a handler knows about the node and the model; ``refuse`` raises."""

    def __init__(
        self,
        refuse: Callable[[str], Exception],
        dtype: np.dtype,
        opset: int,
        attrs: dict,
        tiny: float,
        reserve: Callable[[int], None] | None = None,
        split: Callable[[Traced], Traced] | None = None,
        elements: Callable[[int], None] | None = None,
    ) -> None:
        self._refuse = refuse
        self.dtype = dtype
        self.opset = opset
        self.attrs = attrs
        self.tiny = tiny
        self._reserve = reserve
        self._split = split
        self._elements = elements

    def refuse(self, reason: str) -> Exception:
        return self._refuse(reason)

    def reserve(self, entries: int) -> None:
        """Called before a dense array of ``entries`` float64 values is made; may raise."""
        if self._reserve is not None:
            self._reserve(int(entries))

    def elements(self, count: int) -> None:
        """Called before a tensor of ``count`` elements is made; may raise."""
        if self._elements is not None:
            self._elements(int(count))

    def split(self, t: Traced) -> Traced:
        """Close the layer at the operand ``t`` (an affine layer, no ReLU) and return the
        fresh layer input that replaces it; ``t`` itself where the loader cannot."""
        return t if self._split is None else self._split(t)

    def weight(self, t: Traced, what: str) -> Traced:
        """``t`` as a constant float operand in the model's precision, or refuse."""
        if not t.is_const:
            raise self.refuse(
                f"its {what} depends on the network input; only constant weights are supported"
            )
        if t.integer or t.dtype is None or np.dtype(t.dtype) != self.dtype:
            raise self.refuse(
                f"its {what} has element type {t.dtype}, the model computes in {self.dtype}"
            )
        if not np.all(np.isfinite(t.const)):
            raise self.refuse(f"its {what} holds a non-finite value")
        values = np.abs(np.asarray(t.const))
        if np.any((values > 0) & (values < np.finfo(self.dtype).tiny)):
            # onnxruntime may treat subnormal operands as zero (denormals-are-zero), which
            # the per-layer rounding bound does not cover.
            raise self.refuse(
                f"its {what} holds subnormal values, which onnxruntime may "
                "read as zero; round them to zero in the model"
            )
        return t

    def ints(self, t: Traced, what: str) -> list[int]:
        """A constant integer tensor's entries, none of them the batch size; or refuse."""
        if not t.is_const or not t.integer:
            raise self.refuse(f"its {what} must be a constant integer tensor")
        if t.batch_entries is not None:
            raise self.refuse(
                f"its {what} depends on the batch size (it is computed from a Shape); only "
                "a Reshape target may hold the batch size"
            )
        return [int(v) for v in np.asarray(t.const).reshape(-1)]


# --- relabelling ops: exact, they only change the shape -------------------------------------


def reshape(t: Traced, shape: Sequence[int], batch: int | None = UNTRACKED) -> Traced:
    """``t`` relabelled to ``shape`` in row-major order; ``batch``: where the batch axis
    goes (a tensor that depends on the input and has one; ``UNTRACKED`` when unsure)."""
    shape = tuple(int(d) for d in shape)
    if t.lin is None:
        entries = t.batch_entries
        return replace(
            t,
            shape=shape,
            const=t.const.reshape(shape),
            abs_const=None if t.abs_const is None else t.abs_const.reshape(shape),
            ftz=None if t.ftz is None else t.ftz.reshape(shape),
            batch_entries=None if entries is None else entries.reshape(shape),
        )
    batch = None if t.batch is None else (UNTRACKED if t.batch == UNTRACKED else batch)
    n = t.n_a
    if t.gathered:
        return replace(
            t,
            shape=shape,
            const=t.const.reshape(shape),
            lin=t.lin.reshape(shape),
            abs_const=t.abs_const.reshape(shape),
            ftz=t.ftz.reshape(shape),
            batch=batch,
        )
    return replace(
        t,
        shape=shape,
        const=t.const.reshape(shape),
        lin=t.lin.reshape((n, *shape)),
        abs_lin=t.abs_lin.reshape((n, *shape)),
        abs_const=t.abs_const.reshape(shape),
        ftz=t.ftz.reshape(shape),
        batch=batch,
    )


def _row_axis(old: Sequence[int], k: int, new: Sequence[int], j: int | None) -> int:
    """``j`` when relabelling ``old`` (batch on axis ``k``) as ``new`` keeps every batch
    row whole, on axis ``j`` of ``new``, for every batch size; else ``UNTRACKED``."""
    if j is None or not 0 <= j < len(new) or new[j] != 1:
        return UNTRACKED
    before_old = int(np.prod(old[:k], dtype=np.int64))
    return j if int(np.prod(new[:j], dtype=np.int64)) == before_old else UNTRACKED


def _pad_rank(t: Traced, rank: int) -> Traced:
    if len(t.shape) >= rank:
        return t
    pad = rank - len(t.shape)
    batch = t.batch + pad if t.batch is not None and t.batch >= 0 else t.batch
    return reshape(t, (1,) * pad + t.shape, batch)


def _broadcast(ctx: Context, t: Traced, shape: tuple[int, ...]) -> Traced:
    """``t`` (rank already padded) broadcast to ``shape``; exact copies of elements."""
    if t.shape == shape:
        return t
    ctx.elements(int(np.prod(shape, dtype=np.int64)))
    n = t.n_a
    if t.batch is not None and t.batch >= 0 and shape[t.batch] != 1:
        t = replace(t, batch=UNTRACKED)  # its batch axis (traced as 1) broadcast to a constant's
    if t.gathered:
        lin = Gather(np.broadcast_to(t.lin.src, shape), np.broadcast_to(t.lin.scale, shape), n)
        return replace(
            t,
            shape=shape,
            const=np.broadcast_to(t.const, shape),
            lin=lin,
            abs_const=np.broadcast_to(t.mag(), shape),
            ftz=np.broadcast_to(t.ftz, shape),
        )
    if t.lin is not None:
        ctx.reserve(n * int(np.prod(shape, dtype=np.int64)))
    return replace(
        t,
        shape=shape,
        const=np.broadcast_to(t.const, shape),
        lin=None if t.lin is None else np.broadcast_to(t.lin, (n, *shape)),
        abs_lin=None if t.abs_lin is None else np.broadcast_to(t.abs_lin, (n, *shape)),
        abs_const=np.broadcast_to(t.mag(), shape),
        ftz=np.broadcast_to(t.ftz if t.ftz is not None else np.zeros(t.shape), shape),
    )


# --- arithmetic ----------------------------------------------------------------------------


def _check_const_result(ctx: Context, value: np.ndarray) -> None:
    if not np.all(np.isfinite(value)):
        raise ctx.refuse("folding its constant operands overflows")
    small = (value != 0) & (np.abs(value) < 2 * ctx.tiny)
    if np.any(small):
        raise ctx.refuse("folding its constant operands underflows")


def elementwise(ctx: Context, kind: str, x: Traced, y: Traced) -> Traced:
    """``x kind y`` for kind in Add, Sub, Mul, Div, with numpy (= ONNX) broadcasting."""
    for t, what in ((x, "first operand"), (y, "second operand")):
        if t.is_const:
            ctx.weight(t, what)
    if not x.is_const and not y.is_const:
        raise ctx.refuse(
            "both operands depend on the network input; only an affine op "
            "with a constant operand is supported"
        )
    rank = max(len(x.shape), len(y.shape))
    x, y = _pad_rank(x, rank), _pad_rank(y, rank)
    try:
        shape = tuple(np.broadcast_shapes(x.shape, y.shape))
    except ValueError:
        raise ctx.refuse(f"operand shapes {x.shape} and {y.shape} do not broadcast") from None
    x, y = _broadcast(ctx, x, shape), _broadcast(ctx, y, shape)
    tiny2 = ELEMENTWISE_ROUNDS * ctx.tiny

    if x.is_const and y.is_const:
        if kind == "Add":
            value, mag = x.const + y.const, x.mag() + y.mag()
        elif kind == "Sub":
            value, mag = x.const - y.const, x.mag() + y.mag()
        elif kind == "Mul":
            value, mag = x.const * y.const, x.mag() * y.mag()
        else:
            _check_divisor(ctx, y)
            value, mag = x.const / y.const, x.mag() / np.abs(y.const)
        _check_const_result(ctx, value)
        return Traced(
            shape,
            value,
            abs_const=mag,
            ftz=np.zeros(shape),
            dtype=x.dtype,
            rounds=x.rounds + y.rounds + ELEMENTWISE_ROUNDS,
            rounds64=x.rounds64 + y.rounds64 + 1,
        )

    var, c = (x, y) if y.is_const else (y, x)
    rounds = var.rounds + c.rounds + ELEMENTWISE_ROUNDS
    # float64: adding to a zero constant, or scaling the identity, is exact
    exact = (
        (not np.any(var.const) or not np.any(c.const))
        if kind in ("Add", "Sub")
        else kind == "Mul" and is_exact_copy(var)
    )
    rounds64 = var.rounds64 + c.rounds64 + (0 if exact else 1)
    if kind in ("Add", "Sub"):
        negate = kind == "Sub" and var is y  # c - var
        sign = -1.0 if negate else 1.0
        if kind == "Add":
            const = var.const + c.const
        elif negate:
            const = c.const - var.const
        else:
            const = var.const - c.const
        lin = var.lin.scaled(sign) if var.gathered else sign * var.lin
        return replace(
            var,
            const=const,
            lin=lin,
            abs_lin=var.abs_lin,
            abs_const=var.abs_const + c.mag(),
            ftz=var.ftz + tiny2,
            rounds=rounds,
            rounds64=rounds64,
            touched=True,
        )
    if kind == "Mul":
        m = c.mag()
        lin, abs_lin = _scale_lin(var, c.const, m)
        return replace(
            var,
            const=var.const * c.const,
            lin=lin,
            abs_lin=abs_lin,
            abs_const=var.abs_const * m,
            ftz=var.ftz * m + tiny2,
            rounds=rounds,
            rounds64=rounds64,
            touched=True,
        )
    if var is y:
        raise ctx.refuse("it divides by a tensor that depends on the network input")
    _check_divisor(ctx, c)
    a = np.abs(c.const)
    lin, abs_lin = _scale_lin(var, None, None, divisor=c.const)
    return replace(
        var,
        const=var.const / c.const,
        lin=lin,
        abs_lin=abs_lin,
        abs_const=var.abs_const / a,
        ftz=var.ftz / a + tiny2,
        rounds=rounds,
        rounds64=rounds64,
        touched=True,
    )


def _scale_lin(var: Traced, factor: np.ndarray, mag: np.ndarray, divisor: np.ndarray | None = None):
    """``(lin * factor, abs_lin * mag)``, or with ``divisor``: ``lin / divisor`` (numpy's
    rounding of the division, as the constant part gets) and ``abs_lin / |divisor|``."""
    if var.gathered:
        g = var.lin
        scale = g.scale / divisor if divisor is not None else g.scale * factor
        return Gather(g.src, scale, g.n), None
    if divisor is not None:
        return var.lin / divisor, var.abs_lin / np.abs(divisor)
    return var.lin * factor, var.abs_lin * mag


def _check_divisor(ctx: Context, c: Traced) -> None:
    a = np.abs(c.const)
    if np.any(a < 4 * ctx.tiny) or np.any(a > 1 / (4 * ctx.tiny)):
        raise ctx.refuse("its divisor is zero, subnormal or so large its reciprocal underflows")
    if not np.array_equal(c.mag(), a):
        raise ctx.refuse("its divisor was computed with cancellation; fold it before export")


def matmul(ctx: Context, x: Traced, y: Traced) -> Traced:
    """``x @ y`` (numpy matmul semantics) where exactly one side depends on the input."""
    if x.is_const and y.is_const:
        raise ctx.refuse("both operands are constants; fold them before export")
    if not x.is_const and not y.is_const:
        raise ctx.refuse(
            "both operands depend on the network input; only constant weights are supported"
        )
    if not x.is_const:
        w = ctx.weight(y, "second operand (the weight)")
        k = w.shape[0] if len(w.shape) == 1 else w.shape[-2]
        if len(x.shape) == 0 or x.shape[-1] != k:
            raise ctx.refuse(f"shapes {x.shape} and {w.shape} do not multiply")
        return _matmul(ctx, x, w, right=True, k=k)
    w = ctx.weight(x, "first operand (the weight)")
    k = w.shape[-1]
    kv = y.shape[0] if len(y.shape) == 1 else (y.shape[-2] if y.shape else None)
    if kv != k:
        raise ctx.refuse(f"shapes {w.shape} and {y.shape} do not multiply")
    return _matmul(ctx, y, w, right=False, k=k)


def _product_shape(ctx: Context, var_shape, w_shape, right: bool) -> tuple[int, ...]:
    try:
        a = np.lib.stride_tricks.as_strided(np.zeros(1), var_shape, [0] * len(var_shape))
        m = np.lib.stride_tricks.as_strided(np.zeros(1), w_shape, [0] * len(w_shape))
        return tuple(np.matmul(a, m).shape if right else np.matmul(m, a).shape)
    except ValueError:
        raise ctx.refuse(f"shapes {var_shape} and {w_shape} do not multiply") from None


def _product_batch(var: Traced, w_rank: int, out_shape, right: bool) -> int | None:
    """The batch axis of ``var @ w`` (``right``) or ``w @ var``, numpy matmul semantics."""
    a, rv, ro = var.batch, len(var.shape), len(out_shape)
    if a is None or a == UNTRACKED:
        return a
    contracted, kept = (rv - 1, rv - 2) if right else (rv - 2, rv - 1)
    if rv == 1 or a == contracted:
        return UNTRACKED
    if a == kept:  # the rows (right) or the columns (left) of var
        if w_rank == 1:
            return a if right else ro - 1
        return ro - 2 if right else ro - 1
    out = a if w_rank == 1 else a + ro - rv  # a stacking axis, broadcast against w's
    return out if out_shape[out] == 1 else UNTRACKED


def _grows(var: Traced, w: Traced, out_shape) -> bool:
    """Whether composing a dense ``var`` with ``w`` makes a matrix larger than both."""
    if var.gathered:
        return False
    out = var.n_a * int(np.prod(out_shape, dtype=np.int64))
    return out > max(var.lin.size, int(np.prod(w.shape, dtype=np.int64)))


def _matmul(ctx: Context, var: Traced, w: Traced, right: bool, k: int) -> Traced:
    out_shape = _product_shape(ctx, var.shape, w.shape, right)
    if _grows(var, w, out_shape):
        var = ctx.split(var)
    ctx.reserve(var.n_a * int(np.prod(out_shape, dtype=np.int64)))
    batch = _product_batch(var, len(w.shape), out_shape, right)
    wv, wm = w.const, w.mag()
    if len(var.shape) == 1:  # a vector: as a row (right) or a column (left)
        var = reshape(var, (1, k) if right else (k, 1), UNTRACKED)
    if wv.ndim == 1:
        wv, wm = (wv[:, None], wm[:, None]) if right else (wv[None, :], wm[None, :])
    exact = is_exact_copy(var)  # +-distinct copies of the input @ W: entries of W, exactly
    var = _pad_rank(var, wv.ndim)
    n = var.n_a

    def apply(a: np.ndarray, m: np.ndarray, stacked: bool) -> np.ndarray:
        out = np.matmul(a, m) if right else np.matmul(m, a)
        return out.reshape(((n,) if stacked else ()) + tuple(out_shape))

    if var.gathered:
        lin = _gather_product(var.lin, wv, right).reshape((n, *out_shape))
        abs_lin = _gather_product(Gather(var.lin.src, np.abs(var.lin.scale), n), wm, right).reshape(
            (n, *out_shape)
        )
    else:
        lin = apply(var.lin, wv, True)
        abs_lin = apply(var.abs_lin, wm, True)
    const = apply(var.const, wv, False)
    abs_const = apply(var.abs_const, wm, False)
    ftz = apply(var.ftz, wm, False) + (2 * k + 2) * ctx.tiny
    return replace(
        var,
        shape=tuple(out_shape),
        const=const,
        lin=lin,
        abs_lin=abs_lin,
        abs_const=abs_const,
        ftz=ftz,
        rounds=var.rounds + w.rounds + k + 1,
        rounds64=var.rounds64 + w.rounds64 + (0 if exact else k + 1),
        touched=True,
        batch=batch,
    )


def _gather_product(g: Gather, w: np.ndarray, right: bool) -> np.ndarray:
    """The dense ``(n, *product)`` linear part of ``G @ w`` (or ``w @ G``) for a Gather ``G``
    of rank >= 2, without writing ``G`` as a dense matrix: every product
    ``scale * w`` is added into the row of the input element it copies."""
    if right:  # (..., M, k) @ (..., k, m): contributions (..., M, k, m)
        terms = g.scale[..., :, :, None] * w[..., None, :, :]
        src = np.broadcast_to(g.src[..., :, :, None], terms.shape)
        out_shape = terms.shape[:-3] + (terms.shape[-3], terms.shape[-1])
        pos = np.arange(int(np.prod(out_shape, dtype=np.int64))).reshape(out_shape)
        pos = np.broadcast_to(pos[..., :, None, :], terms.shape)
    else:  # (..., m, k) @ (..., k, M): contributions (..., m, k, M)
        terms = w[..., :, :, None] * g.scale[..., None, :, :]
        src = np.broadcast_to(g.src[..., None, :, :], terms.shape)
        out_shape = terms.shape[:-3] + (terms.shape[-3], terms.shape[-1])
        pos = np.arange(int(np.prod(out_shape, dtype=np.int64))).reshape(out_shape)
        pos = np.broadcast_to(pos[..., :, None, :], terms.shape)
    size = int(np.prod(out_shape, dtype=np.int64))
    flat = (src * size + pos).reshape(-1)
    dense = np.bincount(flat, weights=terms.reshape(-1), minlength=g.n * size)
    return dense.reshape((g.n, *out_shape))


def gemm(ctx: Context, a: Traced, b: Traced, c: Traced | None) -> Traced:
    """``alpha * A' @ B' + beta * C``: ``A`` depends on the input, ``B`` and ``C`` are constant."""
    alpha = float(ctx.attrs.get("alpha", 1.0))
    beta = float(ctx.attrs.get("beta", 1.0))
    trans_a, trans_b = int(ctx.attrs.get("transA", 0)), int(ctx.attrs.get("transB", 0))
    if a.is_const:
        if not b.is_const:
            raise ctx.refuse(
                "its B input depends on the network input; only constant weights are supported"
            )
        raise ctx.refuse("all its inputs are constants; fold them before export")
    w = ctx.weight(b, "B input (the weight)")
    if len(a.shape) != 2 or len(w.shape) != 2:
        raise ctx.refuse(f"Gemm needs 2-D inputs, got {a.shape} and {w.shape}")
    out_rows = a.shape[1] if trans_a else a.shape[0]
    out_cols = w.shape[0] if trans_b else w.shape[1]
    if not a.gathered and a.n_a * out_rows * out_cols > max(a.lin.size, w.const.size):
        a = ctx.split(a)
    if trans_a:
        a = _transpose2(a)
    if trans_b:
        w = replace(w, shape=w.shape[::-1], const=w.const.T, abs_const=w.mag().T)
    k = a.shape[1]
    if w.shape[0] != k:
        raise ctx.refuse(f"shapes {a.shape} and {w.shape} do not multiply")
    out = _matmul(ctx, a, w, right=True, k=k)
    # k products and the bias: k + 1 terms, each rounded at most k + 2 times; alpha, beta once.
    rounds = out.rounds + 1 + (alpha != 1.0)
    rounds64 = out.rounds64 + (alpha != 1.0)
    if alpha != 1.0:  # out.lin is dense: a matrix product made it
        out = replace(
            out,
            const=out.const * alpha,
            lin=out.lin * alpha,
            abs_lin=out.abs_lin * abs(alpha),
            abs_const=out.abs_const * abs(alpha),
            ftz=out.ftz * abs(alpha) + ctx.tiny,
        )
    if c is not None:
        cc = ctx.weight(c, "C input (the bias)")
        try:
            cval = np.broadcast_to(cc.const, out.shape) * beta
            cmag = np.broadcast_to(cc.mag(), out.shape) * abs(beta)
        except ValueError:
            raise ctx.refuse(
                f"its bias of shape {cc.shape} does not broadcast to {out.shape}"
            ) from None
        rounds += cc.rounds + (beta != 1.0)
        rounds64 += cc.rounds64 + (beta != 1.0) + (1 if np.any(out.const) else 0)
        out = replace(
            out, const=out.const + cval, abs_const=out.abs_const + cmag, ftz=out.ftz + 2 * ctx.tiny
        )
    return replace(out, rounds=rounds, rounds64=rounds64)


def _transpose2(t: Traced) -> Traced:
    shape = t.shape[::-1]
    if t.batch is not None and t.batch >= 0:
        t = replace(t, batch=1 - t.batch)
    if t.gathered:
        return replace(
            t,
            shape=shape,
            const=t.const.T,
            lin=Gather(t.lin.src.T, t.lin.scale.T, t.lin.n),
            abs_const=t.abs_const.T,
            ftz=t.ftz.T,
        )
    return replace(
        t,
        shape=shape,
        const=t.const.T,
        lin=np.swapaxes(t.lin, 1, 2),
        abs_lin=np.swapaxes(t.abs_lin, 1, 2),
        abs_const=t.abs_const.T,
        ftz=t.ftz.T,
    )


def batchnorm(ctx: Context, x: Traced, params: Sequence[Traced]) -> Traced:
    """Inference BatchNormalization folded: ``s x + (B - mean s)``, ``s = scale/sqrt(var+eps)``."""
    if x.is_const:
        raise ctx.refuse("its input is a constant; fold it before export")
    if len(x.shape) < 2:
        raise ctx.refuse(f"its input needs a channel dimension, got shape {x.shape}")
    if int(ctx.attrs.get("training_mode", 0)):
        raise ctx.refuse("training_mode=1 is not inference")
    if int(ctx.attrs.get("spatial", 1)) == 0 and len(x.shape) != 2:
        raise ctx.refuse("spatial=0 is supported on 2-D inputs only")
    eps = float(ctx.attrs.get("epsilon", 1e-5))
    names = ("scale", "B", "mean", "var")
    ps = [ctx.weight(p, name) for p, name in zip(params, names, strict=False)]
    channels = x.shape[1]
    for p, name in zip(ps, names, strict=False):
        if p.const.size != channels:
            raise ctx.refuse(f"its {name} has {p.const.size} values for {channels} channels")
        if not np.array_equal(p.mag(), np.abs(p.const)):
            raise ctx.refuse(f"its {name} was computed with cancellation; fold it before export")
    scale, bias, mean, var = (p.const.reshape(-1) for p in ps)
    if np.any(var + eps <= 0):
        raise ctx.refuse("var + epsilon is not positive")
    s = scale / np.sqrt(var + eps)
    ms = mean * s
    for v in (s, ms):
        if np.any((v != 0) & (np.abs(v) < 2.0**20 * ctx.tiny)):
            raise ctx.refuse("its folded scale underflows")
    t = bias - ms
    view = (channels,) + (1,) * (len(x.shape) - 2)
    s_, t_ = s.reshape(view), t.reshape(view)
    sa = np.abs(s_)
    shift_mag = (np.abs(bias) + np.abs(ms)).reshape(view)
    rounds = x.rounds + sum(p.rounds for p in ps) + BATCHNORM_ROUNDS
    rounds64 = x.rounds64 + sum(p.rounds64 for p in ps) + BATCHNORM_ROUNDS64
    lin, abs_lin = _scale_lin(x, s_, sa)
    if x.gathered:  # s_ broadcasts over the channel axis: keep the tensor's shape
        lin = Gather(
            np.broadcast_to(x.lin.src, x.shape), np.broadcast_to(lin.scale, x.shape), x.n_a
        )
    return replace(
        x,
        const=x.const * s_ + t_,
        lin=lin,
        abs_lin=abs_lin,
        abs_const=x.abs_const * sa + shift_mag,
        ftz=x.ftz * sa + 4 * ctx.tiny,
        rounds=rounds,
        rounds64=rounds64,
        touched=True,
    )


# --- shape ops -----------------------------------------------------------------------------


def _tracked(t: Traced) -> bool:
    """Whether ``t`` depends on the input and its batch axis is known."""
    return not t.is_const and t.batch is not None and t.batch >= 0


def flatten(ctx: Context, x: Traced) -> Traced:
    rank = len(x.shape)
    axis = int(ctx.attrs.get("axis", 1))
    if axis < 0:
        axis += rank
    if not 0 <= axis <= rank:
        raise ctx.refuse(f"axis {ctx.attrs.get('axis')} is out of range for rank {rank}")
    outer = int(np.prod(x.shape[:axis], dtype=np.int64))
    out = (outer, int(np.prod(x.shape[axis:], dtype=np.int64)))
    batch = _row_axis(x.shape, x.batch, out, 0 if x.batch < axis else 1) if _tracked(x) else None
    return reshape(x, out, batch)


def reshape_op(ctx: Context, x: Traced, shape_t: Traced | None) -> Traced:
    if shape_t is None:
        if "shape" not in ctx.attrs:
            raise ctx.refuse("it has no target shape")
        target = [int(v) for v in ctx.attrs["shape"]]
        is_batch = [False] * len(target)
    else:
        if not shape_t.is_const or not shape_t.integer:
            raise ctx.refuse("its target shape must be a constant integer tensor")
        target = [int(v) for v in np.asarray(shape_t.const).reshape(-1)]
        entries = shape_t.batch_entries
        is_batch = [False] * len(target) if entries is None else entries.reshape(-1).tolist()
        if x.is_const and any(is_batch):
            raise ctx.refuse(
                "its target shape depends on the batch size, but its input is constant"
            )
    from_shape = any(is_batch)  # the target holds the batch size (computed from a Shape)
    allowzero = int(ctx.attrs.get("allowzero", 0))
    out = []
    for i, d in enumerate(target):
        if d == 0 and not allowzero:
            if i >= len(x.shape):
                raise ctx.refuse(f"target shape {target} copies a dimension that does not exist")
            out.append(x.shape[i])
            is_batch[i] = _tracked(x) and i == x.batch  # it copies the batch dimension
        else:
            out.append(d)
    size = int(np.prod(x.shape, dtype=np.int64))
    if out.count(-1) > 1:
        raise ctx.refuse(f"target shape {target} has more than one -1")
    free = out.index(-1) if -1 in out else None
    if free is not None:
        known = int(np.prod([d for d in out if d != -1], dtype=np.int64))
        if known == 0 or size % known:
            raise ctx.refuse(f"cannot reshape {x.shape} to {target}")
        out[free] = size // known
    if any(d < 0 for d in out) or int(np.prod(out, dtype=np.int64)) != size:
        raise ctx.refuse(f"cannot reshape {x.shape} to {target}")
    batch = None
    if _tracked(x):
        # the batch stays whole on the entry that is the batch size or, with none, on the
        # -1 (which then holds the batch size times its traced value)
        marked = [i for i, b in enumerate(is_batch) if b]
        j = (marked[0] if len(marked) == 1 else None) if marked else free
        batch = _row_axis(x.shape, x.batch, out, j)
    if from_shape and batch in (None, UNTRACKED):
        raise ctx.refuse(
            f"its target shape holds the batch size where the batch rows of {x.shape} (batch "
            "traced as 1) do not stay whole: the model would not act on each row alone"
        )
    return reshape(x, out, batch)


def _axes(ctx: Context, axes_t: Traced | None) -> list[int] | None:
    if ctx.opset >= 13:
        return None if axes_t is None else ctx.ints(axes_t, "axes")
    axes = ctx.attrs.get("axes")
    return None if axes is None else [int(a) for a in axes]


def squeeze(ctx: Context, x: Traced, axes_t: Traced | None) -> Traced:
    axes = _axes(ctx, axes_t)
    rank = len(x.shape)
    if axes is None:  # every unit dimension, the batch's (traced as 1) with them
        keep = [d for d in x.shape if d != 1]
        return reshape(x, keep, UNTRACKED)
    norm = sorted({a + rank if a < 0 else a for a in axes})
    if any(not 0 <= a < rank or x.shape[a] != 1 for a in norm):
        raise ctx.refuse(f"cannot squeeze axes {axes} of shape {x.shape}")
    batch = None
    if _tracked(x):
        batch = UNTRACKED if x.batch in norm else x.batch - sum(a < x.batch for a in norm)
    return reshape(x, [d for i, d in enumerate(x.shape) if i not in norm], batch)


def unsqueeze(ctx: Context, x: Traced, axes_t: Traced | None) -> Traced:
    axes = _axes(ctx, axes_t)
    if axes is None:
        raise ctx.refuse("it has no axes")
    rank = len(x.shape) + len(axes)
    norm = sorted({a + rank if a < 0 else a for a in axes})
    if len(norm) != len(axes) or any(not 0 <= a < rank for a in norm):
        raise ctx.refuse(f"cannot unsqueeze axes {axes} of shape {x.shape}")
    kept = [i for i in range(rank) if i not in norm]  # where x's own axes go
    dims = iter(x.shape)
    out = [1 if i in norm else next(dims) for i in range(rank)]
    return reshape(x, out, kept[x.batch] if _tracked(x) else None)


# --- constant shape computations: folded exactly --------------------------------------------


def _int_constant(values, entries=None, dtype=np.int64) -> Traced:
    values = np.asarray(values, dtype=np.int64)
    marked = None if entries is None or not np.any(entries) else np.asarray(entries, dtype=bool)
    return Traced(values.shape, values, integer=True, dtype=np.dtype(dtype), batch_entries=marked)


def _map_constant(t: Traced, fn: Callable[[np.ndarray], np.ndarray]) -> Traced:
    """A constant ``t`` with ``fn`` (an indexing) applied to its values and bookkeeping."""
    const = fn(t.const)
    entries = None if t.batch_entries is None else fn(t.batch_entries)
    return replace(
        t,
        shape=tuple(const.shape),
        const=const,
        abs_const=None if t.abs_const is None else fn(t.abs_const),
        ftz=None if t.ftz is None else fn(t.ftz),
        batch_entries=entries if entries is not None and np.any(entries) else None,
    )


def _constant_data(ctx: Context, t: Traced, op: str) -> None:
    if not t.is_const:
        raise ctx.refuse(
            f"its data depends on the network input; {op} is supported on constants only "
            "(the shape computations exporters put around a network)"
        )


def shape_of(ctx: Context, x: Traced) -> Traced:
    """``Shape``: ``x``'s dimensions as a constant, the batch dimension's entry marked."""
    if x.batch == UNTRACKED:
        raise ctx.refuse(
            "the shape of its input depends on the batch size in a way ivspec does not "
            "track (an op before it merged, contracted or broadcast the batch axis)"
        )
    rank = len(x.shape)
    start = int(ctx.attrs.get("start", 0))
    end = int(ctx.attrs.get("end", rank))
    entries = np.zeros(rank, dtype=bool)
    if _tracked(x):
        entries[x.batch] = True
    # ONNX: a negative start or end counts from the back, then both clamp to [0, rank]:
    # Python's slicing
    return _int_constant(np.array(x.shape, dtype=np.int64)[start:end], entries[start:end])


def gather(ctx: Context, data: Traced, indices: Traced) -> Traced:
    """``Gather`` on a constant: ``numpy.take`` (negative indices count from the back)."""
    _constant_data(ctx, data, "Gather")
    idx = np.asarray(ctx.ints(indices, "indices"), dtype=np.int64).reshape(indices.shape)
    rank = len(data.shape)
    axis = int(ctx.attrs.get("axis", 0))
    axis = axis + rank if axis < 0 else axis
    if not 0 <= axis < rank:
        raise ctx.refuse(f"axis {ctx.attrs.get('axis', 0)} is out of range for rank {rank}")
    n = data.shape[axis]
    if np.any((idx < -n) | (idx >= n)):
        raise ctx.refuse(f"an index is out of range for axis {axis} of size {n}")
    idx = np.where(idx < 0, idx + n, idx)
    ctx.elements(int(np.prod(data.shape[:axis] + idx.shape + data.shape[axis + 1 :])))
    return _map_constant(data, lambda a: np.take(a, idx, axis=axis))


def concat(ctx: Context, parts: Sequence[Traced]) -> Traced:
    """``Concat`` of constants."""
    for t in parts:
        _constant_data(ctx, t, "Concat")
    if len({(t.integer, np.dtype(t.dtype)) for t in parts}) > 1:
        raise ctx.refuse("its inputs have different element types")
    rank = len(parts[0].shape)
    if "axis" not in ctx.attrs or rank == 0:
        raise ctx.refuse("it has no axis" if rank else "its inputs are scalars")
    axis = int(ctx.attrs["axis"])
    axis = axis + rank if axis < 0 else axis
    if not 0 <= axis < rank or any(len(t.shape) != rank for t in parts):
        raise ctx.refuse(f"axis {ctx.attrs['axis']} does not fit inputs of rank {rank}")
    try:
        const = np.concatenate([t.const for t in parts], axis=axis)
    except ValueError:
        shapes = ", ".join(str(t.shape) for t in parts)
        raise ctx.refuse(f"shapes {shapes} do not concatenate on axis {axis}") from None
    if parts[0].integer:
        entries = [
            np.zeros(t.shape, bool) if t.batch_entries is None else t.batch_entries for t in parts
        ]
        return _int_constant(const, np.concatenate(entries, axis=axis), parts[0].dtype)
    return Traced(
        const.shape,
        const,
        abs_const=np.concatenate([t.mag() for t in parts], axis=axis),
        ftz=np.concatenate([np.zeros(t.shape) if t.ftz is None else t.ftz for t in parts], axis),
        dtype=parts[0].dtype,
        rounds=max(t.rounds for t in parts),  # every element comes from one input
        rounds64=max(t.rounds64 for t in parts),
    )


def slice_constant(
    ctx: Context,
    data: Traced,
    starts: Sequence[int],
    ends: Sequence[int],
    axes: Sequence[int] | None,
    steps: Sequence[int] | None,
) -> Traced:
    """``Slice`` of a constant, with ONNX's clamping of out-of-range starts and ends."""
    _constant_data(ctx, data, "Slice")
    rank = len(data.shape)
    axes = list(range(len(starts))) if axes is None else list(axes)
    steps = [1] * len(starts) if steps is None else list(steps)
    if not len(starts) == len(ends) == len(axes) == len(steps):
        raise ctx.refuse("its starts, ends, axes and steps differ in length")
    index = [slice(None)] * rank
    seen: set[int] = set()
    for start, end, axis, step in zip(starts, ends, axes, steps, strict=True):
        axis = axis + rank if axis < 0 else axis
        if not 0 <= axis < rank or axis in seen:
            raise ctx.refuse(f"its axes {axes} are out of range or repeated for rank {rank}")
        seen.add(axis)
        if step == 0:
            raise ctx.refuse("a step is zero")
        dim = data.shape[axis]
        start = start + dim if start < 0 else start
        end = end + dim if end < 0 else end
        if step > 0:
            start, end = min(max(start, 0), dim), min(max(end, 0), dim)
        else:
            start, end = min(max(start, 0), dim - 1), min(max(end, -1), dim - 1)
        index[axis] = slice(start, end if end >= 0 else None, step)
    return _map_constant(data, lambda a: a[tuple(index)])


def constant_of_shape(ctx: Context, shape_t: Traced, value: np.ndarray) -> Traced:
    """``ConstantOfShape``: a constant of a shape known without the batch size."""
    dims = ctx.ints(shape_t, "shape")
    if any(d < 0 for d in dims):
        raise ctx.refuse(f"its shape {dims} has a negative dimension")
    if value.size != 1:
        raise ctx.refuse("its value is not a single element")
    ctx.elements(int(np.prod(dims, dtype=np.int64)))
    return constant(np.full(dims, value.reshape(-1)[0], dtype=value.dtype))


# --- Cast ----------------------------------------------------------------------------------

_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))


def cast(ctx: Context, x: Traced, target: np.dtype, name: str) -> Traced:
    """``Cast``: a constant folded exactly; on the input's path, the identity to the same
    type, or the rounding of a float64 network input to a float32 model, which is the
    rounding of what the model is fed (``fed_box``) the bounds already account for."""
    target = np.dtype(target)
    if x.is_const:
        return _cast_constant(ctx, x, target, name)
    if target.kind in "iub":
        raise ctx.refuse(
            f"it casts a tensor that depends on the network input to {name}; ivspec verifies "
            "real-valued networks, and a cast to an integer or boolean type is not affine"
        )
    source = ctx.dtype if x.dtype is None else np.dtype(x.dtype)
    if target == source:
        return x
    if source == np.float64 and target == ctx.dtype == np.float32 and not x.touched:
        return replace(x, dtype=None)  # the network input (relabelled only), rounded once
    raise ctx.refuse(
        f"it casts {source} to {name} on the network input's path: ivspec models one "
        f"precision per network (this one computes in {ctx.dtype}); the one rounding cast "
        "supported is a float64 input cast to float32 before any arithmetic, in a model "
        "that computes and returns float32 (the input is then rounded as the verifier "
        "already assumes); a rounding anywhere else is not in the error model"
    )


def _cast_constant(ctx: Context, x: Traced, target: np.dtype, name: str) -> Traced:
    if x.integer:
        if target.kind in "iu":
            info = np.iinfo(target)
            if np.any(x.const < info.min) or np.any(x.const > info.max):
                raise ctx.refuse(f"it casts a constant out of the range of {name}")
            return replace(x, dtype=target)
        if target in _FLOATS:
            if x.batch_entries is not None:
                raise ctx.refuse(
                    "it casts the batch size to a float; only integer shape computations are folded"
                )
            limit = 2**24 if target == np.float32 else 2**53
            if np.any(np.abs(x.const) > limit):
                raise ctx.refuse(f"it casts an integer constant that {name} cannot hold exactly")
            return constant(x.const.astype(target))
        raise ctx.refuse(f"it casts an integer constant to {name}")
    if target not in _FLOATS:
        raise ctx.refuse(
            f"it casts a float constant to {name}; only float32, float64 and integer shape "
            "computations are folded"
        )
    if x.rounds or x.rounds64:
        raise ctx.refuse("it casts a constant computed with rounding; fold it before export")
    with np.errstate(over="ignore"):
        value = x.const.astype(target)  # round to nearest, as onnxruntime's Cast
    if not np.all(np.isfinite(value)):
        raise ctx.refuse(f"a constant it casts overflows {name}")
    return constant(value)
