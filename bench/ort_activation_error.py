"""How far onnxruntime's Tanh, Sigmoid, Exp, Softplus and Elu are from the truth: every
float32 input.

    OMP_NUM_THREADS=1 .venv/bin/python bench/ort_activation_error.py --write
    OMP_NUM_THREADS=1 .venv/bin/python bench/ort_activation_error.py --ops Softplus,Elu --write
    .venv/bin/python bench/ort_activation_error.py --chunks 4 --float64-samples 0  # smoke

Each op is a one-node ONNX model (dynamic 1-D input) run by onnxruntime's CPU provider
on one thread. In float32 all 2^32 bit patterns go through it, in 256 chunks of 2^24
(NaNs skipped, infinities kept); in float64 a sample (``--float64-samples``, half
random bit patterns, half random significands with |x| in [2^-30, 2^7)). Per op:

* the largest error in ulps, ``|ort(x) - f(x)| / ulp_at(f(x))`` with
  ``ivspec.network.ort_error.ulp_at``: the spacing of the precision's numbers in the
  binade ``[2^e, 2^(e+1))`` of the exact value, ``2^-149`` (float32) at 0 and in the
  subnormal range, so a correctly rounded result is within 0.5; and the largest
  absolute error; each with an input where it occurs, and how many results are not
  correctly rounded (more than 0.5 ulp away);
* whether the outputs are monotone in the input (float32: along the sorted inputs,
  ``-0`` and ``+0`` alike) and stay within the op's range ([-1, 1], [0, 1], [0, inf]);
* where the exact value is past the largest finite number (Exp), the result must be
  the infinity it rounds to; such inputs are counted, not measured in ulps.

The reference for float32 is numpy in float64: ``np.tanh``, ``np.exp`` and the
logistic as ``1 / (1 + exp(-x))`` for ``x >= 0``, ``exp(x) / (1 + exp(x))`` below (no
cancellation: three roundings and the exp's own error). numpy's float64 tanh and exp
are accurate to a few float64 ulps, so the reference is off by a relative 1e-15 or
less. A float32 ulp is at least 2^-24 of the value in the normal range (and 2^-149
below it, where 1e-15 relative is far less), so the reference is off by less than
1e-7 float32 ulps, and the absolute error by less than 1e-15 (the values are at most
1, Exp aside, whose absolute error is only reported). Where float64 underflows
(sigmoid and exp below -745) the exact value is below 2^-1074, a vanishing fraction of
2^-149. The run checks the reference instead of trusting it: 2^12 inputs per chunk are
compared with an 80-bit (long double) one, and the largest gap is reported in float32
ulps. The float64 sample is measured against the 80-bit reference throughout (glibc's
long double functions: relative error about 1e-19, 1e-3 float64 ulps).

Softplus and Elu are Eigen expressions in onnxruntime (``activations.h``:
``x > 0 ? x + log1p(exp(-x)) : log1p(exp(x))``; ``x >= 0 ? x : alpha (exp(x) - 1)``),
float32 only (there is no float64 kernel). Eigen evaluates each call's elements in
packets of 4 with its own SSE ``exp``/``log1p`` and the remainder (fewer than 4 at the
end of a call: a layer of 6 neurons, a batch of one) one at a time with libm's ``expf``
and ``log1pf``, two different functions. Both paths are swept: the packets through
onnxruntime (each chunk padded to a multiple of 16), the scalar path by calling the
libm functions of this process in the same order (``libm_path``), checked bit for bit
against onnxruntime's own remainder on 6,144 inputs per chunk and at its worst inputs;
pieces of 64 consecutive inputs check that the chunk run took the packets. The error of
``Elu`` for another ``alpha`` follows from the ``alpha = 1`` error
(``ivspec.network.ort_error.elu_bound``); ``--elu-alphas`` checks that on a sample of
the negative inputs. References: ``max(x, 0) + log1p(exp(-|x|))`` and ``expm1``.

``--write`` puts the table in bench/RESULTS.md (rows of ops not run are kept) and
prints the values for ``ivspec/network/ort_error.py``.
"""

from __future__ import annotations

import os

if __name__ == "__main__":  # one core: the machine is shared (onnxruntime: one thread too)
    os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from functools import lru_cache  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.results import RESULTS, machine, replace_section  # noqa: E402
from ivspec.network.ort_error import (  # noqa: E402
    FEATURES,
    MEASURED,
    cpu_features,
    elu_bound,
    libc_version,
    ulp_at,
)

