"""Environments shipped with ivspec. Importing this package registers them with Gymnasium:

- ``ivspec/PandaReach-v0``: :class:`ivspec.envs.panda.PandaReachEnv`; it counts its own
  time limit (its -1 reward comes on the last step), so it is registered with
  ``max_episode_steps=None`` and Gymnasium adds no ``TimeLimit``.
"""

from __future__ import annotations

import gymnasium as gym

PANDA_REACH_ID = "ivspec/PandaReach-v0"

if PANDA_REACH_ID not in gym.registry:
    gym.register(
        id=PANDA_REACH_ID,
        entry_point="ivspec.envs.panda.env:PandaReachEnv",
        max_episode_steps=None,
    )

__all__ = ["PANDA_REACH_ID"]
