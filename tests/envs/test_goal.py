"""The goal-dict view."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from ivspec.envs.panda.env import PandaReachEnv
from ivspec.envs.panda.goal import PandaReachGoalEnv
from ivspec.envs.panda.kinematics import forward_kinematics_numpy


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped")
def test_check_env_and_keys():
    env = PandaReachGoalEnv(tolerance=0.05)
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=4)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    assert obs["observation"].shape == (6,)
    np.testing.assert_allclose(obs["desired_goal"], env.unwrapped.target_position)
    flange = forward_kinematics_numpy(np.radians(info["q_deg"]))[0]
    np.testing.assert_allclose(obs["achieved_goal"], flange, atol=1e-12)
    assert np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]) == pytest.approx(
        info["distance"]
    )


def test_compute_reward_matches_env_success_and_is_vectorised():
    env = PandaReachGoalEnv(tolerance=0.05)
    obs, _ = env.reset(seed=0)
    for a in range(12):
        obs, reward, terminated, _, info = env.step(a)
        goal_reward = env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        assert goal_reward == float(info["is_success"])
    goals = np.zeros((4, 3))
    achieved = np.array([[0, 0, 0], [0.04, 0, 0], [0.06, 0, 0], [0, 0, 1.0]])
    np.testing.assert_array_equal(env.compute_reward(achieved, goals, {}), [1, 1, 0, 0])
    np.testing.assert_array_equal(env.compute_terminated(achieved, goals, {}), [1, 1, 0, 0])
    assert not env.compute_truncated(achieved, goals, {}).any()


def test_wraps_an_existing_env_only():
    base = PandaReachEnv(tolerance=0.1)
    assert PandaReachGoalEnv(base).unwrapped is base
    with pytest.raises(ValueError):
        PandaReachGoalEnv(base, tolerance=0.2)
