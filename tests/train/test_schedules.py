"""Epsilon and the scaling discount factor over training."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.train.ddqn import TrainConfig, epsilon_at, gamma_at


def test_gamma_decreases_linearly_when_on():
    config = TrainConfig(gamma=0.99, gamma_end=0.9, gamma_schedule=True)
    fractions = np.linspace(0, 1, 11)
    gammas = [gamma_at(config, f) for f in fractions]
    assert gammas[0] == pytest.approx(0.99)
    assert gammas[-1] == pytest.approx(0.9)
    assert gamma_at(config, 0.5) == pytest.approx(0.945)
    assert np.allclose(np.diff(gammas), -0.009)
    assert gamma_at(config, 1.7) == pytest.approx(0.9)  # clamped past the end


def test_gamma_constant_when_off():
    config = TrainConfig(gamma=0.97, gamma_end=0.5, gamma_schedule=False)
    assert {gamma_at(config, f) for f in (0.0, 0.3, 1.0)} == {0.97}


def test_variants():
    a, b = TrainConfig.for_variant("A"), TrainConfig.for_variant("b", episodes=7)
    assert not a.gamma_schedule and not a.mixed_exploration and a.label == "A"
    assert b.gamma_schedule and b.mixed_exploration and b.episodes == 7 and b.label == "B"


def test_epsilon_decays_then_stays():
    config = TrainConfig(epsilon_start=1.0, epsilon_end=0.1, epsilon_decay=0.5)
    assert epsilon_at(config, 0.0) == pytest.approx(1.0)
    assert epsilon_at(config, 0.25) == pytest.approx(0.55)
    assert epsilon_at(config, 0.5) == pytest.approx(0.1)
    assert epsilon_at(config, 0.9) == pytest.approx(0.1)


def test_validate_names_every_problem():
    from ivspec.errors import IvspecError

    with pytest.raises(IvspecError) as info:
        TrainConfig(episodes=0, gamma=1.0, controller_share=1.5).validate()
    message = str(info.value)
    assert "episodes" in message and "gamma" in message and "controller_share" in message
    with pytest.raises(IvspecError):
        TrainConfig.for_variant("C")
