"""n-step returns: windows stop at episode ends, the bootstrap is discounted by gamma**m."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from ivspec.train.ddqn import double_dqn_targets, polyak_update
from ivspec.train.nstep import NStepWriter
from ivspec.train.replay import ReplayBuffer


def _obs(values):
    return np.array(values, dtype=np.float32)[:, None]


def test_window_stops_at_the_episode_end():
    buffer = ReplayBuffer(100, 1)
    writer = NStepWriter(buffer, 3)
    gamma = 0.5
    # env 0: steps 0, 1, 2 without reward, nothing ends; env 1: terminates (+1) on step 1,
    # then its next episode runs on; obs encodes (env, step) as 10 * env + step.
    rewards = [[0.0, 0.0], [0.0, 1.0], [0.0, 0.0]]
    terminated = [[False, False], [False, True], [False, False]]
    for k in range(3):
        obs = _obs([k, 10 + k])
        real_next = _obs([k + 1, 10 + k + 1 if k != 1 else 99])  # 99: env 1's final obs
        writer.add(
            obs,
            np.array([k, k]),
            np.array(rewards[k]),
            real_next,
            np.array(terminated[k]),
            np.array(terminated[k]),
            gamma,
        )
        assert len(buffer) == (2 if k == 2 else 0)
    assert buffer.obs[:2, 0].tolist() == [0.0, 10.0]
    assert buffer.n_steps[:2].tolist() == [3.0, 2.0]
    assert buffer.next_obs[:2, 0].tolist() == [3.0, 99.0]  # env 1: its own final obs
    assert buffer.terminated[:2].tolist() == [0.0, 1.0]
    assert buffer.rewards[:2].tolist() == [0.0, pytest.approx(gamma * 1.0)]


def test_truncation_inside_the_window_bootstraps():
    buffer = ReplayBuffer(100, 1)
    writer = NStepWriter(buffer, 2)
    writer.add(
        _obs([0]),
        np.array([0]),
        np.array([-1.0]),
        _obs([5]),
        np.array([False]),
        np.array([True]),
        0.9,
    )  # truncated: done but not terminated
    writer.add(
        _obs([7]),
        np.array([1]),
        np.array([1.0]),
        _obs([8]),
        np.array([True]),
        np.array([True]),
        0.9,
    )
    assert buffer.rewards[0] == -1.0 and buffer.n_steps[0] == 1.0
    assert buffer.terminated[0] == 0.0 and buffer.next_obs[0, 0] == 5.0


def test_one_step_writer_matches_plain_transitions():
    buffer = ReplayBuffer(10, 1)
    NStepWriter(buffer, 1).add(
        _obs([1, 2]),
        np.array([3, 4]),
        np.array([0.0, 1.0]),
        _obs([5, 6]),
        np.array([False, True]),
        np.array([False, True]),
        0.9,
    )
    assert buffer.n_steps[:2].tolist() == [1.0, 1.0]
    assert buffer.rewards[:2].tolist() == [0.0, 1.0]


def test_targets_discount_by_gamma_to_the_n():
    net = nn.Linear(1, 2, bias=False)
    with torch.no_grad():
        net.weight[:] = torch.tensor([[1.0], [2.0]])
    next_obs = torch.tensor([[1.0], [1.0]])
    y = double_dqn_targets(
        net, net, torch.zeros(2), next_obs, torch.zeros(2), 0.5, torch.tensor([1.0, 3.0])
    )
    assert y.tolist() == [pytest.approx(1.0), pytest.approx(0.25)]  # 2 * 0.5, 2 * 0.125


def test_polyak_moves_the_target_part_way():
    online, target = nn.Linear(1, 1), nn.Linear(1, 1)
    with torch.no_grad():
        online.weight.fill_(1.0)
        target.weight.fill_(0.0)
    polyak_update(target, online, 0.25)
    assert float(target.weight.detach()) == pytest.approx(0.25)
