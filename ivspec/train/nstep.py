"""n-step returns for batched environments: one step's transitions become n-step ones.

An addition beyond the paper (which uses one-step Double DQN): with the Panda task's
sparse reward, a return over ``n`` steps carries the +1 of a success ``n`` times further
back per update. Each environment's window stops at its episode's end, so a transition
never mixes two episodes.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ivspec.train.replay import ReplayBuffer


class NStepWriter:
    """Collects batched one-step transitions and writes ``n``-step ones to a buffer.

    Each :meth:`add` takes one batched step (``real_next_obs`` already the final
    observation where an episode ended); once ``n`` steps are held, the oldest step is
    written as ``(s_t, a_t, sum_k gamma^k r_{t+k}, s_{t+m}, terminated, m)`` with ``m``
    the steps until the window's end or the episode's, whichever comes first.
    """

    def __init__(self, buffer: ReplayBuffer, n: int) -> None:
        if n < 1:
            raise ValueError("n-step returns need n >= 1")
        self.buffer = buffer
        self.n = int(n)
        self._steps: deque[tuple[np.ndarray, ...]] = deque()

    def add(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        real_next_obs: np.ndarray,
        terminated: np.ndarray,
        done: np.ndarray,
        gamma: float,
    ) -> None:
        """Take one batched step; write the oldest held step once ``n`` are held."""
        self._steps.append(
            (
                np.asarray(obs, dtype=np.float32),
                np.asarray(actions, dtype=np.int64),
                np.asarray(rewards, dtype=np.float64),
                np.asarray(real_next_obs, dtype=np.float32),
                np.asarray(terminated, dtype=bool),
                np.asarray(done, dtype=bool),
            )
        )
        if len(self._steps) == self.n:
            self._emit(gamma)
            self._steps.popleft()

    def _emit(self, gamma: float) -> None:
        obs, actions = self._steps[0][0], self._steps[0][1]
        n_envs = obs.shape[0]
        ret = np.zeros(n_envs)
        next_obs = np.array(self._steps[0][3], copy=True)
        terminated = np.zeros(n_envs, dtype=bool)
        steps = np.zeros(n_envs, dtype=np.float32)
        open_ = np.ones(n_envs, dtype=bool)  # the episode has not ended inside the window yet
        for k, (_, _, rewards, real_next, term, done) in enumerate(self._steps):
            ret[open_] += gamma**k * rewards[open_]
            steps[open_] = k + 1
            next_obs[open_] = real_next[open_]
            terminated[open_] = term[open_]
            open_ &= ~done
        self.buffer.add(
            obs, actions, ret.astype(np.float32), next_obs, terminated.astype(np.float32), steps
        )
