"""Export a trained Q network to ONNX: input ``(batch, obs_dim)``, output ``(batch, n_actions)``
(``(batch, 9)`` and ``(batch, 12)`` for the Panda task)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

INPUT_NAME = "input"
OUTPUT_NAME = "output"
OPSET = 17


def export_onnx(policy: nn.Module, path: str | Path) -> Path:
    """Write ``policy`` (a float32 ReLU MLP) to ``path`` as ONNX with a dynamic batch dimension.

    A policy with an ``as_mlp()`` method (the trainer's ``QNetwork``, which folds its input
    centring into its first layer) is exported as the plain Linear/ReLU stack that method
    returns.

    Uses torch's TorchScript exporter (``dynamo=False``: the dynamo exporter
    needs onnxscript); where a torch without it is installed, the weights are
    written directly as a ``Gemm``/``Relu`` graph instead. Returns ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    policy = _plain(policy.to("cpu").eval())
    n_in = _linears(policy)[0].in_features
    try:
        _export_torch(policy, path, n_in)
    except (TypeError, ImportError, ModuleNotFoundError):
        _export_weights(policy, path)
    import onnx

    onnx.checker.check_model(onnx.load(str(path)))
    return path


def _export_torch(policy: nn.Module, path: Path, n_in: int) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter is deprecated, not broken
        torch.onnx.export(
            policy,
            (torch.zeros(1, n_in, dtype=torch.float32),),
            str(path),
            dynamo=False,
            input_names=[INPUT_NAME],
            output_names=[OUTPUT_NAME],
            dynamic_axes={INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}},
            opset_version=OPSET,
            do_constant_folding=True,
        )


def _export_weights(policy: nn.Module, path: Path) -> None:
    """The same graph without torch.onnx: ``Gemm(transB=1) -> Relu -> ... -> Gemm``."""
    from ivspec.network.mlp import mlp_onnx_bytes

    linears = _linears(policy)
    weights = [layer.weight.detach().numpy().astype(np.float32) for layer in linears]
    biases = [
        (
            layer.bias.detach().numpy() if layer.bias is not None else np.zeros(layer.out_features)
        ).astype(np.float32)
        for layer in linears
    ]
    path.write_bytes(mlp_onnx_bytes(weights, biases, np.float32, OPSET))


def _plain(policy: nn.Module) -> nn.Module:
    """``policy.as_mlp()`` where the policy has one (in eval mode), else ``policy``."""
    as_mlp = getattr(policy, "as_mlp", None)
    return as_mlp().eval() if callable(as_mlp) else policy


def _linears(policy: nn.Module) -> list[nn.Linear]:
    """The Linear layers of a ReLU MLP (after :func:`_plain`), in order; anything else is
    refused."""
    policy = _plain(policy)
    linears = []
    for module in policy.modules():
        if isinstance(module, nn.Linear):
            linears.append(module)
        elif not isinstance(module, (nn.ReLU, nn.Sequential)) and module is not policy:
            raise ValueError(f"export_onnx supports Linear/ReLU MLPs, not {type(module).__name__}")
    if not linears:
        raise ValueError("export_onnx: the policy has no Linear layer")
    return linears