OPS = ("Tanh", "Sigmoid", "Exp", "Softplus", "Elu")
EIGEN_OPS = ("Softplus", "Elu")
"""Eigen expressions in onnxruntime: float32 only, two paths (packets and libm)."""
RANGE = {
    "Tanh": (-1.0, 1.0),
    "Sigmoid": (0.0, 1.0),
    "Exp": (0.0, math.inf),
    "Softplus": (0.0, math.inf),
    "Elu": (-1.0, math.inf),
}
CHUNK_BITS = 24
CHUNKS = 1 << (32 - CHUNK_BITS)
REFERENCE_CHECKS = 1 << 12
"""Inputs per chunk compared with the 80-bit reference."""
FLOAT64_SAMPLES = 10**8
PAD = 16
"""Eigen ops: each chunk is padded to a multiple of this, so every input is in a packet."""
TAIL_CALLS = 1 << 11
"""Eigen ops: calls of 3 inputs per chunk (all on the scalar path) checking ``libm_path``."""
PIECES = 16
"""Eigen ops: pieces of 64 consecutive inputs per chunk run alone, checking the packets."""
ELU_ALPHAS = (0.1, 1.6732632)
"""Elu's other ``alpha`` (float32 values) checked against ``elu_bound``: one below 1 and
SELU's above it."""
ALPHA_CHUNKS = 16
"""Chunks of negative inputs (0x80 to 0xC2: -0 to -104, beyond which Elu is -alpha)."""
SECTION = "ort-activation-error"
TITLE = "## onnxruntime activations: error against the exact functions"


