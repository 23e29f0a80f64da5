"""The replay buffer: a numpy ring buffer of transitions, written a batch at a time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Batch:
    """Transitions sampled from the buffer, as numpy arrays of one length."""

    obs: np.ndarray
    """(B, obs_dim) float32: the observation the action was chosen in."""
    actions: np.ndarray
    """(B,) int64."""
    rewards: np.ndarray
    """(B,) float32."""
    next_obs: np.ndarray
    """(B, obs_dim) float32: the observation after the action; for the last step of an
    episode, the episode's own final observation (never the next episode's first)."""
    terminated: np.ndarray
    """(B,) float32, 1 where the episode ended by termination (no bootstrap); 0 otherwise,
    truncation included (bootstrap from ``next_obs``)."""
    n_steps: np.ndarray | None = None
    """(B,) float32: environment steps between ``obs`` and ``next_obs`` (the bootstrap is
    discounted by ``gamma ** n_steps``); None means 1 for every transition."""


class ReplayBuffer:
    """A fixed-capacity ring buffer, sampled uniformly; the oldest transitions are
    overwritten first."""

    def __init__(self, capacity: int, obs_dim: int) -> None:
        if capacity < 1:
            raise ValueError("a replay buffer needs a capacity of at least 1")
        self.capacity = int(capacity)
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.actions = np.zeros(capacity, dtype=np.int64)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        self.n_steps = np.ones(capacity, dtype=np.float32)
        self._next = 0
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def add(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        n_steps: np.ndarray | None = None,
    ) -> None:
        """Append a batch of ``n`` transitions (``n`` may exceed the capacity: the last win).

        ``n_steps`` (default 1 each) is how many environment steps each transition spans."""
        obs = np.atleast_2d(obs)
        n = obs.shape[0]
        n_steps = np.ones(n, dtype=np.float32) if n_steps is None else np.asarray(n_steps)
        if n > self.capacity:  # only the newest `capacity` survive a wrap-around
            keep = slice(n - self.capacity, n)
            self._next = (self._next + n - self.capacity) % self.capacity
            obs, next_obs = obs[keep], np.atleast_2d(next_obs)[keep]
            actions, rewards = np.asarray(actions)[keep], np.asarray(rewards)[keep]
            terminated, n_steps = np.asarray(terminated)[keep], n_steps[keep]
            n = self.capacity
        idx = (self._next + np.arange(n)) % self.capacity
        self.obs[idx] = obs
        self.next_obs[idx] = next_obs
        self.actions[idx] = actions
        self.rewards[idx] = rewards
        self.terminated[idx] = terminated
        self.n_steps[idx] = n_steps
        self._next = int((self._next + n) % self.capacity)
        self._size = min(self.capacity, self._size + n)

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """``batch_size`` transitions drawn uniformly with replacement."""
        if self._size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = rng.integers(0, self._size, size=batch_size)
        return Batch(
            obs=self.obs[idx],
            actions=self.actions[idx],
            rewards=self.rewards[idx],
            next_obs=self.next_obs[idx],
            terminated=self.terminated[idx],
            n_steps=self.n_steps[idx],
        )
