"""onnxruntime's Tanh, Sigmoid, Exp, Softplus and Elu on this machine stay within the
recorded errors.

A sample of about 2^20 float32 inputs (random bit patterns and the hard places: near 0,
subnormals, where the outputs saturate or overflow, the recorded worst inputs) goes
through onnxruntime and is compared with 80-bit references written here, independently
of bench/ort_activation_error.py; Softplus and Elu on both of Eigen's paths (inputs in a
packet of 4, and a call's last few, which Eigen hands to the C library), and Elu for
other alphas against ``elu_bound``. A machine whose onnxruntime takes a worse code path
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
    elu_bound,
    error_bound,
    libc_version,
    ulp_at,
)

MLAS = ("Tanh", "Sigmoid", "Exp")
EIGEN = ("Softplus", "Elu")
OPS = MLAS + EIGEN
EDGES = (9.0, 9.01, 16.64, 17.0, 17.33, 18.0, 87.34, 88.72, 103.97, 1.0)
EDGES += (2.0**-24, 2.0**-25, 2.0**-126)
"""Where the outputs saturate, round to 1 (or ``e^x - 1`` to -1 or 0), leave the normal
range, overflow or vanish."""


def _session(
    op: str, dtype=np.float32, threads: int = 1, gemm: bool = False, alpha: float | None = None
):
    elem = TensorProto.FLOAT if dtype == np.float32 else TensorProto.DOUBLE
    shape = ["n", 2] if gemm else ["n"]
    attrs = {} if alpha is None else {"alpha": alpha}
    nodes, inits, source = [helper.make_node(op, ["h" if gemm else "x"], ["y"], **attrs)], [], "x"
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


def _exact(op: str, x: np.ndarray, alpha: float = 1.0) -> np.ndarray:
    """The function in long double (80-bit on x86: relative error about 1e-19)."""
    x = x.astype(np.longdouble)
    with np.errstate(over="ignore", under="ignore"):
        if op == "Tanh":
            return np.tanh(x)
        if op == "Exp":
            return np.exp(x)
        if op == "Softplus":
            return np.maximum(x, 0) + np.log1p(np.exp(-np.abs(x)))
        if op == "Elu":
            return np.where(x >= 0, x, np.longdouble(alpha) * np.expm1(np.minimum(x, 0)))
        e = np.exp(-np.abs(x))
        return np.where(x >= 0, 1 / (1 + e), e / (1 + e))


def _paths(op: str, x: np.ndarray, alpha: float | None = None) -> dict[str, np.ndarray]:
    """onnxruntime on ``x``: MLAS ops in one call; Softplus and Elu in a call padded to a
    multiple of 16 (every input in a packet of 4) and in calls of 3 (every input on Eigen's
    scalar path, the C library's expf/log1pf)."""
    run = _session(op, alpha=alpha)
    padded = np.resize(x, -(-x.size // 16) * 16)
    out = {"packets": run.run(None, {"x": padded})[0][: x.size]}
    if op in EIGEN:
        calls = [run.run(None, {"x": x[i : i + 3]})[0] for i in range(0, x.size, 3)]
        out["libm tail"] = np.concatenate(calls)
    return out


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


def _errors(op: str, x: np.ndarray, y: np.ndarray, dtype, alpha: float = 1.0):
    """(x, ulps, absolute) where the exact value is in range; asserts the rest overflow."""
    exact = _exact(op, x, alpha)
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
    if op in EIGEN:  # the scalar path one call per 3 inputs: a sixteenth of the sample
        x = np.unique(np.concatenate([x[::16], *(_neighbours(e, 64) for e in EDGES)]))
    recorded = MEASURED[op, "float32"]
    setup = check_runtime(ops={op}) or "this is a measured setup"
    for path, y in _paths(op, x).items():
        xs, ulps, absolute = _errors(op, x, y, np.float32)
        assert ulps.max() <= recorded.ulps, (
            f"{op} float32 ({path}): error {_worst(ulps, xs, ' ulps')}, over the "
            f"{recorded.ulps} ulps recorded by bench/ort_activation_error.py; {setup}"
        )
        assert absolute.max() <= recorded.absolute, (
            f"{op} float32 ({path}): error {_worst(absolute, xs)}, over the "
            f"{recorded.absolute} recorded by bench/ort_activation_error.py; {setup}"
        )


@pytest.mark.parametrize("alpha", [0.1, 4.0])
def test_elu_for_other_alphas_within_elu_bound(alpha):
    """``elu_bound``'s contract from the recorded alpha = 1 error: ``|ort - g| <=
    min(U s(g), A)``, ``s(g) = max(|g| 2^-23, 2^-149)``, on both paths, negative inputs."""
    alpha = float(np.float32(alpha))
    x = _sample("Elu")
    x = np.unique(np.concatenate([-np.abs(x[::8]), *(-_neighbours(e, 64) for e in EDGES)]))
    recorded = MEASURED["Elu", "float32"]
    ulps, absolute = elu_bound(recorded.ulps, recorded.absolute, alpha)
    for path, y in _paths("Elu", x, alpha).items():
        exact = _exact("Elu", x, alpha)
        err = np.abs(y.astype(np.longdouble) - exact)
        spacing = np.maximum(np.abs(exact) * 2.0**-23, 2.0**-149)
        ratio = err / np.minimum(ulps * spacing, absolute)
        assert ratio.max() <= 1.0, (path, alpha, _worst(ratio, x))


def test_elu_bound_is_the_identity_at_alpha_one_and_grows_with_alpha():
    assert elu_bound(5.0, 1e-7, 1.0) == (5.0, 1e-7)
    small, large = elu_bound(5.0, 1e-7, 0.5), elu_bound(5.0, 1e-7, 4.0)
    assert small[0] >= 6.0 and large[0] >= 21.0
    assert 0.5e-7 < small[1] < 1e-7 < 4e-7 < large[1]


@pytest.mark.parametrize("op", MLAS)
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


@pytest.mark.parametrize("op", MLAS)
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


@pytest.mark.parametrize("op", EIGEN)
def test_every_softplus_and_elu_result_is_one_of_the_two_paths(op):
    """However a result is reached (calls of every length, two threads, the fused Gemm),
    it is the packet path's or the scalar path's: in a call, the aligned fours in packets,
    the tail and an unaligned block's head on the scalar path (the sweep measures both).
    The scalar path is the C library's functions as bench/ort_activation_error.py calls
    them (``libm_path``), bit for bit."""
    x = _sample(op)[::29].copy()
    paths = _paths(op, x)
    packed, tail = paths["packets"], paths["libm tail"]
    np.testing.assert_array_equal(sweep.libm_path(op, x), tail)
    assert np.count_nonzero(packed != tail) > 50  # two functions indeed
    run = _session(op)
    start = 0
    for length in (1, 2, 3, 5, 7, 8, 15, 16, 17, 31, 33, 63, 65, 1000):
        piece = x[start : start + length].copy()
        got = run.run(None, {"x": piece})[0]
        whole = piece.size - piece.size % 4
        np.testing.assert_array_equal(got[:whole], packed[start : start + whole])
        np.testing.assert_array_equal(got[whole:], tail[start + whole : start + piece.size])
        start += length
    two = _session(op, threads=2).run(None, {"x": x})[0]
    assert np.all((two == packed) | (two == tail))
    moderate = np.abs(x) < 1e30  # the identity Gemm is exact on these (no inf * 0)
    pairs = x[moderate][: np.count_nonzero(moderate) // 2 * 2].reshape(-1, 2)
    fused = _session(op, gemm=True).run(None, {"x": pairs})[0].ravel()
    np.testing.assert_array_equal(fused, packed[moderate][: pairs.size])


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
    v = np.concatenate([rng.normal(size=4096) * 10.0 ** rng.uniform(-50, 40, 4096), [0.0]])
    np.testing.assert_array_equal(sweep.ulp32(v), ulp_at(v, np.float32))


def test_the_sweep_records_softplus_and_elu_beside_what_was_there():
    """``--write`` for some ops keeps the other ops' rows, runs and notes (also from the
    section's earlier one-run form), and the Eigen ops' two paths merge into one bound."""
    old = "\n".join(
        [
            sweep.TITLE,
            "",
            "`python bench/ort_activation_error.py --write`; 2026-12-20 00:26 UTC.",
            "Machine: AMD EPYC; onnxruntime 1.32.0; one thread.",
            "",
            *sweep.HEADER,
            "| Tanh | float32 | 4,278,190,082 | 104 | 0 | 3e-7 | 8 | 2 | 1 (1) | [-1, 1] | 0 | 2 |",
            "| Tanh | float64 | 100,000,000 | 8 | 14 | 9e-16 | 14 | 1 | 1 (1) | [-1, 1] | - | 5 |",
            "",
            "The worst inputs, with onnxruntime's result and the exact value:",
            "",
            "- Tanh float32, largest ulps: x = 1e-38, onnxruntime 1e-38, exact 1e-38",
        ]
    )
    runs, rows, notes = sweep.parse_section(old)
    assert len(runs) == 1 and runs[0].startswith("- Tanh: `python bench/")
    assert len(rows) == 2 and len(notes) == 1
    x = np.array([-20.0, -1.0, 0.5, 3.0], np.float32)
    exact = sweep.reference("Softplus", x.astype(np.float64))
    packed, tail = (
        sweep.Sweep("Softplus", "float32", "packets"),
        sweep.Sweep("Softplus", "float32", "libm tail"),
    )
    packed.add(x, sweep.packets(sweep.session("Softplus"), x), exact)
    tail.add(x, sweep.libm_path("Softplus", x), exact)
    text = sweep.section([packed, tail], False, "python bench/ort_activation_error.py", old)
    assert "| Tanh | float32 | 4,278,190,082 |" in text and "| Tanh | float64 |" in text
    assert "| Softplus, packets | float32 | 4 |" in text and "| Softplus, libm tail |" in text
    assert "- Tanh: `python bench/ort_activation_error.py --write`" in text
    assert "- Tanh float32, largest ulps" in text and "- Softplus, libm tail float32" in text
    assert (
        text.index("| Tanh | float32") < text.index("| Softplus") < text.index("| Tanh | float64")
    )
    again = sweep.section([packed, tail], False, "python bench/ort_activation_error.py", text)
    assert again.count("| Softplus, packets") == 1 and again.count("- Softplus: `") == 1
    pasted = sweep.paste([packed, tail], full=False)
    assert pasted.count('("Softplus", "float32")') == 1
    assert f"{sweep.round_up(max(packed.ulps.value, tail.ulps.value))!r}" in pasted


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
    assert {op for op, dtype in MEASURED if dtype == "float64"} == set(MLAS)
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
    # Softplus and Elu call the C library: its version matters for them, and only them
    version, features = setup.onnxruntime, setup.cpu_features
    assert check_runtime(version, features, ops={"Softplus"}, libc=setup.libc) is None
    other_libc = check_runtime(version, features, ops={"Elu", "Tanh"}, libc="glibc 2.17")
    assert "glibc 2.17" in other_libc and setup.libc in other_libc and "Tanh, Elu" in other_libc
    assert check_runtime(version, features, ops={"Tanh"}, libc="glibc 2.17") is None
    assert libc_version() == "" or libc_version().split()[0] in ("glibc", "musl")
    monkeypatch.setattr(ort_error, "cpu_features", lambda: None)  # no /proc/cpuinfo
    assert "unknown CPU features" in check_runtime(setup.onnxruntime)
