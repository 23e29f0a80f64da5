"""Recycling dormant units (ReDo: Sokar et al., "The Dormant Neuron Phenomenon in Deep
Reinforcement Learning", ICML 2023), tried on the Panda trainer and not kept.

Over a DQN's training, hidden ReLU units go quiet: their mean activation on the states
it learns from falls to a small share of their layer's, and the network's capacity with
them (the shipped model B had 14 of its second layer's 64 units dormant by this test,
``research/training-log.md``). ReDo gives them back: a unit whose score (its mean
activation over a batch of states, divided by the mean over its layer) is at most ``tau``
gets fresh incoming weights and a zero outgoing weight, so the network's outputs are
unchanged at that moment and the unit can learn again. Adam's moments of the weights
touched are cleared too. In the trainer (``recycle_tau=0.1``) it moved the greedy success
by -0.5 and +0.4 points (``research/training-runs.md``, seventh session), so it was dropped
from ``ivspec.train``; the learnability probe still offers it (``--recycle``).
"""

from __future__ import annotations

import torch
from torch import nn


def hidden_activations(net: nn.Module, states: torch.Tensor) -> list[torch.Tensor]:
    """The output of each hidden ReLU layer of the :class:`~ivspec.train.ddqn.QNetwork`
    ``net`` for observations ``states``."""
    h = 2.0 * states - 1.0 if net.centred else states
    outputs = []
    for layer in net.layers[:-1]:
        h = layer(h)
        if isinstance(layer, nn.ReLU):
            outputs.append(h)
    return outputs


def dormant_units(net: nn.Module, states: torch.Tensor, tau: float) -> list[torch.Tensor]:
    """Boolean masks, one per hidden layer of ``net``, of the units whose score on
    ``states`` is at most ``tau``."""
    with torch.no_grad():
        scores = [h.mean(dim=0) for h in hidden_activations(net, states)]
    return [score <= tau * score.mean() for score in scores]


def recycle_dormant(
    net: nn.Module, optimizer: torch.optim.Optimizer, states: torch.Tensor, tau: float
) -> list[int]:
    """Re-initialise ``net``'s dormant units (:func:`dormant_units`); the number per layer."""
    linears = [m for m in net.layers if isinstance(m, nn.Linear)]
    masks = dormant_units(net, states, tau)
    with torch.no_grad():
        for k, (layer, dormant) in enumerate(zip(linears[:-1], masks, strict=True)):
            if not dormant.any():
                continue
            fresh = nn.Linear(layer.in_features, layer.out_features)
            layer.weight[dormant] = fresh.weight[dormant]
            layer.bias[dormant] = fresh.bias[dormant]
            _clear_moments(optimizer, layer.weight, (dormant,))
            _clear_moments(optimizer, layer.bias, (dormant,))
            reader = linears[k + 1]
            reader.weight[:, dormant] = 0.0
            _clear_moments(optimizer, reader.weight, (slice(None), dormant))
    return [int(m.sum()) for m in masks]


def _clear_moments(optimizer: torch.optim.Optimizer, param: torch.Tensor, index) -> None:
    state = optimizer.state.get(param, {})
    for moment in ("exp_avg", "exp_avg_sq"):
        if moment in state:
            state[moment][index] = 0.0
