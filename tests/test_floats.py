"""``fed_box``: every value a model may be fed from a box lies in it, under a session that
flushes subnormals to zero (FTZ) or reads them as zero (DAZ) too: a box reaching into
``(-tiny, tiny)`` holds 0. Against an exhaustive model of the rounding, against
onnxruntime's own Cast with ``session.set_denormal_as_zero``, and through the bounder."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from onnx import TensorProto, helper, numpy_helper

from ivspec.floats import FLOAT32_TINY, FLOAT64_TINY, fed_box, widen_float32

SCALE = 2.0**100
"""The test model's weight: a subnormal float32 times it is exact and far from 0."""


def _fed_values(x: np.ndarray) -> list[np.ndarray]:
    """What a float64 ``x`` may become as a float32 input: its nearest float32, and 0 where
    that is subnormal or ``x`` is below tiny (tininess before rounding)."""
    nearest = x.astype(np.float32).astype(np.float64)
    flushed = np.where((np.abs(nearest) < FLOAT32_TINY) | (np.abs(x) < FLOAT32_TINY), 0.0, nearest)
    return [nearest, flushed]


def _delicate(rng, n: int) -> np.ndarray:
    """float64 values around the float32 subnormal range, both signs, with exact edges."""
    mags = 2.0 ** rng.uniform(-160, -110, n)
    edges = np.array([FLOAT32_TINY, FLOAT32_TINY * (1 - 2.0**-30), 2.0**-149, 2.0**-150, 1e-40])
    x = np.concatenate([mags, edges, np.nextafter(edges, 0), np.nextafter(edges, 1)])
    return x * rng.choice([-1.0, 1.0], x.size)


def test_a_point_flushed_to_zero_stays_in_the_box():
    rng = np.random.default_rng(0)
    x = _delicate(rng, 20_000)
    for width in (0.0, 1e-45, 1e-39, 1e-3):
        lo, hi = x, x + width
        flo, fhi = fed_box(lo, hi, np.float32)
        for point in (lo, hi, lo + 0.5 * (hi - lo)):
            for fed in _fed_values(point):
                assert np.all((flo <= fed) & (fed <= fhi))
    flo, fhi = fed_box(np.array([1e-40, -3e-39]), np.array([1e-40, -3e-39]), np.float32)
    assert flo[0] == 0.0 < fhi[0] and flo[1] < 0.0 == fhi[1]


def test_float64_subnormals_reach_zero():
    lo = np.array([1e-310, -1e-300, 2.0**-1022, -1e-310, 0.5])
    hi = np.array([1e-310, 1.0, 1.0, -1e-320, 0.75])
    flo, fhi = fed_box(lo, hi, np.float64)
    assert flo.tolist() == [0.0, -1e-300, 2.0**-1022, -1e-310, 0.5]
    assert fhi.tolist() == [1e-310, 1.0, 1.0, 0.0, 0.75]
    assert FLOAT64_TINY == 2.0**-1022


