"""ReDo: dormant hidden units are found, re-initialised without changing the outputs, and
their optimiser moments cleared; the trainer's switch calls it."""

from __future__ import annotations

import pytest
import torch

from ivspec.train.ddqn import QNetwork, TrainConfig, train
from ivspec.train.redo import dormant_units, recycle_dormant
from tests.train.fake_env import make_fake
from tests.train.test_train_fake import TINY


def _network_with_dead_units(dueling: bool = False) -> QNetwork:
    torch.manual_seed(0)
    net = QNetwork(9, 12, (16, 16), centred=True, dueling=dueling)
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


@pytest.mark.parametrize("dueling", [False, True])
def test_recycling_keeps_the_outputs_and_revives_the_units(dueling):
    net = _network_with_dead_units(dueling)
    states = torch.rand(512, 9)
    optimizer = _trained_optimizer(net, states)
    with torch.no_grad():
        net.layers[4].weight[:, [5, 7]] = 0.5  # a dead unit's outgoing weights are arbitrary
        if dueling:
            net.value.weight[:, [5, 7]] = 0.5
        before = net(states)
    masks = dormant_units(net, states, tau=0.0)
    assert masks[0][3] and masks[1][[5, 7]].all()

    assert recycle_dormant(net, optimizer, states, tau=0.0) == [int(m.sum()) for m in masks]

    with torch.no_grad():
        torch.testing.assert_close(net(states), before)  # outgoing weights zeroed
    assert net.layers[4].weight[:, [5, 7]].abs().sum() == 0
    if dueling:
        assert net.value.weight[:, [5, 7]].abs().sum() == 0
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


def test_the_trainer_recycles_only_when_asked():
    plain = train(TrainConfig.for_variant("B", seed=2, **TINY), make_env=make_fake)
    assert plain.recycled_units == 0
    config = TrainConfig.for_variant("B", seed=2, recycle_tau=1.0, recycle_every=5, **TINY)
    recycled = train(config, make_env=make_fake)
    # tau=1 flags every unit at or under its layer's mean: some, at every check.
    assert recycled.recycled_units >= recycled.gradient_steps // 5


def test_recycle_settings_are_validated():
    from ivspec.errors import IvspecError

    with pytest.raises(IvspecError, match="recycle_tau"):
        TrainConfig(recycle_tau=-0.1).validate()
    with pytest.raises(IvspecError, match="recycle_every"):
        TrainConfig(recycle_every=0).validate()
