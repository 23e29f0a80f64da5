"""ONNX models as networks the engine can bound."""

from ivspec.network.mlp import mlp_network, random_mlp
from ivspec.network.network import AffineLayer, Network
from ivspec.network.onnx_loader import (
    SUPPORTED_OPS,
    ModelMismatchError,
    ModelOverflowError,
    ModelTooLargeError,
    UnsupportedModelError,
    load_network,
)

__all__ = [
    "SUPPORTED_OPS",
    "AffineLayer",
    "ModelMismatchError",
    "ModelOverflowError",
    "ModelTooLargeError",
    "Network",
    "UnsupportedModelError",
    "load_network",
    "mlp_network",
    "random_mlp",
]
