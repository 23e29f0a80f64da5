"""The DDQN trainer of the Panda case study and its ONNX export (needs the ``rl`` extra).

Names are imported on first use: ``evaluate`` needs onnxruntime only, not torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_API = {
    "TrainConfig": "ivspec.train.ddqn",
    "TrainProgress": "ivspec.train.ddqn",
    "TrainResult": "ivspec.train.ddqn",
    "QNetwork": "ivspec.train.ddqn",
    "train": "ivspec.train.ddqn",
    "load_checkpoint": "ivspec.train.ddqn",
    "ReplayBuffer": "ivspec.train.replay",
    "export_onnx": "ivspec.train.export",
    "EvalResult": "ivspec.train.evaluate",
    "evaluate": "ivspec.train.evaluate",
    "plot_curves": "ivspec.train.curves",
    "read_log": "ivspec.train.log",
}

__all__ = sorted(_API)


def __getattr__(name: str) -> Any:
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'ivspec.train' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
