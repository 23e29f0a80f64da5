"""The directional controller and the fine approach."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.envs.panda.controller import (
    DirectionalController,
    directional_action,
    directional_actions,
    directional_actions_numpy,
    fine_approach,
    run_controller_episode,
)
from ivspec.envs.panda.env import PandaReachEnv


def test_kernel_equals_numpy_including_ties():
    rng = np.random.default_rng(0)
    q = rng.uniform(-120, 120, (2000, 7))
    t = rng.uniform(-120, 120, (2000, 7))
    q[:150] = np.round(q[:150])  # whole degrees: the tied errors below are exact
    t[:150] = q[:150]  # all errors zero
    t[50:100, :3] += 5.0  # three-way tie, positive
    t[100:150, 1:4] -= 5.0  # tie, negative
    got = directional_actions(q, t)
    np.testing.assert_array_equal(got, directional_actions_numpy(q, t))
    assert (got[:50] == 0).all() and (got[50:100] == 0).all() and (got[100:150] == 3).all()
    assert directional_actions(q.reshape(2, 1000, 7), t.reshape(2, 1000, 7)).shape == (2, 1000)


def test_turns_the_joint_with_the_largest_error_towards_the_target():
    q = np.zeros(7)
    assert directional_action(q, np.array([1, -2, 0, 0, 3, 0, 0.0])) == 8
    assert directional_action(q, np.array([1, -4, 0, 0, 3, 0, 0.0])) == 3
    # joint 7 is not an active joint: its error is ignored
    assert directional_action(q, np.array([1, 0, 0, 0, 0, 0, 90.0])) == 0


def test_policy_reduces_joint_error_and_reaches_target():
    env = PandaReachEnv(start="zero", tolerance=0.05)
    obs, info = env.reset(seed=2)
    policy = DirectionalController()
    before = np.abs(info["target_q_deg"] - info["q_deg"]).sum()
    obs, _, _, _, info = env.step(policy(obs, info))
    after = np.abs(info["target_q_deg"] - info["q_deg"]).sum()
    assert after == pytest.approx(before - 2.0)
    results = [run_controller_episode(PandaReachEnv(), seed=s) for s in range(30)]
    assert np.mean([r.success for r in results]) >= 0.6
    assert all(r.final_distance <= 0.05 for r in results if r.success)


def test_fine_approach_reaches_a_millimetre():
    env = PandaReachEnv(tolerance=0.001)
    results = [run_controller_episode(env, seed=s, fine=True) for s in range(12)]
    fine = [r for r in results if r.reached_fine]
    assert len(fine) >= 6
    assert sum(r.final_distance <= 0.001 for r in fine) >= len(fine) - 1
    assert all(r.success == (r.final_distance <= 0.001) for r in results)


def test_fine_approach_never_leaves_the_limits():
    env = PandaReachEnv(tolerance=1e-4)
    env.reset(seed=1)
    result = fine_approach(env, goal=1e-4)
    assert result is not None
    assert (np.abs(env.q_deg) <= 120).all()
