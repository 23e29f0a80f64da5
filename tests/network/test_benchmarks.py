"""Every shared benchmark network loads and matches onnxruntime."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.network import load_network
from ivspec.network.check import check_against_onnxruntime
from tests.conftest import require_shared


def _nets(family: str):
    return sorted((require_shared("benchmarks", family) / "onnx").glob("*.onnx"))


def test_acasxu_nets():
    nets = _nets("acasxu")
    assert len(nets) == 9
    for path in nets:
        net = load_network(path)
        assert net.ops == ("Add", "Flatten", "MatMul", "Relu", "Sub")
        assert net.input_shape == (1, 1, 1, 5) and net.n_inputs == 5 and net.n_outputs == 5
        assert [layer.n_out for layer in net.layers] == [50] * 6 + [5]
        assert net.opset == 8 and net.dtype == np.float32
        assert check_against_onnxruntime(net, str(path), samples=32, seed=3) <= 1.0


@pytest.mark.parametrize("name,n_in,n_out", [("cartpole", 4, 2), ("lunarlander", 8, 4)])
def test_rl_nets(name, n_in, n_out):
    path = require_shared("benchmarks", "rl", "onnx", f"{name}.onnx")
    net = load_network(path)
    assert net.ops == ("Flatten", "Gemm", "Relu")
    assert (net.n_inputs, net.n_outputs) == (n_in, n_out)
    assert [layer.relu for layer in net.layers] == [True, True, False]
    x = np.random.default_rng(0).uniform(-1, 1, (64, n_in)).astype(np.float32).astype(float)
    np.testing.assert_allclose(net.forward(x), net.run_onnx(x), rtol=1e-4, atol=1e-5)
