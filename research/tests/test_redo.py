"""ReDo (research/redo.py): dormant hidden units are found, re-initialised without changing
the outputs, and their optimiser moments cleared."""

from __future__ import annotations

import torch

from ivspec.train.ddqn import QNetwork
from research.redo import dormant_units, recycle_dormant


def _network_with_dead_units() -> QNetwork:
    torch.manual_seed(0)
    net = QNetwork(9, 12, (16, 16), centred=True)
    first, second = net.layers[0], net.layers[2]
    with torch.no_grad():
        first.weight[3] = 0.0
        first.bias[3] = -1.0  # unit 3 of the first layer never fires
        second.weight[[5, 7]] = 0.0
        second.bias[[5, 7]] = -1.0  # units 5 and 7 of the second never fire
    return net


def _trained_optimizer(net: QNetwork, states: torch.Tensor) -> torch.optim.Adam:
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3)
    for _ in range(3):
        optimizer.zero_grad()
        (net(states) - 1.0).square().mean().backward()
        optimizer.step()
    return optimizer


def test_dormant_units_are_the_ones_that_never_fire():
    net = _network_with_dead_units()
    states = torch.rand(512, 9)
    first, second = dormant_units(net, states, tau=0.0)
    assert first.nonzero().flatten().tolist() == [3]
    assert second.nonzero().flatten().tolist() == [5, 7]


def test_recycling_keeps_the_outputs_and_revives_the_units():
    net = _network_with_dead_units()
    states = torch.rand(512, 9)
    optimizer = _trained_optimizer(net, states)
    with torch.no_grad():
        net.layers[4].weight[:, [5, 7]] = 0.5  # a dead unit's outgoing weights are arbitrary
        before = net(states)
    masks = dormant_units(net, states, tau=0.0)
    assert masks[0][3] and masks[1][[5, 7]].all()

    assert recycle_dormant(net, optimizer, states, tau=0.0) == [int(m.sum()) for m in masks]

    with torch.no_grad():
        torch.testing.assert_close(net(states), before)  # outgoing weights zeroed
    assert net.layers[4].weight[:, [5, 7]].abs().sum() == 0
    assert net.layers[2].bias[5] != -1.0 and net.layers[2].weight[5].abs().sum() > 0
    for param, rows in ((net.layers[2].weight, [5, 7]), (net.layers[0].weight, [3])):
        state = optimizer.state[param]
        for moment in ("exp_avg", "exp_avg_sq"):
            assert state[moment][rows].abs().sum() == 0
    outgoing = optimizer.state[net.layers[4].weight]["exp_avg"]
    alive = int((~masks[1]).nonzero()[0])
    assert outgoing[:, [5, 7]].abs().sum() == 0 and outgoing[:, alive].abs().sum() > 0
    # Revived: fewer units of the second layer are silent on these states.
    assert dormant_units(net, states, tau=0.0)[1].sum() < masks[1].sum()
