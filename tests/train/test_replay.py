"""The replay ring buffer and how a batched step is stored (truncation vs termination)."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.train.ddqn import store_step
from ivspec.train.replay import ReplayBuffer


def _step(start: int, n: int):
    obs = np.arange(start, start + n, dtype=np.float32)[:, None].repeat(2, axis=1)
    return obs, np.arange(start, start + n), obs[:, 0] * 10, obs + 0.5, np.zeros(n)


def test_ring_overwrites_oldest_first():
    buffer = ReplayBuffer(5, 2)
    buffer.add(*_step(0, 3))
    assert len(buffer) == 3
    buffer.add(*_step(3, 4))  # 0..6 written, capacity 5: 2..6 survive
    assert len(buffer) == 5
    assert sorted(buffer.actions.tolist()) == [2, 3, 4, 5, 6]
    i = int(np.flatnonzero(buffer.actions == 4)[0])
    assert buffer.obs[i].tolist() == [4.0, 4.0]
    assert buffer.next_obs[i].tolist() == [4.5, 4.5]
    assert buffer.rewards[i] == 40.0


def test_batch_larger_than_capacity_keeps_newest():
    buffer = ReplayBuffer(4, 2)
    buffer.add(*_step(0, 10))
    assert len(buffer) == 4
    assert sorted(buffer.actions.tolist()) == [6, 7, 8, 9]
    buffer.add(*_step(10, 1))
    assert sorted(buffer.actions.tolist()) == [7, 8, 9, 10]


def test_sample_is_seeded_and_consistent():
    buffer = ReplayBuffer(100, 2)
    buffer.add(*_step(0, 50))
    a = buffer.sample(32, np.random.default_rng(3))
    b = buffer.sample(32, np.random.default_rng(3))
    assert (a.actions == b.actions).all()
    assert a.obs.shape == (32, 2) and a.obs.dtype == np.float32
    assert (a.obs[:, 0] == a.actions).all()  # rows stay together
    assert a.actions.max() < 50
    with pytest.raises(ValueError):
        ReplayBuffer(3, 2).sample(1, np.random.default_rng(0))


def test_store_step_truncation_bootstraps_from_final_obs():
    buffer = ReplayBuffer(10, 2)
    obs = np.zeros((3, 2), dtype=np.float32)
    next_obs = np.array([[1, 1], [2, 2], [3, 3]], dtype=np.float32)  # after auto-reset
    final = np.array([[7, 7], [8, 8], [9, 9]], dtype=np.float32)
    terminated = np.array([False, True, False])
    truncated = np.array([False, False, True])
    store_step(
        buffer,
        obs,
        np.array([0, 1, 2]),
        np.array([0.0, 1.0, -1.0]),
        next_obs,
        terminated,
        truncated,
        {"final_obs": final},
    )
    assert buffer.next_obs[:3].tolist() == [[1, 1], [8, 8], [9, 9]]
    assert buffer.terminated[:3].tolist() == [0.0, 1.0, 0.0]  # truncation bootstraps
    assert buffer.rewards[:3].tolist() == [0.0, 1.0, -1.0]
