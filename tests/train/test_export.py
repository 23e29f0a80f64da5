"""ONNX export: shapes, a dynamic batch, outputs equal torch's, readable by ivspec."""

from __future__ import annotations

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from ivspec.train.ddqn import QNetwork
from ivspec.train.export import _export_weights, export_onnx


def _policy(seed: int = 0, centred: bool = False) -> QNetwork:
    torch.manual_seed(seed)
    return QNetwork(9, 12, (64, 64), centred)


def _run(path, x):
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(["output"], {"input": x})[0]


def _dims(value_info):
    return [d.dim_param or d.dim_value for d in value_info.type.tensor_type.shape.dim]


@pytest.mark.parametrize("centred", [False, True])
@pytest.mark.parametrize("writer", ["torch", "weights"])
def test_outputs_equal_torch(tmp_path, writer, centred):
    policy = _policy(centred=centred)
    path = tmp_path / "model.onnx"
    if writer == "torch":
        assert export_onnx(policy, path) == path
    else:
        _export_weights(policy, path)
    model = onnx.load(str(path))
    assert _dims(model.graph.input[0]) == ["batch", 9]
    assert _dims(model.graph.output[0]) == ["batch", 12]
    assert {node.op_type for node in model.graph.node} <= {"Gemm", "Relu", "MatMul", "Add"}
    x = np.random.default_rng(1).random((37, 9), dtype=np.float32)
    with torch.no_grad():
        expected = policy(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(_run(path, x), expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(_run(path, x[:1]), expected[:1], rtol=1e-5, atol=1e-6)


def test_centring_is_folded_into_the_first_layer(tmp_path):
    """The centred network's export is the plain network whose first layer absorbs
    ``x -> 2x - 1``: still only Gemm/Relu nodes, computing the plain network on 2x - 1."""
    centred, plain = _policy(4, centred=True), _policy(4)
    x = np.random.default_rng(5).random((64, 9), dtype=np.float32)
    with torch.no_grad():
        as_is = plain(torch.from_numpy(x)).numpy()
        assert not np.allclose(centred(torch.from_numpy(x)).numpy(), as_is)
        shifted = plain(torch.from_numpy(2 * x - 1)).numpy()
    before = [p.detach().clone() for p in centred.parameters()]
    path = export_onnx(centred, tmp_path / "centred.onnx")
    ops = {node.op_type for node in onnx.load(str(path)).graph.node}
    assert ops <= {"Gemm", "Relu", "MatMul", "Add"}
    np.testing.assert_allclose(_run(path, x), shifted, rtol=1e-5, atol=1e-5)
    # exporting folds a copy: the network being trained keeps its own weights
    assert all(torch.equal(a, b) for a, b in zip(before, centred.parameters(), strict=True))


def test_rejects_non_mlp(tmp_path):
    with pytest.raises(ValueError):
        export_onnx(torch.nn.Sequential(torch.nn.Linear(9, 12), torch.nn.Tanh()), tmp_path / "m")


def test_load_network_accepts_export(tmp_path):
    import ivspec.network as network_pkg

    policy = _policy(3)
    path = export_onnx(policy, tmp_path / "model.onnx")
    network = network_pkg.load_network(path)
    assert (network.n_inputs, network.n_outputs) == (9, 12)
    x = np.random.default_rng(2).random((5, 9), dtype=np.float32)
    with torch.no_grad():
        expected = policy(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(network.forward(x), expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(network.run_onnx(x), expected, rtol=1e-5, atol=1e-6)
