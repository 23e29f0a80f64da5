"""A tiny batched environment with the interface of ``BatchedPandaReach``, for trainer tests.

Three "joints" p in [0, 1]^3 chase a target t in [0, 1]^3; action 2j raises p_j by
``step``, 2j+1 lowers it; actions 6..11 do nothing. The observation is
``(p0, p1, p2, 0.5, 0.5, 0.5, t0, t1, t2)``. +1 and termination within ``tolerance``
(max norm), -1 and truncation at ``max_steps``. Auto-resets, reporting ``final_obs``.
``n_actions`` (default 12, at least 6) sizes the action space: the network's outputs.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces


class FakeBatchedReach:
    def __init__(self, n_envs, seed=0, tolerance=0.05, step_deg=2.0, max_steps=30, n_actions=12):
        self.n = n_envs
        self.single_observation_space = spaces.Box(0.0, 1.0, shape=(9,), dtype=np.float32)
        self.single_action_space = spaces.Discrete(n_actions)
        self.rng = np.random.default_rng(seed)
        self.tolerance = tolerance
        self.step_size = step_deg / 20.0
        self.max_steps = max_steps
        self.p = np.zeros((n_envs, 3))
        self.t = np.zeros((n_envs, 3))
        self.steps = np.zeros(n_envs, dtype=np.int64)
        self.controller_calls = 0

    def _obs(self):
        half = np.full((self.n, 3), 0.5)
        return np.concatenate([self.p, half, self.t], axis=1).astype(np.float32)

    def _reset(self, mask):
        k = int(mask.sum())
        self.p[mask] = self.rng.random((k, 3))
        self.t[mask] = self.rng.random((k, 3))
        self.steps[mask] = 0

    def reset(self):
        self._reset(np.ones(self.n, dtype=bool))
        return self._obs()

    def controller_actions(self):
        self.controller_calls += 1
        err = self.t - self.p
        j = np.abs(err).argmax(axis=1)
        up = err[np.arange(self.n), j] > 0
        return (2 * j + np.where(up, 0, 1)).astype(np.int64)

    def step(self, actions):
        actions = np.asarray(actions)
        joint, sign = actions // 2, np.where(actions % 2 == 0, 1.0, -1.0)
        moving = joint < 3
        rows = np.flatnonzero(moving)
        new = self.p[rows, joint[rows]] + sign[rows] * self.step_size
        violation = np.zeros(self.n, dtype=bool)
        violation[rows] = (new < 0) | (new > 1)
        self.p[rows, joint[rows]] = np.clip(new, 0.0, 1.0)
        self.steps += 1
        distance = np.abs(self.p - self.t).max(axis=1)
        terminated = distance <= self.tolerance
        truncated = ~terminated & (self.steps >= self.max_steps)
        reward = np.where(terminated, 1.0, np.where(truncated, -1.0, 0.0)).astype(np.float32)
        final = self._obs()
        done = terminated | truncated
        self._reset(done)
        info = {
            "limit_violation": violation,
            "distance": distance,
            "is_success": terminated.copy(),
            "final_obs": final,
        }
        return self._obs(), reward, terminated, truncated, info
