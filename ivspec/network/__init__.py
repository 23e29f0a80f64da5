"""ONNX models as networks the engine can bound."""

from ivspec.network.mlp import mlp_network, random_mlp
from ivspec.network.network import AffineLayer, Network

__all__ = ["AffineLayer", "Network", "mlp_network", "random_mlp"]
