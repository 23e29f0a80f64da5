"""Epsilon-greedy actions and mixed exploration's controller share."""

from __future__ import annotations

import numpy as np

from ivspec.train.ddqn import CONTROLLER, GREEDY, RANDOM, select_actions


def _q(n: int, rng: np.random.Generator) -> np.ndarray:
    return rng.normal(size=(n, 12))


def test_controller_share_of_random_actions():
    rng = np.random.default_rng(123)
    n = 200_000
    q = _q(n, rng)
    controller = np.full(n, 7)
    actions, source = select_actions(q, 0.4, rng, controller, 0.25)
    explored = source != GREEDY
    assert abs(explored.mean() - 0.4) < 0.005
    share = (source[explored] == CONTROLLER).mean()
    # binomial sd for ~80k trials is 0.0015: 0.006 is 4 sd
    assert abs(share - 0.25) < 0.006
    assert (actions[source == CONTROLLER] == 7).all()
    assert (actions[source == GREEDY] == q[source == GREEDY].argmax(axis=1)).all()
    uniform = actions[source == RANDOM]
    counts = np.bincount(uniform, minlength=12) / len(uniform)
    assert np.abs(counts - 1 / 12).max() < 0.01


def test_no_controller_without_mixed_exploration():
    rng = np.random.default_rng(5)
    q = _q(10_000, rng)
    _, source = select_actions(q, 0.5, rng, None, 0.25)
    assert not (source == CONTROLLER).any()
    assert (source == RANDOM).any()


def test_greedy_when_epsilon_zero():
    rng = np.random.default_rng(0)
    q = _q(1000, rng)
    actions, source = select_actions(q, 0.0, rng, np.zeros(1000, dtype=int), 1.0)
    assert (source == GREEDY).all()
    assert (actions == q.argmax(axis=1)).all()


def test_seeded_selection_is_reproducible():
    q = _q(500, np.random.default_rng(1))
    first = select_actions(q, 0.3, np.random.default_rng(9), np.ones(500, dtype=int), 0.25)
    second = select_actions(q, 0.3, np.random.default_rng(9), np.ones(500, dtype=int), 0.25)
    assert all((x == y).all() for x, y in zip(first, second, strict=True))
