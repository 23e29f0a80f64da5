"""A goal-conditioned view of PandaReachEnv, shaped like panda-gym and gymnasium-robotics."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ivspec.envs.panda import kernels
from ivspec.envs.panda.constants import N_ACTIVE, WORKSPACE_HIGH, WORKSPACE_LOW
from ivspec.envs.panda.env import PandaReachEnv


class PandaReachGoalEnv(gym.Wrapper):
    """Dict observations ``observation`` / ``achieved_goal`` / ``desired_goal``.

    - ``observation``: the 6 normalised joint angles (float32, [0, 1]), as in the flat env;
    - ``achieved_goal``: the flange position, metres (float64);
    - ``desired_goal``: the target position, metres (float64).

    Goals are in metres within :data:`~ivspec.envs.panda.constants.WORKSPACE_LOW` ..
    ``WORKSPACE_HIGH``. Rewards, termination and ``info`` are the wrapped env's;
    :meth:`compute_reward` gives the goal term alone (+1 within ``tolerance``, else 0,
    vectorised, for hindsight relabelling): the -1 at the time limit is not a goal term.
    """

    def __init__(self, env: PandaReachEnv | None = None, **kwargs: Any) -> None:
        if env is None:
            env = PandaReachEnv(**kwargs)
        elif kwargs:
            raise ValueError("pass either an env or its constructor arguments, not both")
        base = env.unwrapped
        if not isinstance(base, PandaReachEnv):
            raise TypeError(f"PandaReachGoalEnv wraps a PandaReachEnv, not {type(base).__name__}")
        super().__init__(env)
        low = np.array(WORKSPACE_LOW)
        high = np.array(WORKSPACE_HIGH)
        goal = spaces.Box(low, high, shape=(3,), dtype=np.float64)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(0.0, 1.0, shape=(N_ACTIVE,), dtype=np.float32),
                "achieved_goal": goal,
                "desired_goal": goal,
            }
        )
        self._base = base

    def _dict(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        achieved = np.empty(3)
        kernels._position_deg(self._base.q_deg, achieved)
        low, high = np.array(WORKSPACE_LOW), np.array(WORKSPACE_HIGH)
        return {
            "observation": np.asarray(obs[:N_ACTIVE], dtype=np.float32).copy(),
            "achieved_goal": np.clip(achieved, low, high),
            "desired_goal": np.clip(self._base.target_position, low, high),
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self._dict(obs), info

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._dict(obs), reward, terminated, truncated, info

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray:
        """+1.0 where ``|achieved - desired| <= tolerance``, else 0.0 (over leading axes)."""
        d = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return (d <= self._base.params.tolerance).astype(np.float64)

    def compute_terminated(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray:
        """True where the goal is reached (the env terminates there)."""
        return self.compute_reward(achieved_goal, desired_goal, info) > 0

    def compute_truncated(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray:
        """Always False: truncation depends on the step count, not on the goals."""
        shape = np.shape(np.asarray(achieved_goal))[:-1]
        return np.zeros(shape, dtype=bool)
