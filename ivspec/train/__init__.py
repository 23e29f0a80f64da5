"""A Double-DQN trainer for batched environments, the Panda case study's recipe on top of it,
and the ONNX export (needs the ``rl`` extra).

``ddqn`` is the algorithm (environment-agnostic), ``shaping`` the Panda task's dense rewards
as an environment wrapper, ``panda`` the recipe (``TrainConfig.for_variant``,
``train_panda``). Names are imported on first use: ``evaluate`` needs onnxruntime only, not
torch.
"""

from __future__ import annotations

from ivspec.lazy import lazy_exports

_API = {
    "DDQNConfig": "ivspec.train.ddqn",
    "PandaRecipe": "ivspec.train.panda",
    "TrainConfig": "ivspec.train.panda",
    "train_panda": "ivspec.train.panda",
    "ShapedRewards": "ivspec.train.shaping",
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


__getattr__, __dir__ = lazy_exports(__name__, _API)
