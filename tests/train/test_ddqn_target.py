"""The Double-DQN target: the online network picks the next action, the target net values it."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from ivspec.train.ddqn import double_dqn_targets


def _fixed(values: list[float]) -> nn.Module:
    """A network whose output is ``values`` for every input (zero weights, set bias)."""
    layer = nn.Linear(2, len(values))
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.copy_(torch.tensor(values))
    return layer


def test_online_picks_and_target_values():
    online = _fixed([0.0, 5.0, 1.0])  # argmax: action 1
    target = _fixed([2.0, 3.0, 10.0])  # max over actions would be 10 (plain DQN)
    rewards = torch.tensor([0.5])
    next_obs = torch.zeros(1, 2)
    y = double_dqn_targets(online, target, rewards, next_obs, torch.tensor([0.0]), 0.9)
    assert y.item() == pytest.approx(0.5 + 0.9 * 3.0)
    plain_dqn = 0.5 + 0.9 * 10.0
    assert y.item() != pytest.approx(plain_dqn)


def test_state_dependent_choice():
    # online prefers action 0 when x0 > x1, action 1 otherwise; target values them differently
    online = nn.Linear(2, 2, bias=False)
    target = nn.Linear(2, 2, bias=False)
    with torch.no_grad():
        online.weight.copy_(torch.tensor([[1.0, 0.0], [0.0, 1.0]]))
        target.weight.copy_(torch.tensor([[0.0, 2.0], [3.0, 0.0]]))
    next_obs = torch.tensor([[1.0, 0.5], [0.25, 1.0]])
    y = double_dqn_targets(online, target, torch.zeros(2), next_obs, torch.zeros(2), 1.0)
    # row 0: online picks 0 -> target's value 2*0.5 = 1; row 1: picks 1 -> 3*0.25 = 0.75
    assert y.tolist() == pytest.approx([1.0, 0.75])


def test_termination_does_not_bootstrap_truncation_does():
    online = _fixed([1.0, 0.0])
    target = _fixed([4.0, 7.0])
    rewards = torch.tensor([1.0, -1.0])
    terminated = torch.tensor([1.0, 0.0])  # row 1 is a truncation: terminated == 0
    y = double_dqn_targets(online, target, rewards, torch.zeros(2, 2), terminated, 0.5)
    assert y.tolist() == pytest.approx([1.0, -1.0 + 0.5 * 4.0])
