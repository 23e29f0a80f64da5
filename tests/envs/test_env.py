"""PandaReachEnv: Gymnasium conformance, action semantics, limits, rewards, determinism."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ivspec.envs
from ivspec.envs.panda.constants import (
    ACTION_JOINT,
    ACTION_SIGN,
    WORKSPACE_HIGH,
    WORKSPACE_LOW,
    joint_limits_deg,
)
from ivspec.envs.panda.env import PandaReachEnv
from ivspec.envs.panda.kinematics import forward_kinematics_numpy


def _flange(q_deg: np.ndarray) -> np.ndarray:
    return forward_kinematics_numpy(np.radians(q_deg))[0]


def test_check_env_direct_and_registered():
    check_env(PandaReachEnv(), skip_render_check=True)
    check_env(
        PandaReachEnv(limits="franka", start="zero", terminate_on_limit=True),
        skip_render_check=True,
    )
    env = gym.make(ivspec.envs.PANDA_REACH_ID, tolerance=0.02)
    assert gym.spec(ivspec.envs.PANDA_REACH_ID).max_episode_steps is None
    assert env.unwrapped.params.tolerance == 0.02
    check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.filterwarnings("error::UserWarning")
def test_check_env_with_rendering():
    pytest.importorskip("matplotlib")
    env = gym.make(ivspec.envs.PANDA_REACH_ID, render_mode="rgb_array")
    check_env(env.unwrapped)


def test_spaces():
    env = PandaReachEnv()
    assert env.action_space == gym.spaces.Discrete(12)
    assert env.observation_space.shape == (9,)
    assert env.observation_space.dtype == np.float32
    assert (env.observation_space.low == 0).all() and (env.observation_space.high == 1).all()


def test_action_zero_raises_x0_by_omega_over_240():
    env = PandaReachEnv(start="zero")
    obs, _ = env.reset(seed=3)
    np.testing.assert_array_equal(obs[:6], 0.5)
    new, *_ = env.step(0)
    assert new[0] == pytest.approx(0.5 + 2 / 240, abs=1e-7)
    np.testing.assert_array_equal(new[1:], obs[1:])


@pytest.mark.parametrize("action", range(12))
def test_each_action_turns_its_joint(action):
    env = PandaReachEnv(step_deg=3.0)
    obs, info = env.reset(seed=action)
    q0 = info["q_deg"]
    new, _, _, _, info = env.step(action)
    j, sign = action // 2, 1 if action % 2 == 0 else -1
    assert (ACTION_JOINT[action], ACTION_SIGN[action]) == (j, sign)
    expected = q0.copy()
    expected[j] = np.clip(q0[j] + sign * 3.0, -120, 120)
    np.testing.assert_allclose(info["q_deg"], expected, atol=1e-12)
    np.testing.assert_allclose(new[:6], (expected[:6] + 120) / 240, atol=1e-6)
    assert info["q_deg"][6] == 0.0  # joint 7 is held fixed


def test_observation_maps_target_and_distance_is_flange_to_target():
    env = PandaReachEnv()
    obs, info = env.reset(seed=11)
    target = _flange(info["target_q_deg"])
    np.testing.assert_allclose(env.target_position, target, atol=1e-12)
    low, high = np.array(WORKSPACE_LOW), np.array(WORKSPACE_HIGH)
    np.testing.assert_allclose(obs[6:], (target - low) / (high - low), atol=1e-6)
    assert info["distance"] == pytest.approx(np.linalg.norm(_flange(info["q_deg"]) - target))


def test_limit_leaves_joint_at_limit_and_flags():
    env = PandaReachEnv(start="zero", max_steps=1000, tolerance=1e-6)
    env.reset(seed=0)
    for _ in range(60):  # 60 x 2 deg = exactly the limit: no violation yet
        obs, _, terminated, truncated, info = env.step(0)
        assert not info["limit_violation"]
    assert info["q_deg"][0] == 120.0 and obs[0] == 1.0
    obs, reward, terminated, truncated, info = env.step(0)
    assert info["limit_violation"] and not terminated and reward == 0.0
    assert info["q_deg"][0] == 120.0 and obs[0] == 1.0
    obs, *_, info = env.step(1)  # turning back is fine
    assert not info["limit_violation"] and info["q_deg"][0] == 118.0


def test_terminate_on_limit():
    env = PandaReachEnv(start="zero", terminate_on_limit=True, tolerance=1e-6)
    env.reset(seed=0)
    for _ in range(60):
        _, _, terminated, _, _ = env.step(1)
        assert not terminated
    _, reward, terminated, truncated, info = env.step(1)
    assert terminated and not truncated and reward == -1.0 and info["limit_violation"]
    assert info["q_deg"][0] == -120.0


def test_franka_limits_map_real_ranges():
    env = PandaReachEnv(limits="franka", start="zero")
    obs, info = env.reset(seed=0)
    low, high = joint_limits_deg("franka")
    np.testing.assert_allclose(info["q_deg"][:6], (np.array(low) + np.array(high))[:6] / 2)
    np.testing.assert_allclose(obs[:6], 0.5, atol=1e-7)
    span3 = high[3] - low[3]
    new, *_ = env.step(6)
    assert new[3] == pytest.approx(0.5 + 2 / span3, abs=1e-6)
    for _ in range(200):
        _, _, _, _, info = env.step(7)
    assert info["limit_violation"] and info["q_deg"][3] == pytest.approx(np.degrees(-3.0718))


def test_success_gives_plus_one_and_terminates():
    # tolerance beyond the arm's reach: every target is within it after the first step
    env = PandaReachEnv(tolerance=5.0)
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(0)
    assert (reward, terminated, truncated) == (1.0, True, False)
    assert info["is_success"] and info["distance"] <= 5.0


def test_time_limit_gives_minus_one_on_last_step_only():
    env = PandaReachEnv(max_steps=7, tolerance=1e-6)
    env.reset(seed=5)
    for k in range(1, 8):
        _, reward, terminated, truncated, info = env.step(k % 12)
        assert not terminated and info["steps"] == k and not info["is_success"]
        assert (reward, truncated) == ((-1.0, True) if k == 7 else (0.0, False))


def test_target_is_not_within_tolerance_of_start():
    env = PandaReachEnv(tolerance=0.3)
    for seed in range(40):
        _, info = env.reset(seed=seed)
        assert info["distance"] > 0.3


def test_deterministic_for_a_seed():
    def rollout(seed: int) -> list:
        env = PandaReachEnv(max_steps=30)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        actions = np.random.default_rng(99).integers(0, 12, 100)
        for a in actions:
            obs, reward, terminated, truncated, info = env.step(a)
            out += [obs, reward, info["distance"]]
            if terminated or truncated:
                out.append(env.reset()[0])
        return out

    a, b, c = rollout(7), rollout(7), rollout(8)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], c[0])


def test_step_joint_same_limits_and_time_limit():
    env = PandaReachEnv(start="zero", max_steps=3, tolerance=1e-6)
    env.reset(seed=0)
    _, _, _, _, info = env.step_joint(2, 0.25)
    assert info["q_deg"][2] == 0.25 and not info["limit_violation"]
    _, _, _, _, info = env.step_joint(2, -500.0)
    assert info["q_deg"][2] == -120.0 and info["limit_violation"]
    _, reward, _, truncated, _ = env.step_joint(0, 0.1)
    assert truncated and reward == -1.0
    with pytest.raises(ValueError):
        env.step_joint(6, 1.0)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"tolerance": 0},
        {"step_deg": -1},
        {"start": "home"},
        {"limits": "ur5"},
        {"max_steps": 0},
        {"render_mode": "human"},
    ],
)
def test_rejects_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        PandaReachEnv(**kwargs)


def test_rejects_bad_action():
    env = PandaReachEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(12)


def test_render_rgb_array():
    pytest.importorskip("matplotlib")
    env = PandaReachEnv(render_mode="rgb_array")
    env.reset(seed=0)
    env.step(0)
    image = env.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    assert image.min() < image.max()  # something is drawn
