"""How far onnxruntime's Tanh, Sigmoid and Exp are from the truth: every float32 input.

    OMP_NUM_THREADS=1 .venv/bin/python bench/ort_activation_error.py --write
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

``--write`` puts the table in bench/RESULTS.md and prints the values for
``ivspec/network/ort_error.py``.
"""

from __future__ import annotations

import os

if __name__ == "__main__":  # one core: the machine is shared (onnxruntime: one thread too)
    os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.results import machine, replace_section  # noqa: E402
from ivspec.network.ort_error import FEATURES, cpu_features, ulp_at  # noqa: E402

OPS = ("Tanh", "Sigmoid", "Exp")
RANGE = {"Tanh": (-1.0, 1.0), "Sigmoid": (0.0, 1.0), "Exp": (0.0, math.inf)}
CHUNK_BITS = 24
CHUNKS = 1 << (32 - CHUNK_BITS)
REFERENCE_CHECKS = 1 << 12
"""Inputs per chunk compared with the 80-bit reference."""
FLOAT64_SAMPLES = 10**8


def session(op: str, dtype=np.float32):
    """onnxruntime's CPU session of the one-node model ``y = op(x)``, ``x`` 1-D, one thread."""
    import onnxruntime as ort
    from onnx import TensorProto, helper

    elem = TensorProto.FLOAT if np.dtype(dtype) == np.float32 else TensorProto.DOUBLE
    graph = helper.make_graph(
        [helper.make_node(op, ["x"], ["y"])],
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


def reference(op: str, x: np.ndarray) -> np.ndarray:
    """The exact function, in the precision of ``x`` (float64 or long double)."""
    with np.errstate(over="ignore", under="ignore"):
        if op == "Tanh":
            return np.tanh(x)
        if op == "Exp":
            return np.exp(x)
        if op == "Sigmoid":
            e = np.exp(-np.abs(x))  # <= 1: no overflow, no cancellation below
            return np.where(x >= 0, 1 / (1 + e), e / (1 + e))
    raise ValueError(op)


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
    """What one op in one precision did over the inputs seen so far."""

    op: str
    dtype: str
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
    seconds: float = 0.0

    def add(self, x: np.ndarray, y: np.ndarray, exact: np.ndarray) -> None:
        """Account for inputs ``x``, onnxruntime's ``y`` and the reference ``exact``."""
        self.inputs += x.size
        lo, hi = RANGE[self.op]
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
        if not keep.all():
            x, y, exact = x[keep], y[keep], exact[keep]
        with np.errstate(invalid="ignore"):
            err = np.abs(y.astype(exact.dtype) - exact)
        err = np.where(np.isnan(err), np.inf, err)  # a NaN output counts as infinitely wrong
        ulps = err / ulp_at(exact, y.dtype)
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


def float32_chunk(k: int) -> tuple[np.ndarray, np.ndarray]:
    """The bit patterns ``k * 2^24 ...`` as float32 values without the NaNs, and their bits."""
    bits = np.arange(1 << CHUNK_BITS, dtype=np.uint32) + np.uint32(k << CHUNK_BITS)
    bits = bits[(bits & np.uint32(0x7FFFFFFF)) <= np.uint32(0x7F800000)]
    return bits.view(np.float32), bits


def sweep_float32(op: str, chunks: list[int], rng, progress=print) -> Sweep:
    """Every non-NaN float32 input of ``chunks`` (all 256 for the full sweep)."""
    run = session(op)
    result = Sweep(op, "float32")
    start = time.perf_counter()
    last = {}  # half (0: sign bit clear) -> the last output seen, for monotony across chunks
    zeros = {}
    for done, k in enumerate(chunks, 1):
        x, _ = float32_chunk(k)
        y = run.run(None, {"x": x})[0]
        exact = reference(op, x.astype(np.float64))
        result.add(x, y, exact)
        half = k >> (31 - CHUNK_BITS)  # bits grow with x for +, against x for -
        before = (
            last.get(half) if k - 1 in chunks and (k - 1) >> (31 - CHUNK_BITS) == half else None
        )
        result.order(y, x, increasing=half == 0, before=before)
        last[half] = y[-1]
        if k in (0, CHUNKS // 2):
            zeros[half] = y[0]  # +0 resp. -0
        pick = rng.choice(x.size, REFERENCE_CHECKS, replace=False)
        result.reference_gap = max(result.reference_gap, _reference_gap(op, x[pick]))
        if done % 16 == 0 or done == len(chunks):
            elapsed = time.perf_counter() - start
            progress(
                f"{op} float32: {done}/{len(chunks)} chunks, {elapsed:.0f} s, "
                f"so far {result.ulps.value:.3f} ulps, {result.absolute.value:.3g} absolute"
            )
    if len(zeros) == 2 and zeros[0] != zeros[1]:
        result.monotone_breaks += 1  # f(-0) and f(+0) differ
    result.seconds = time.perf_counter() - start
    return result


def _reference_gap(op: str, x: np.ndarray) -> float:
    """Largest gap in float32 ulps between the float64 and the 80-bit reference at ``x``."""
    precise = reference(op, x.astype(np.longdouble))
    inside = np.abs(precise) <= np.finfo(np.float32).max  # past it: no float32 ulp
    x, precise = x[inside], precise[inside]
    gap = np.abs(reference(op, x.astype(np.float64)).astype(np.longdouble) - precise)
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


def section(results: list[Sweep], full: bool, command: str) -> str:
    features = cpu_features()
    flags = ", ".join(f"{f} {'yes' if features and f in features else 'no'}" for f in FEATURES)
    rows = [
        "## onnxruntime activations: error against the exact functions",
        "",
        f"`{command}`; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.",
        f"Machine: {machine()}; CPU flags: {flags}; onnxruntime {onnxruntime_version()}, "
        f"numpy {np.__version__}, Python {platform.python_version()}; one thread.",
        "",
        "float32: "
        + (
            "every bit pattern (2^32, NaNs skipped)."
            if full
            else "**a subset of the chunks only** (not the exhaustive sweep)."
        )
        + " float64: a sample (half random bit patterns, half |x| in [2^-30, 2^7)) against "
        "an 80-bit reference. An ulp is the spacing of the precision's numbers in the "
        "binade of the exact value (2^-149 at 0 and in float32's subnormal range): a "
        "correctly rounded result is within 0.5.",
        "",
        "| op | dtype | inputs | max ulps | at x | max abs error | at x | "
        "not correctly rounded | steps back (largest) | outputs | reference gap (ulps) "
        "| time (s) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|",
    ]
    for r in results:
        extra = f" ({r.overflows:,} overflow, {r.overflow_misses} missed)" if r.overflows else ""
        lo, hi = RANGE[r.op]
        outside = (
            "" if r.out_of_range == 0 else f", **{r.out_of_range:,} outside [{lo:g}, {hi:g}]**"
        )
        rows.append(
            f"| {r.op} | {r.dtype} | {r.inputs:,}{extra} | {r.ulps.value:.4g} | "
            f"{r.ulps.x!r} | {r.absolute.value:.4g} | {r.absolute.x!r} | "
            f"{r.not_rounded:,} | {r.monotone_breaks:,} ({r.step_back.value:.3g}) | "
            f"[{r.lowest!r}, {r.highest!r}]{outside} | "
            f"{'-' if math.isnan(r.reference_gap) else f'{r.reference_gap:.2g}'} | "
            f"{r.seconds:.0f} |"
        )
    rows += [
        "",
        "The worst inputs, with onnxruntime's result and the exact value:",
        "",
    ]
    for r in results:
        for name, w in (("ulps", r.ulps), ("absolute", r.absolute)):
            rows.append(
                f"- {r.op} {r.dtype}, largest {name}: x = {w.x!r} ({float.hex(w.x)}), "
                f"onnxruntime {w.y!r}, exact {w.exact!r}"
            )
        if r.monotone_breaks:
            w = r.step_back
            rows.append(
                f"- {r.op} {r.dtype}, largest step back: {w.value:.3g}, to {w.y!r} at x = {w.x!r}"
            )
    if any(r.nan_outputs for r in results):
        rows.append("")
        rows.append(
            "NaN outputs: " + ", ".join(f"{r.op} {r.dtype} {r.nan_outputs}" for r in results)
        )
    return "\n".join(rows)


def paste(results: list[Sweep], full: bool) -> str:
    """The ``MEASURED`` entries for ivspec/network/ort_error.py."""
    features = sorted(cpu_features() or ())
    lines = [
        f"# measured with onnxruntime {onnxruntime_version()}, CPU {cpu_model()}, "
        f"features {features}",
        "MEASURED = {",
    ]
    for r in results:
        exhaustive = full and r.dtype == "float32"
        lines.append(
            f'    ("{r.op}", "{r.dtype}"): Measured({round_up(r.ulps.value)!r}, {r.ulps.x!r}, '
            f"{round_up(r.absolute.value)!r}, {r.absolute.x!r}, {exhaustive}),"
        )
    lines.append("}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ops", default=",".join(OPS), help="comma-separated ONNX ops")
    parser.add_argument(
        "--chunks", type=int, default=CHUNKS, help=f"float32 chunks, spread evenly (all: {CHUNKS})"
    )
    parser.add_argument("--float64-samples", type=int, default=FLOAT64_SAMPLES)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--write", action="store_true", help="record in bench/RESULTS.md")
    args = parser.parse_args(argv)
    ops = [op for op in args.ops.split(",") if op]
    if unknown := set(ops) - set(OPS):
        parser.error(f"unknown ops {sorted(unknown)}")
    chunks = sorted({int(k) for k in np.linspace(0, CHUNKS - 1, max(1, args.chunks))})
    full = len(chunks) == CHUNKS
    rng = np.random.default_rng(args.seed)
    print(
        f"onnxruntime {onnxruntime_version()}, numpy {np.__version__}, {machine()}, "
        f"features {sorted(cpu_features() or ())}",
        flush=True,
    )
    results = []
    for op in ops:
        results.append(sweep_float32(op, chunks, rng, lambda s: print(s, flush=True)))
    for op in ops if args.float64_samples > 0 else ():
        results.append(sweep_float64(op, args.float64_samples, rng, lambda s: print(s, flush=True)))
    command = "python bench/ort_activation_error.py " + " ".join(argv or sys.argv[1:])
    text = section(results, full, command.strip())
    print(text)
    print()
    print(paste(results, full))
    if args.write:
        replace_section("ort-activation-error", text)
        print("written to bench/RESULTS.md")
    return 1 if any(r.nan_outputs or r.overflow_misses for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
