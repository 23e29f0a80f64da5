"""onnxruntime's Tanh, Sigmoid and Exp on this machine stay within the recorded errors.

A sample of about 2^20 float32 inputs (random bit patterns and the hard places: near 0,
subnormals, where the outputs saturate or overflow, the recorded worst inputs) goes
through onnxruntime and is compared with 80-bit references written here, independently
of bench/ort_activation_error.py. A machine whose onnxruntime takes a worse code path
fails here, loudly; ``check_runtime`` is the load-time warning for the same case.
"""

from __future__ import annotations

import numpy as np
import onnxruntime as ort
import pytest
from onnx import TensorProto, helper, numpy_helper

from bench import ort_activation_error as sweep
from ivspec.network import ort_error
from ivspec.network.ort_error import (
    ACTIVATION_MARGIN,
    FEATURES,
    MEASURED,
    MEASURED_ON,
    check_runtime,
    cpu_features,
    error_bound,
    ulp_at,
)

OPS = ("Tanh", "Sigmoid", "Exp")
EDGES = (9.0, 9.01, 16.64, 17.0, 18.0, 87.34, 88.72, 103.97, 1.0, 2.0**-126)
"""Where the outputs saturate, round to 1, leave the normal range, overflow or vanish."""


def _session(op: str, dtype=np.float32, threads: int = 1, gemm: bool = False):
    elem = TensorProto.FLOAT if dtype == np.float32 else TensorProto.DOUBLE
    shape = ["n", 2] if gemm else ["n"]
    nodes, inits, source = [helper.make_node(op, ["h" if gemm else "x"], ["y"])], [], "x"
    if gemm:  # onnxruntime fuses Gemm + activation into FusedGemm: the path real models take
        inits = [
            numpy_helper.from_array(np.eye(2, dtype=dtype), "w"),
            numpy_helper.from_array(np.zeros(2, dtype=dtype), "b"),
        ]
        nodes.insert(0, helper.make_node("Gemm", [source, "w", "b"], ["h"]))
    graph = helper.make_graph(
        nodes,
        "g",
        [helper.make_tensor_value_info("x", elem, shape)],
        [helper.make_tensor_value_info("y", elem, shape)],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    return ort.InferenceSession(
        model.SerializeToString(), options, providers=["CPUExecutionProvider"]
    )


def _exact(op: str, x: np.ndarray) -> np.ndarray:
    """The function in long double (80-bit on x86: relative error about 1e-19)."""
    x = x.astype(np.longdouble)
    with np.errstate(over="ignore", under="ignore"):
        if op == "Tanh":
            return np.tanh(x)
        if op == "Exp":
            return np.exp(x)
        e = np.exp(-np.abs(x))
        return np.where(x >= 0, 1 / (1 + e), e / (1 + e))


def _neighbours(value: float, count: int) -> np.ndarray:
    """``count`` consecutive float32 numbers on each side of ``±value``."""
    bits = int(np.array(value, np.float32).view(np.uint32))
    run = np.arange(bits - count, bits + count, dtype=np.int64).astype(np.uint32)
    return np.concatenate([run, run | np.uint32(0x80000000)]).view(np.float32)


def _sample(op: str) -> np.ndarray:
    rng = np.random.default_rng(21)
    bits = rng.integers(0, 2**32, 1 << 18, dtype=np.uint64).astype(np.uint32)
    subnormal = rng.integers(1, 1 << 23, 1 << 15, dtype=np.uint32)
    subnormal |= rng.integers(0, 2, subnormal.size, dtype=np.uint32) << np.uint32(31)
    sign = rng.choice([-1.0, 1.0], 1 << 16)
    parts = [
        bits.view(np.float32),
        subnormal.view(np.float32),
        (sign * np.ldexp(rng.uniform(1, 2, 1 << 16), rng.integers(-126, -9, 1 << 16))),
        rng.uniform(-20, 20, 1 << 18),
        rng.uniform(-110, 110, 1 << 16),
        *(_neighbours(edge, 1 << 11) for edge in EDGES),
        [0.0, -0.0, np.inf, -np.inf, 2.0**-149, -(2.0**-149), 3.4028235e38, -3.4028235e38],
        [MEASURED[op, "float32"].ulps_at, MEASURED[op, "float32"].absolute_at],
    ]
    x = np.concatenate([np.asarray(p, np.float32) for p in parts])
    return np.unique(x[~np.isnan(x)])


def _errors(op: str, x: np.ndarray, y: np.ndarray, dtype):
    """(x, ulps, absolute) where the exact value is in range; asserts the rest overflow."""
    exact = _exact(op, x)
    inside = np.abs(exact) <= np.finfo(dtype).max  # past it, rounding gives max or inf
    assert np.all(np.isinf(y[~inside]) | (np.abs(y[~inside]) == np.finfo(dtype).max))
    err = np.abs(y[inside].astype(np.longdouble) - exact[inside])
    err = np.where(np.isnan(err), np.inf, err)  # a NaN output is infinitely wrong
    return x[inside], err / ulp_at(exact[inside], dtype), err


def _worst(err: np.ndarray, x: np.ndarray, unit: str = "") -> str:
    i = int(np.argmax(err))
    return f"{float(err[i]):.4g}{unit} at x = {float(x[i])!r}"


@pytest.mark.parametrize("op", OPS)
def test_float32_within_the_recorded_bound(op):
    x = _sample(op)
    y = _session(op).run(None, {"x": x})[0]
    x, ulps, absolute = _errors(op, x, y, np.float32)
    recorded = MEASURED[op, "float32"]
    setup = check_runtime() or "this is a measured setup"
    assert ulps.max() <= recorded.ulps, (
        f"{op} float32: error {_worst(ulps, x, ' ulps')}, over the {recorded.ulps} ulps "
        f"recorded by bench/ort_activation_error.py; {setup}"
    )
    assert absolute.max() <= recorded.absolute, (
        f"{op} float32: error {_worst(absolute, x)}, over the {recorded.absolute} "
        f"recorded by bench/ort_activation_error.py; {setup}"
    )


@pytest.mark.parametrize("op", OPS)
def test_float64_within_the_bound(op):
    """float64 was sampled (not swept), so the sample here is held to the bound with margin."""
    rng = np.random.default_rng(64)
    raw = rng.integers(0, 2**64, 1 << 15, dtype=np.uint64).view(np.float64)
    scaled = np.ldexp(rng.uniform(-2, 2, 1 << 15), rng.integers(-30, 7, 1 << 15))
    x = np.unique(np.concatenate([raw[~np.isnan(raw)], scaled, [0.0, np.inf, -np.inf]]))
    y = _session(op, np.float64).run(None, {"x": x})[0]
    x, ulps, absolute = _errors(op, x, y, np.float64)
    bound_ulps, bound_absolute = error_bound(op, np.float64)
    assert ulps.max() <= bound_ulps, f"{op} float64: error {_worst(ulps, x, ' ulps')}"
    assert absolute.max() <= bound_absolute, f"{op} float64: error {_worst(absolute, x)}"


@pytest.mark.parametrize("op", OPS)
def test_same_bits_however_onnxruntime_is_reached(op):
    """Tails of every length, offsets, two threads and the fused Gemm give the same bits."""
    x = _sample(op)[::7].copy()
    whole = _session(op).run(None, {"x": x})[0]
    run = _session(op)
    start = 0
    for length in (1, 2, 3, 5, 7, 8, 15, 16, 17, 31, 33, 63, 65, 1000):
        piece = x[start : start + length].copy()
        np.testing.assert_array_equal(run.run(None, {"x": piece})[0], whole[start : start + length])
        start += length
    np.testing.assert_array_equal(_session(op, threads=2).run(None, {"x": x})[0], whole)
    moderate = np.abs(x) < 1e30  # the identity Gemm is exact on these (no inf * 0)
    pairs = x[moderate][: np.count_nonzero(moderate) // 2 * 2].reshape(-1, 2)
    fused = _session(op, gemm=True).run(None, {"x": pairs})[0].ravel()
    np.testing.assert_array_equal(fused, whole[moderate][: pairs.size])


def test_the_sweep_at_a_tiny_size():
    """bench/ort_activation_error.py on one chunk ([0.5, 2)) and a small float64 sample."""
    rng = np.random.default_rng(0)
    tanh = sweep.sweep_float32("Tanh", [0x3F], rng, progress=lambda line: None)
    assert tanh.inputs == 1 << 24 and tanh.out_of_range == tanh.nan_outputs == 0
    assert 0.5 < tanh.ulps.value <= MEASURED["Tanh", "float32"].ulps
    assert tanh.reference_gap < 1e-7
    exp = sweep.sweep_float64("Exp", 10_000, rng, progress=lambda line: None)
    assert exp.inputs == 10_000 and exp.overflow_misses == 0
    text = sweep.section([tanh, exp], full=False, command="python bench/ort_activation_error.py")
    assert "**a subset of the chunks only**" in text and "| Tanh | float32 | 16,777,216 |" in text
    assert '("Exp", "float64"): Measured(' in sweep.paste([tanh, exp], full=False)


def test_ulp_at_is_the_spacing_of_the_binade():
    bits = np.random.default_rng(1).integers(0, 0x7F7FFFFF, 4096, dtype=np.uint32)
    v = bits.view(np.float32)  # finite, non-negative, below the largest
    np.testing.assert_array_equal(ulp_at(v.astype(np.float64)), np.spacing(v).astype(np.float64))
    assert ulp_at(1.0) == 2.0**-23 and ulp_at(1.0 - 1e-12) == 2.0**-24
    assert ulp_at(0.0) == ulp_at(1e-50) == ulp_at(-(2.0**-127)) == 2.0**-149
    assert ulp_at(2.0**-126) == 2.0**-149 and ulp_at(3.0e38) == 2.0**104
    assert ulp_at(1.0, np.float64) == 2.0**-52 and ulp_at(0.0, np.float64) == 2.0**-1074
    assert ulp_at(np.inf) == np.inf


def test_error_bound_is_the_measured_one_with_the_margin():
    for (op, dtype), measured in MEASURED.items():
        ulps, absolute = error_bound(op, dtype)
        assert ulps == ACTIVATION_MARGIN.factor * measured.ulps + ACTIVATION_MARGIN.extra_ulps
        assert absolute > ACTIVATION_MARGIN.factor * measured.absolute
        assert measured.exhaustive == (dtype == "float32")
    assert {op for op, _ in MEASURED} == set(OPS)
    with pytest.raises(KeyError, match="Softmax"):
        error_bound("Softmax", np.float32)


def test_check_runtime(monkeypatch):
    setup = MEASURED_ON[0]
    assert check_runtime(setup.onnxruntime, setup.cpu_features) is None
    other = check_runtime("0.0.1", setup.cpu_features)
    assert "onnxruntime 0.0.1" in other and setup.onnxruntime in other
    lacking = check_runtime(setup.onnxruntime, setup.cpu_features - {"avx512f"})
    assert "(no avx512f)" in lacking
    assert "none of avx" in check_runtime(setup.onnxruntime, frozenset())
    here = cpu_features()
    assert here is None or here <= set(FEATURES)
    assert check_runtime() == check_runtime(ort.__version__, here)
    monkeypatch.setattr(ort_error, "cpu_features", lambda: None)  # no /proc/cpuinfo
    assert "unknown CPU features" in check_runtime(setup.onnxruntime)