def session(op: str, dtype=np.float32, alpha: float | None = None):
    """onnxruntime's CPU session of the one-node model ``y = op(x)``, ``x`` 1-D, one thread."""
    import onnxruntime as ort
    from onnx import TensorProto, helper

    elem = TensorProto.FLOAT if np.dtype(dtype) == np.float32 else TensorProto.DOUBLE
    attrs = {} if alpha is None else {"alpha": float(alpha)}
    graph = helper.make_graph(
        [helper.make_node(op, ["x"], ["y"], **attrs)],
        op.lower(),
        [helper.make_tensor_value_info("x", elem, ["n"])],
        [helper.make_tensor_value_info("y", elem, ["n"])],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8  # what onnxruntime releases since 1.14 read
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    return ort.InferenceSession(
        model.SerializeToString(), options, providers=["CPUExecutionProvider"]
    )


def reference(op: str, x: np.ndarray, alpha: float = 1.0) -> np.ndarray:
    """The exact function, in the precision of ``x`` (float64 or long double)."""
    with np.errstate(over="ignore", under="ignore"):
        if op == "Tanh":
            return np.tanh(x)
        if op == "Exp":
            return np.exp(x)
        if op == "Sigmoid":
            e = np.exp(-np.abs(x))  # <= 1: no overflow, no cancellation below
            return np.where(x >= 0, 1 / (1 + e), e / (1 + e))
        if op == "Softplus":  # log(1 + e^x) = max(x, 0) + log(1 + e^-|x|), e^-|x| <= 1
            return np.maximum(x, 0) + np.log1p(np.exp(-np.abs(x)))
        if op == "Elu":
            return np.where(x >= 0, x, alpha * np.expm1(np.minimum(x, 0)))
    raise ValueError(op)


@lru_cache(maxsize=1)
def _libm_kernels():
    """numba loops calling this process's C library ``expf`` and ``log1pf`` (the ones
    onnxruntime's Eigen calls on its scalar path), in Eigen's order, in float32."""
    import ctypes
    import ctypes.util

    import numba

    libm = ctypes.CDLL(ctypes.util.find_library("m"))
    expf, log1pf = libm.expf, libm.log1pf
    for f in (expf, log1pf):
        f.restype, f.argtypes = ctypes.c_float, [ctypes.c_float]

    @numba.njit
    def softplus(x, out):  # x > 0 ? x + log1p(exp(-x)) : log1p(exp(x))
        for i in range(x.size):
            v = x[i]
            out[i] = v + log1pf(expf(-v)) if v > 0 else log1pf(expf(v))

    @numba.njit
    def elu(x, alpha, out):  # x >= 0 ? x : alpha * (exp(x) - 1)
        one = np.float32(1.0)
        for i in range(x.size):
            v = x[i]
            out[i] = v if v >= 0 else alpha * (expf(v) - one)

    return softplus, elu


def libm_path(op: str, x: np.ndarray, alpha: float = 1.0) -> np.ndarray:
    """What onnxruntime's Softplus or Elu returns for float32 ``x`` on Eigen's scalar path
    (the elements of a call after its last packet of 4)."""
    x = np.ascontiguousarray(x, dtype=np.float32)
    out = np.empty_like(x)
    softplus, elu = _libm_kernels()
    if op == "Softplus":
        softplus(x, out)
    else:
        elu(x, np.float32(alpha), out)
    return out


def packets(run, x: np.ndarray) -> np.ndarray:
    """onnxruntime on ``x`` padded to a multiple of ``PAD``: every input in a packet."""
    pad = (-x.size) % PAD
    padded = np.concatenate([x, x[:pad]]) if pad else x
    return run.run(None, {"x": padded})[0][: x.size]


@dataclass
class Worst:
    """The largest value of one error measure so far, and where."""

    value: float = 0.0
    x: float = 0.0
    y: float = 0.0
    exact: float = 0.0

    def update(self, errors: np.ndarray, x, y, exact) -> None:
        if errors.size == 0:
            return
        i = int(np.argmax(errors))
        if errors[i] > self.value:
            self.value, self.x, self.y, self.exact = (
                float(errors[i]),
                float(x[i]),
                float(y[i]),
                float(exact[i]),
            )


@dataclass
class Sweep:
    """What one op in one precision (on one path, for one ``alpha``) did over the inputs
    seen so far."""

    op: str
    dtype: str
    path: str = ""
    """Eigen ops: "packets" or "libm tail"; "" for the others."""
    alpha: float | None = None
    """Elu's alpha where it is not the default 1."""
    inputs: int = 0
    ulps: Worst = field(default_factory=Worst)
    absolute: Worst = field(default_factory=Worst)
    not_rounded: int = 0
    """Results more than 0.5 ulp from the exact value."""
    out_of_range: int = 0
    nan_outputs: int = 0
    overflows: int = 0
    """Inputs whose exact value rounds to an infinity (all must give it)."""
    overflow_misses: int = 0
    monotone_breaks: int = 0
    """Places where the output steps down as the input steps up."""
    step_back: Worst = field(default_factory=Worst)
    """The largest such step (``y``: the output after it)."""
    lowest: float = math.inf
    highest: float = -math.inf
    """The extreme outputs."""
    reference_gap: float = 0.0
    """Largest gap between the reference and the 80-bit one, in ulps of the precision."""
    checked: int = 0
    """Eigen ops: inputs whose result was checked another way (libm tail: against
    onnxruntime's own scalar path; packets: pieces run alone)."""
    mismatches: int = 0
    """How many of those differ (must be 0)."""
    bound_ratio: float = math.nan
    """Elu with another alpha: the largest error over ``elu_bound``'s bound (must be <= 1)."""
    seconds: float = 0.0
    _last: dict = field(default_factory=dict, repr=False)
    _zeros: dict = field(default_factory=dict, repr=False)

    @property
    def label(self) -> str:
        """The op, its alpha and its path, as the table's first column names it."""
        name = self.op if self.alpha is None else f"{self.op}(alpha={self.alpha:.8g})"
        return f"{name}, {self.path}" if self.path else name

    @property
    def range(self) -> tuple[float, float]:
        lo, hi = RANGE[self.op]
        return (-self.alpha, hi) if self.alpha is not None else (lo, hi)

    def add(self, x: np.ndarray, y: np.ndarray, exact: np.ndarray, spacing=None) -> None:
        """Account for inputs ``x``, onnxruntime's ``y`` and the reference ``exact``
        (``spacing``: ``ulp_at(exact)`` where it is at hand)."""
        self.inputs += x.size
        lo, hi = self.range
        self.out_of_range += int(np.count_nonzero((y < lo) | (y > hi)))
        self.lowest = min(self.lowest, float(np.nanmin(y)))
        self.highest = max(self.highest, float(np.nanmax(y)))
        self.nan_outputs += int(np.count_nonzero(np.isnan(y)))
        with np.errstate(over="ignore"):
            rounded = exact.astype(y.dtype)  # past the range: the infinity it rounds to
        beyond = np.isinf(rounded)
        self.overflows += int(np.count_nonzero(beyond))
        self.overflow_misses += int(np.count_nonzero(beyond & (y != rounded)))
        keep = ~beyond
        if spacing is None:
            spacing = ulp32(exact) if exact.dtype == np.float64 and y.dtype == np.float32 else None
            spacing = ulp_at(exact, y.dtype) if spacing is None else spacing
        if not keep.all():
            x, y, exact, spacing = x[keep], y[keep], exact[keep], spacing[keep]
        err = errors(y, exact)
        ulps = err / spacing
        self.not_rounded += int(np.count_nonzero(ulps > 0.5))
        self.ulps.update(ulps, x, y, exact)
        self.absolute.update(err, x, y, exact)

    def order(self, y: np.ndarray, x: np.ndarray, increasing: bool, before=None) -> None:
        """Count the places where ``y`` (for ``x`` sorted the way ``increasing`` says,
        after the output ``before``) goes down as ``x`` goes up."""
        seq = y.astype(np.float64) if before is None else np.concatenate([[before], y])
        with np.errstate(invalid="ignore"):  # inf - inf: no step
            back = -np.diff(seq) if increasing else np.diff(seq)
        breaks = np.flatnonzero(back > 0)
        if breaks.size:
            self.monotone_breaks += breaks.size
            after = breaks + (before is None)  # index in y of the output after the step
            self.step_back.update(back[breaks], x[after], y[after], y[after])

    def add_chunk(self, k: int, chunks: list[int], x, y, exact, spacing=None) -> None:
        """``add`` and ``order`` for float32 chunk ``k`` (monotony across chunks too)."""
        self.add(x, y, exact, spacing)
        half = k >> (31 - CHUNK_BITS)  # bits grow with x for +, against x for -
        joined = k - 1 in chunks and (k - 1) >> (31 - CHUNK_BITS) == half
        self.order(y, x, increasing=half == 0, before=self._last.get(half) if joined else None)
        self._last[half] = y[-1]
        if k in (0, CHUNKS // 2):
            self._zeros[half] = y[0]  # +0 resp. -0

    def finish(self, start: float) -> None:
        if len(self._zeros) == 2 and self._zeros[0] != self._zeros[1]:
            self.monotone_breaks += 1  # f(-0) and f(+0) differ
        self.seconds = time.perf_counter() - start


def ulp32(exact: np.ndarray) -> np.ndarray:
    """``ulp_at(exact, np.float32)`` for float64 ``exact``, from its exponent bits (twice
    as fast; the same values, tested)."""
    bits = np.ascontiguousarray(exact, dtype=np.float64).view(np.uint64)
    biased = ((bits >> np.uint64(52)) & np.uint64(0x7FF)).astype(np.int64)
    binade = np.clip(biased - 1023, -126, 127) - 23  # float32's, as ulp_at clips it
    spacing = ((binade + 1023).astype(np.uint64) << np.uint64(52)).view(np.float64)
    return np.where(np.isfinite(exact), spacing, np.inf)


def errors(y: np.ndarray, exact: np.ndarray) -> np.ndarray:
    """``|y - exact|`` in the reference's precision, a NaN output counting as infinite."""
    with np.errstate(invalid="ignore"):
        err = np.abs(y.astype(exact.dtype) - exact)
    return np.where(np.isnan(err), np.inf, err)


def float32_chunk(k: int) -> tuple[np.ndarray, np.ndarray]:
    """The bit patterns ``k * 2^24 ...`` as float32 values without the NaNs, and their bits."""
    bits = np.arange(1 << CHUNK_BITS, dtype=np.uint32) + np.uint32(k << CHUNK_BITS)
    bits = bits[(bits & np.uint32(0x7FFFFFFF)) <= np.uint32(0x7F800000)]
    return bits.view(np.float32), bits


def _progress(progress, sweep: Sweep, done: int, total: int, start: float) -> None:
    if done % 16 == 0 or done == total:
        progress(
            f"{sweep.label} {sweep.dtype}: {done}/{total} chunks, "
            f"{time.perf_counter() - start:.0f} s, so far {sweep.ulps.value:.3f} ulps, "
            f"{sweep.absolute.value:.3g} absolute"
        )


def sweep_float32(op: str, chunks: list[int], rng, progress=print) -> Sweep:
    """Every non-NaN float32 input of ``chunks`` (all 256 for the full sweep): an MLAS op."""
    run = session(op)
    result = Sweep(op, "float32")
    start = time.perf_counter()
    for done, k in enumerate(chunks, 1):
        x, _ = float32_chunk(k)
        y = run.run(None, {"x": x})[0]
        result.add_chunk(k, chunks, x, y, reference(op, x.astype(np.float64)))
        pick = rng.choice(x.size, REFERENCE_CHECKS, replace=False)
        result.reference_gap = max(result.reference_gap, _reference_gap(op, x[pick]))
        _progress(progress, result, done, len(chunks), start)
    result.finish(start)
    return result


def sweep_eigen32(
    op: str, chunks: list[int], rng, alpha: float | None = None, progress=print, bound=None
) -> tuple[Sweep, Sweep]:
    """Softplus or Elu on every non-NaN float32 input of ``chunks``, on both of Eigen's
    paths: ``(packets, libm tail)``, each checked as the module says; with ``bound``
    (``elu_bound``'s pair), each error held to it too (``bound_ratio``)."""
    run = session(op, alpha=alpha)
    a = 1.0 if alpha is None else alpha
    packed = Sweep(op, "float32", "packets", alpha)
    tail = Sweep(op, "float32", "libm tail", alpha)
    start = time.perf_counter()
    for done, k in enumerate(chunks, 1):
        x, _ = float32_chunk(k)
        exact = reference(op, x.astype(np.float64), a)
        y = packets(run, x)
        y_tail = libm_path(op, x, a)
        spacing = ulp32(exact)  # the same for both paths
        packed.add_chunk(k, chunks, x, y, exact, spacing)
        tail.add_chunk(k, chunks, x, y_tail, exact, spacing)
        if bound is not None:
            bound_ratio(packed, y, exact, bound)
            bound_ratio(tail, y_tail, exact, bound)
        for first in rng.integers(0, x.size - 64, PIECES):  # the chunk run took the packets
            alone = run.run(None, {"x": x[first : first + 64].copy()})[0]
            packed.checked += 64
            packed.mismatches += _differ(alone, y[first : first + 64])
        pick = rng.choice(x.size, 3 * TAIL_CALLS, replace=False)
        ort_tail = np.concatenate(
            [run.run(None, {"x": x[pick[i : i + 3]]})[0] for i in range(0, pick.size, 3)]
        )
        tail.checked += pick.size
        tail.mismatches += _differ(ort_tail, y_tail[pick])
        gap = _reference_gap(op, x[pick[:REFERENCE_CHECKS]], a)
        packed.reference_gap = tail.reference_gap = max(packed.reference_gap, gap)
        _progress(progress, tail, done, len(chunks), start)
    for worst in (tail.ulps, tail.absolute):  # the tail's worst inputs, replayed alone
        x = np.array([worst.x], np.float32)
        tail.checked += 1
        tail.mismatches += _differ(run.run(None, {"x": x})[0], libm_path(op, x, a))
    packed.finish(start)
    tail.finish(start)
    return packed, tail


def _differ(a: np.ndarray, b: np.ndarray) -> int:
    """How many results differ in their bits."""
    return int(np.count_nonzero(a.view(np.uint32) != b.view(np.uint32)))


def alpha_chunks(count: int) -> list[int]:
    """``count`` chunks spread over the negative inputs where Elu is not yet -alpha."""
    return sorted({int(k) for k in np.linspace(0x80, 0xC2, max(1, count))})


def bound_ratio(sweep: Sweep, y, exact, bound: tuple[float, float]) -> None:
    """Record the largest ``|y - exact|`` over ``min(ulps s(exact), absolute)``,
    ``s(v) = max(|v| 2^-23, 2^-149)``: ``elu_bound``'s contract."""
    ulps, absolute = bound
    spacing = np.maximum(np.abs(exact) * 2.0**-23, 2.0**-149)
    ratio = errors(y, exact) / np.minimum(ulps * spacing, absolute)
    before = 0.0 if math.isnan(sweep.bound_ratio) else sweep.bound_ratio
    sweep.bound_ratio = max(before, float(np.max(ratio, initial=0.0)))


def sweep_elu_alpha(alpha: float, chunks: list[int], one: tuple[float, float], rng, progress=print):
    """``sweep_eigen32`` of Elu with ``alpha`` on ``chunks``, each path's error also held to
    ``elu_bound(*one, alpha)``, ``one`` the (ulps, absolute) error at ``alpha = 1``."""
    return sweep_eigen32("Elu", chunks, rng, alpha, progress, bound=elu_bound(*one, alpha))


def _reference_gap(op: str, x: np.ndarray, alpha: float = 1.0) -> float:
    """Largest gap in float32 ulps between the float64 and the 80-bit reference at ``x``."""
    precise = reference(op, x.astype(np.longdouble), alpha)
    inside = np.abs(precise) <= np.finfo(np.float32).max  # past it: no float32 ulp
    x, precise = x[inside], precise[inside]
    gap = np.abs(reference(op, x.astype(np.float64), alpha).astype(np.longdouble) - precise)
    return float(np.max(gap / ulp_at(precise, np.float32), initial=0.0))


def float64_sample(n: int, rng) -> np.ndarray:
    """Half random bit patterns (NaNs dropped), half random significands and signs with
    exponents uniform in [-30, 6]."""
    bits = rng.integers(0, 2**64, n // 2, dtype=np.uint64, endpoint=False)
    raw = bits.view(np.float64)
    raw = raw[~np.isnan(raw)]
    m = n - n // 2
    scaled = np.ldexp(rng.uniform(1.0, 2.0, m), rng.integers(-30, 7, m))
    scaled *= rng.choice([-1.0, 1.0], m)
    return np.concatenate([raw, scaled])


def sweep_float64(op: str, samples: int, rng, progress=print) -> Sweep:
    """A sample of float64 inputs against the 80-bit reference; monotony within each chunk."""
    run = session(op, np.float64)
    result = Sweep(op, "float64")
    start = time.perf_counter()
    left = samples
    while left > 0:
        x = np.sort(float64_sample(min(left, 1 << CHUNK_BITS), rng))
        left -= x.size
        y = run.run(None, {"x": x})[0]
        result.add(x, y, reference(op, x.astype(np.longdouble)))
        result.order(y, x, increasing=True)
        progress(
            f"{op} float64: {result.inputs:,} samples, {time.perf_counter() - start:.0f} s, "
            f"so far {result.ulps.value:.4g} ulps, {result.absolute.value:.3g} absolute"
        )
    result.reference_gap = math.nan  # the reference is the 80-bit one
    result.seconds = time.perf_counter() - start
    return result


def round_up(value: float, digits: int = 3) -> float:
    """The smallest decimal of ``digits`` significant digits >= ``value`` (the recorded
    bound; parsing it rounds to nearest, which keeps it >= ``value``)."""
    if value == 0 or not math.isfinite(value):
        return value
    exponent = math.floor(math.log10(value)) - digits + 1
    mantissa = math.ceil(value / 10.0**exponent)
    while float(f"{mantissa}e{exponent}") < value:  # the division's own rounding
        mantissa += 1
    return float(f"{mantissa}e{exponent}")


def onnxruntime_version() -> str:
    import onnxruntime

    return onnxruntime.__version__


def cpu_model() -> str:
    return machine().split(",")[0]


INTRO = (
    "float32: every bit pattern (2^32, NaNs skipped) where a run says so. float64: a "
    "sample (half random bit patterns, half |x| in [2^-30, 2^7)) against an 80-bit "
    "reference. An ulp is the spacing of the precision's numbers in the binade of the "
    "exact value (2^-149 at 0 and in float32's subnormal range): a correctly rounded "
    "result is within 0.5. Softplus and Elu (Eigen expressions in onnxruntime, float32 "
    "only) have a row per path: *packets* (Eigen's SSE exp and log1p, each call's "
    "elements in fours) and *libm tail* (the rest of a call, fewer than 4 elements, by "
    "the C library's expf and log1pf: swept by calling them, checked bit for bit against "
    "onnxruntime's own). Elu(alpha=...) rows: a sample of negative inputs for another "
    "alpha, held to `ort_error.elu_bound` of the alpha = 1 rows."
)
HEADER = (
    "| op | dtype | inputs | max ulps | at x | max abs error | at x | "
    "not correctly rounded | steps back (largest) | outputs | reference gap (ulps) "
    "| time (s) |",
    "|---|---|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|",
)
WORST = "The worst inputs, with onnxruntime's result and the exact value, and the checks:"


def run_line(ops: list[str], full: bool, command: str) -> str:
    """The runs list's entry for this run: which ops, how, where."""
    features = cpu_features()
    flags = ", ".join(f"{f} {'yes' if features and f in features else 'no'}" for f in FEATURES)
    libc = f", {libc_version()}" if set(ops) & set(EIGEN_OPS) else ""
    coverage = (
        "every bit pattern"
        if full
        else "**a subset of the chunks only** (not the exhaustive sweep)"
    )
    return (
        f"- {', '.join(ops)}: `{command}`; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. "
        f"Machine: {machine()}; CPU flags: {flags}; onnxruntime {onnxruntime_version()}, "
        f"numpy {np.__version__}, Python {platform.python_version()}{libc}; one thread; "
        f"float32: {coverage}."
    )


def table_row(r: Sweep) -> str:
    extra = f" ({r.overflows:,} overflow, {r.overflow_misses} missed)" if r.overflows else ""
    lo, hi = r.range
    outside = "" if r.out_of_range == 0 else f", **{r.out_of_range:,} outside [{lo:g}, {hi:g}]**"
    return (
        f"| {r.label} | {r.dtype} | {r.inputs:,}{extra} | {r.ulps.value:.4g} | "
        f"{r.ulps.x!r} | {r.absolute.value:.4g} | {r.absolute.x!r} | "
        f"{r.not_rounded:,} | {r.monotone_breaks:,} ({r.step_back.value:.3g}) | "
        f"[{r.lowest!r}, {r.highest!r}]{outside} | "
        f"{'-' if math.isnan(r.reference_gap) else f'{r.reference_gap:.2g}'} | "
        f"{r.seconds:.0f} |"
    )


def bullets(r: Sweep) -> list[str]:
    rows = []
    for name, w in (("ulps", r.ulps), ("absolute", r.absolute)):
        rows.append(
            f"- {r.label} {r.dtype}, largest {name}: x = {w.x!r} ({float.hex(w.x)}), "
            f"onnxruntime {w.y!r}, exact {w.exact!r}"
        )
    if r.monotone_breaks:
        w = r.step_back
        rows.append(
            f"- {r.label} {r.dtype}, largest step back: {w.value:.3g}, to {w.y!r} at x = {w.x!r}"
        )
    if r.path:
        how = "against onnxruntime's own scalar path" if r.path == "libm tail" else "run alone"
        rows.append(
            f"- {r.label} {r.dtype}, checked {how}: {r.checked:,} inputs, {r.mismatches} differ"
        )
    if not math.isnan(r.bound_ratio):
        rows.append(f"- {r.label} {r.dtype}, largest error over `elu_bound`'s: {r.bound_ratio:.3g}")
    if r.nan_outputs:
        rows.append(f"- {r.label} {r.dtype}, NaN outputs: {r.nan_outputs}")
    return rows


def _op_of(item: str) -> str:
    """The op a table row (``| Elu(alpha=0.1), packets | ...``), a bullet (``- Tanh
    float32, ...``) or a run (``- Softplus, Elu: ...``) is about (its first word)."""
    text = item.lstrip("|- ").strip()
    return re.split(r"[^A-Za-z]", text, maxsplit=1)[0]


def _dtype_of(item: str) -> str:
    return "float64" if "float64" in item.split(":")[0] else "float32"


def _sort_key(item: str):
    op = _op_of(item)
    return (_dtype_of(item), OPS.index(op) if op in OPS else len(OPS))


def parse_section(text: str) -> tuple[list[str], list[str], list[str]]:
    """(runs, table rows, bullets) of a section ``section`` wrote, this form or the one
    before it (a single run: a command line and a machine line above the table)."""
    runs, rows, notes = [], [], []
    lines = text.splitlines()
    in_notes = False
    old_run = []
    for line in lines:
        if line.startswith("| ") and not line.startswith("| op |"):
            rows.append(line)
        elif line.startswith("The worst inputs"):
            in_notes = True
        elif line.startswith("- ") and in_notes:
            notes.append(line)
        elif re.match(r"^- [A-Za-z]+(, [A-Za-z]+)*: `", line):
            runs.append(line)
        elif line.startswith("`python") or (old_run and line.startswith("Machine:")):
            old_run.append(line)
        elif line.startswith("NaN outputs:"):
            for part in line.split(":", 1)[1].split(","):
                notes.append(f"- {part.strip()} NaN outputs")
    if old_run:  # the earlier form: one run for every row
        ops = [op for op in OPS if any(_op_of(r) == op for r in rows)]
        text = " ".join(old_run).rstrip(".")
        runs.append(f"- {', '.join(ops)}: {text}; float32: every bit pattern.")
    return runs, rows, notes


def section(results: list[Sweep], full: bool, command: str, previous: str | None = None) -> str:
    """The RESULTS.md section for ``results``; the rows of ops not among them are taken from
    ``previous`` (the section as it was), their runs with them."""
    ops = list(dict.fromkeys(r.op for r in results))
    runs, rows, notes = [], [], []
    if previous:
        old_runs, old_rows, old_notes = parse_section(previous)
        for line in old_runs:  # a run keeps the ops of its that this one did not redo
            names, rest = line[2:].split(": ", 1)
            keep = [op for op in names.split(", ") if op not in ops]
            if keep:
                runs.append(f"- {', '.join(keep)}: {rest}")
        rows = [r for r in old_rows if _op_of(r) not in ops]
        notes = [n for n in old_notes if _op_of(n) not in ops]
    runs.append(run_line(ops, full, command))
    rows += [table_row(r) for r in results]
    notes += [line for r in results for line in bullets(r)]
    rows.sort(key=_sort_key)
    notes.sort(key=_sort_key)
    return "\n".join(
        [TITLE, "", INTRO, "", "Runs (each row below is from the run of its op):", "", *runs]
        + ["", *HEADER, *rows, "", WORST, "", *notes]
    )


def current_section(path: Path = RESULTS) -> str | None:
    """The recorded section's text, if there is one."""
    start, end = f"<!-- {SECTION}:start -->", f"<!-- {SECTION}:end -->"
    text = path.read_text() if path.exists() else ""
    if start not in text or end not in text:
        return None
    return text.split(start, 1)[1].split(end, 1)[0]


def paste(results: list[Sweep], full: bool) -> str:
    """The ``MEASURED`` entries for ivspec/network/ort_error.py: per op and precision the
    larger error of its paths (the default alpha only)."""
    features = sorted(cpu_features() or ())
    lines = [
        f"# measured with onnxruntime {onnxruntime_version()}, CPU {cpu_model()}, "
        f"features {features}, {libc_version()}",
        "MEASURED = {",
    ]
    merged: dict[tuple[str, str], tuple[Worst, Worst]] = {}
    for r in results:
        if r.alpha is not None:
            continue
        ulps, absolute = merged.get((r.op, r.dtype), (Worst(), Worst()))
        merged[r.op, r.dtype] = (
            r.ulps if r.ulps.value >= ulps.value else ulps,
            r.absolute if r.absolute.value >= absolute.value else absolute,
        )
    for (op, dtype), (ulps, absolute) in merged.items():
        exhaustive = full and dtype == "float32"
        lines.append(
            f'    ("{op}", "{dtype}"): Measured({round_up(ulps.value)!r}, {ulps.x!r}, '
            f"{round_up(absolute.value)!r}, {absolute.x!r}, {exhaustive}),"
        )
    lines.append("}")
    return "\n".join(lines)


def _measured_one(results: list[Sweep]) -> tuple[float, float]:
    """Elu's (ulps, absolute) at alpha = 1: this run's paths, else the recorded one."""
    ones = [r for r in results if r.op == "Elu" and r.alpha is None]
    if not ones:
        recorded = MEASURED["Elu", "float32"]
        return recorded.ulps, recorded.absolute
    return max(r.ulps.value for r in ones), max(r.absolute.value for r in ones)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ops", default=",".join(OPS), help="comma-separated ONNX ops")
    parser.add_argument(
        "--chunks", type=int, default=CHUNKS, help=f"float32 chunks, spread evenly (all: {CHUNKS})"
    )
    parser.add_argument("--float64-samples", type=int, default=FLOAT64_SAMPLES)
    parser.add_argument(
        "--elu-alphas",
        default=",".join(f"{a:.8g}" for a in ELU_ALPHAS),
        help="Elu's other alphas checked on a sample ('' for none)",
    )
    parser.add_argument(
        "--alpha-chunks", type=int, default=ALPHA_CHUNKS, help="chunks of that sample"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--write", action="store_true", help="record in bench/RESULTS.md")
    args = parser.parse_args(argv)
    ops = [op for op in args.ops.split(",") if op]
    if unknown := set(ops) - set(OPS):
        parser.error(f"unknown ops {sorted(unknown)}")
    alphas = [float(np.float32(a)) for a in args.elu_alphas.split(",") if a]
    chunks = sorted({int(k) for k in np.linspace(0, CHUNKS - 1, max(1, args.chunks))})
    full = len(chunks) == CHUNKS
    rng = np.random.default_rng(args.seed)
    print(
        f"onnxruntime {onnxruntime_version()}, numpy {np.__version__}, {machine()}, "
        f"features {sorted(cpu_features() or ())}, {libc_version()}",
        flush=True,
    )

    def say(line: str) -> None:
        print(line, flush=True)

    results = []
    for op in ops:
        if op in EIGEN_OPS:
            results.extend(sweep_eigen32(op, chunks, rng, progress=say))
        else:
            results.append(sweep_float32(op, chunks, rng, say))
    if "Elu" in ops:
        one = _measured_one(results)
        for alpha in alphas:
            results.extend(sweep_elu_alpha(alpha, alpha_chunks(args.alpha_chunks), one, rng, say))
    for op in ops if args.float64_samples > 0 else ():
        if op not in EIGEN_OPS:  # onnxruntime has no float64 Softplus or Elu
            results.append(sweep_float64(op, args.float64_samples, rng, say))
    command = "python bench/ort_activation_error.py " + " ".join(argv or sys.argv[1:])
    text = section(results, full, command.strip(), current_section() if args.write else None)
    print(text)
    print()
    print(paste(results, full))
    if args.write:
        replace_section(SECTION, text)
        print("written to bench/RESULTS.md")
    bad = any(
        r.nan_outputs or r.overflow_misses or r.mismatches or r.bound_ratio > 1.0 for r in results
    )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
