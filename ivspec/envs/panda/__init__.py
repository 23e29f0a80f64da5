"""The Franka Panda reaching task: DH kinematics, the Gymnasium env, its batched twin, the
directional controller and a goal-dict view. See ``docs/panda-env.md``."""

from __future__ import annotations

from ivspec.envs.panda.batched import BatchedPandaReach, BatchedStepInfo
from ivspec.envs.panda.controller import (
    DirectionalController,
    EpisodeResult,
    directional_action,
    directional_actions,
    fine_approach,
    run_controller_episode,
)
from ivspec.envs.panda.env import PandaReachEnv
from ivspec.envs.panda.goal import PandaReachGoalEnv
from ivspec.envs.panda.kinematics import forward_kinematics, forward_kinematics_numpy

__all__ = [
    "BatchedPandaReach",
    "BatchedStepInfo",
    "DirectionalController",
    "EpisodeResult",
    "PandaReachEnv",
    "PandaReachGoalEnv",
    "directional_action",
    "directional_actions",
    "fine_approach",
    "forward_kinematics",
    "forward_kinematics_numpy",
    "run_controller_episode",
]
