"""torch.onnx.export of nn.Sequential MLPs (with normalisation and BatchNorm) loads and matches."""

from __future__ import annotations

import io

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

from ivspec.network import load_network  # noqa: E402


class Normalise(torch.nn.Module):
    def __init__(self, mean, std) -> None:
        super().__init__()
        self.register_buffer("mean", torch.as_tensor(mean))
        self.register_buffer("std", torch.as_tensor(std))

    def forward(self, x):
        return (x - self.mean) / self.std


def _mlp(n_in: int, norm: bool, batchnorm: bool, dtype) -> torch.nn.Module:
    torch.manual_seed(n_in)
    parts: list[torch.nn.Module] = []
    if norm:
        parts.append(Normalise(torch.linspace(-1, 1, n_in), torch.linspace(0.5, 2, n_in)))
    parts += [torch.nn.Linear(n_in, 32)]
    if batchnorm:
        bn = torch.nn.BatchNorm1d(32)
        bn.running_mean.uniform_(-1, 1)
        bn.running_var.uniform_(0.5, 2)
        bn.weight.data.uniform_(0.5, 1.5)
        parts.append(bn)
    parts += [
        torch.nn.ReLU(),
        torch.nn.Linear(32, 16),
        torch.nn.ReLU(),
        torch.nn.Dropout(0.1),
        torch.nn.Linear(16, 3),
    ]
    return torch.nn.Sequential(*parts).to(dtype).eval()


def _export(net, n_in: int, dtype, opset: int, dynamic: bool) -> bytes:
    buffer = io.BytesIO()
    kwargs = {"dynamic_axes": {"x": {0: "batch"}, "y": {0: "batch"}}} if dynamic else {}
    torch.onnx.export(
        net,
        torch.zeros(1, n_in, dtype=dtype),
        buffer,
        opset_version=opset,
        input_names=["x"],
        output_names=["y"],
        dynamo=False,
        **kwargs,
    )
    return buffer.getvalue()


@pytest.mark.parametrize("opset", [9, 13, 17])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("norm,batchnorm", [(False, False), (True, False), (True, True)])
def test_torch_export_loads_and_matches(opset, dtype, norm, batchnorm):
    n_in = 6
    net = _mlp(n_in, norm, batchnorm, dtype)
    data = _export(net, n_in, dtype, opset, dynamic=opset != 13)
    loaded = load_network(data)
    assert len(loaded.layers) == 3
    assert loaded.dtype == (np.float32 if dtype == torch.float32 else np.float64)
    assert ("BatchNormalization" in loaded.ops) == batchnorm
    x = np.random.default_rng(1).uniform(-3, 3, (32, n_in))
    x = x.astype(loaded.dtype).astype(np.float64)
    with torch.no_grad():
        y_torch = net(torch.as_tensor(x, dtype=dtype)).double().numpy()
    tol = 1e-4 if dtype == torch.float32 else 1e-11
    np.testing.assert_allclose(loaded.forward(x), loaded.run_onnx(x), rtol=tol, atol=tol)
    np.testing.assert_allclose(loaded.forward(x), y_torch, rtol=tol, atol=tol)