def test_the_common_path_is_unchanged():
    """Boxes holding 0 or clear of the subnormal range: the float32 corners, bit for bit."""
    rng = np.random.default_rng(1)
    lo = rng.uniform(-2, 2, (256, 9))
    hi = lo + rng.uniform(0, 1, lo.shape)
    lo[:8], hi[:8] = 0.0, 1.0
    lo[8:16], hi[8:16] = FLOAT32_TINY, FLOAT32_TINY  # tiny itself is normal
    for a, b in zip(fed_box(lo, hi, np.float32), widen_float32(lo, hi), strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(fed_box(lo, hi, np.float64), (lo, hi), strict=True):
        np.testing.assert_array_equal(a, b)


def _cast_model(act: str | None) -> bytes:
    """float64 x -> Cast(float32) -> MatMul by SCALE * I [-> act]: onnxruntime's fed input,
    scaled, readable in the output."""
    nodes = [
        helper.make_node("Cast", ["x"], ["c"], to=TensorProto.FLOAT),
        helper.make_node("MatMul", ["c", "W"], ["z" if act else "y"]),
    ]
    if act:
        nodes.append(helper.make_node(act, ["z"], ["y"]))
    weight = numpy_helper.from_array((np.eye(4) * SCALE).astype(np.float32), "W")
    graph = helper.make_graph(
        nodes,
        "g",
        [helper.make_tensor_value_info("x", TensorProto.DOUBLE, ["b", 4])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, ["b", 4])],
        initializer=[weight],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 7
    return model.SerializeToString()


_FLUSHING = """
import sys
import numpy as np
import onnxruntime as ort
options = ort.SessionOptions()
options.add_session_config_entry("session.set_denormal_as_zero", "1")
with open(sys.argv[1], "rb") as f:
    session = ort.InferenceSession(f.read(), options, providers=["CPUExecutionProvider"])
np.save(sys.argv[3], session.run(None, {"x": np.load(sys.argv[2])})[0])
"""


def _flushing_run(data: bytes, x: np.ndarray, tmp_path) -> np.ndarray:
    """The model on onnxruntime with ``session.set_denormal_as_zero``, in a process of its
    own: the option sets the calling thread's FTZ/DAZ too, which would flush this test
    process's numpy arithmetic from then on. Skips where nothing is flushed."""
    (tmp_path / "m.onnx").write_bytes(data)
    np.save(tmp_path / "x.npy", x)
    files = [str(tmp_path / name) for name in ("m.onnx", "x.npy", "y.npy")]
    subprocess.run([sys.executable, "-c", _FLUSHING, *files], check=True, timeout=120)
    y = np.load(tmp_path / "y.npy").astype(np.float64)
    if not np.any(y == 0.0):
        why = "this onnxruntime flushed nothing: the FTZ/DAZ case does not arise here"
        if os.environ.get("CI"):
            pytest.fail(why)  # CI runs the pinned onnxruntime, which does flush
        pytest.skip(why)
    return y


def _subnormal_rows(n: int) -> np.ndarray:
    rng = np.random.default_rng(2)
    x = 2.0 ** rng.uniform(-150, -127, (n, 4)) * rng.choice([-1.0, 1.0], (n, 4))
    x[:, 0] = 1e-40  # a subnormal float32 far above the smallest one: flushed, not rounded
    return x


def test_what_onnxruntimes_cast_feeds_is_in_the_box(tmp_path):
    from tests.network.graphs import run

    data = _cast_model(None)
    x = _subnormal_rows(10_000)
    flo, fhi = fed_box(x, x, np.float32)
    nearest = run(data, x).astype(np.float64) / SCALE  # exact: SCALE is a power of two
    np.testing.assert_array_equal(nearest, x.astype(np.float32))  # the default: rounding
    flushed = _flushing_run(data, x, tmp_path) / SCALE
    assert np.all(flushed[:, 0] == 0.0)
    for fed in (nearest, flushed):
        assert np.all((flo <= fed) & (fed <= fhi))
    before = widen_float32(x, x)  # the box before zero was added: the flushed values leave it
    assert not np.any((before[0][:, 0] <= 0.0) & (0.0 <= before[1][:, 0]))


@pytest.mark.parametrize("act", ["Relu", "Tanh"])
@pytest.mark.parametrize("method", ["interval", "symbolic"])
def test_bounds_hold_for_a_flushing_session(method, act, tmp_path):
    """A float32 model behind the Cast (ReLU: the float32 interval kernels' own rounding of
    the box; Tanh: ``fed_box``): the bounds of each point box, and their linear functions
    at the point, with and without the whole-network interval pass, hold what a flushing
    onnxruntime computes, and what the default one does."""
    from ivspec.engine.bounds import Bounder
    from ivspec.network import load_network

    data = _cast_model(act)
    net = load_network(data)
    assert net.dtype == np.float32
    x = _subnormal_rows(512)
    bounder = Bounder(net, np.eye(4), np.zeros(4), method)
    outputs = (net.run_onnx(x), _flushing_run(data, x, tmp_path))
    for whole in (True, False):
        res = bounder.bound(x, x, linear=True, whole_interval=whole)
        fn = res.linear
        low = np.einsum("bmn,bn->bm", fn.lower_coef, x) + fn.lower_const
        up = np.einsum("bmn,bn->bm", fn.upper_coef, x) + fn.upper_const
        for y in outputs:
            assert np.all((res.lower <= y) & (y <= res.upper))
            assert np.all((low <= y) & (y <= up))
