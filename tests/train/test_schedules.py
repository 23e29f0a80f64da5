"""Epsilon and the scaling discount factor over training."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.train.ddqn import DDQNConfig, epsilon_at, gamma_at, learning_rate_at
from ivspec.train.panda import TrainConfig


def test_gamma_decreases_linearly_when_on():
    config = DDQNConfig(gamma=0.99, gamma_end=0.9, gamma_schedule=True)
    fractions = np.linspace(0, 1, 11)
    gammas = [gamma_at(config, f) for f in fractions]
    assert gammas[0] == pytest.approx(0.99)
    assert gammas[-1] == pytest.approx(0.9)
    assert gamma_at(config, 0.5) == pytest.approx(0.945)
    assert np.allclose(np.diff(gammas), -0.009)
    assert gamma_at(config, 1.7) == pytest.approx(0.9)  # clamped past the end


def test_gamma_constant_when_off():
    config = DDQNConfig(gamma=0.97, gamma_end=0.5, gamma_schedule=False)
    assert {gamma_at(config, f) for f in (0.0, 0.3, 1.0)} == {0.97}


def test_variants():
    a, b = TrainConfig.for_variant("A").ddqn, TrainConfig.for_variant("b", episodes=7).ddqn
    assert not a.gamma_schedule and not a.mixed_exploration and a.label == "A"
    assert b.gamma_schedule and b.mixed_exploration and b.episodes == 7 and b.label == "B"


def test_epsilon_decays_then_stays():
    config = DDQNConfig(epsilon_start=1.0, epsilon_end=0.1, epsilon_decay=0.5)
    assert epsilon_at(config, 0.0) == pytest.approx(1.0)
    assert epsilon_at(config, 0.25) == pytest.approx(0.55)
    assert epsilon_at(config, 0.5) == pytest.approx(0.1)
    assert epsilon_at(config, 0.9) == pytest.approx(0.1)


def test_validate_names_every_problem():
    from ivspec.errors import IvspecError

    with pytest.raises(IvspecError) as info:
        TrainConfig.for_variant(
            "A", episodes=0, gamma=1.0, controller_share=1.5, step_deg=0.0
        ).validate()
    message = str(info.value)
    assert "episodes" in message and "gamma" in message and "controller_share" in message
    assert "step_deg" in message  # the Panda recipe's problems in the same message
    with pytest.raises(IvspecError):
        TrainConfig.for_variant("C")


def test_learning_rate_falls_over_the_second_half_only_when_asked():
    config = DDQNConfig(learning_rate=1e-3, learning_rate_end=1e-4)
    assert learning_rate_at(config, 0.0) == learning_rate_at(config, 0.5) == 1e-3
    assert learning_rate_at(config, 0.75) == pytest.approx(5.5e-4)
    assert learning_rate_at(config, 1.0) == learning_rate_at(config, 3.0) == pytest.approx(1e-4)
    assert {learning_rate_at(DDQNConfig(), f) for f in (0.0, 0.9, 1.0)} == {1e-3}


def test_the_optimiser_runs_at_the_scheduled_rate(monkeypatch):
    """What Adam is given at each step is the schedule's value, not just the config's."""
    from ivspec.train import ddqn
    from tests.train.fake_env import FakeBatchedReach

    seen = []
    real_step = ddqn.gradient_step

    def recording_step(online, target, optimizer, *args, **kwargs):
        seen.append(optimizer.param_groups[0]["lr"])
        return real_step(online, target, optimizer, *args, **kwargs)

    monkeypatch.setattr(ddqn, "gradient_step", recording_step)
    config = DDQNConfig(
        episodes=16,
        n_envs=4,
        learning_starts=10,
        batch_size=8,
        buffer_size=500,
        log_every=4,
        checkpoint_every=100,
        n_step=1,
        learning_rate=1e-3,
        learning_rate_end=1e-5,
    )
    ddqn.train(config, FakeBatchedReach(4, max_steps=20))
    assert seen[0] == 1e-3 and seen[-1] < 1e-3 and sorted(seen, reverse=True) == seen
