"""The batched twin equals the Gymnasium env step by step on the same seeds."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils import seeding

from ivspec.envs.panda import kernels
from ivspec.envs.panda.batched import BatchedPandaReach, _pcg64_state
from ivspec.envs.panda.controller import directional_action
from ivspec.envs.panda.env import PandaReachEnv


def test_pcg64_kernel_equals_numpy():
    for seed in (0, 1, 12345, 2**40 + 7):
        rng = np.empty((1, 4), dtype=np.uint64)
        rng[0] = _pcg64_state(seed)
        out = np.empty(3000)
        kernels._draw_doubles(rng, 0, out)
        generator, _ = seeding.np_random(seed)
        np.testing.assert_array_equal(out, generator.random(3000))


CASES = [
    {"max_steps": 40, "tolerance": 0.3, "step_deg": 6.0},
    {
        "max_steps": 25,
        "tolerance": 0.3,
        "start": "zero",
        "terminate_on_limit": True,
        "step_deg": 50.0,
    },
    {"max_steps": 30, "tolerance": 0.2, "limits": "franka", "step_deg": 7.5},
]


@pytest.mark.parametrize(
    ("kwargs", "parallel"),
    [(CASES[0], False), (CASES[1], False), (CASES[2], False), (CASES[0], True)],
)
def test_batched_equals_single_env(kwargs, parallel):
    n, seed = 5, 17
    batch = BatchedPandaReach(n, seed=seed, parallel=parallel, **kwargs)
    envs = [PandaReachEnv(**kwargs) for _ in range(n)]
    obs = batch.reset()
    assert obs.dtype == np.float32 and obs.shape == (n, 9)
    single = np.array([env.reset(seed=seed + i)[0] for i, env in enumerate(envs)])
    np.testing.assert_array_equal(obs, single)
    actions_rng = np.random.default_rng(3)
    counts = {"ends": 0, "success": 0, "violation": 0}
    for t in range(300):
        # mixed exploration: the controller on even steps, random actions on odd ones
        if t % 2 == 0:
            actions = batch.controller_actions()
            expected = [directional_action(e.q_deg, e.target_q_deg) for e in envs]
            np.testing.assert_array_equal(actions, expected)
        else:
            actions = actions_rng.integers(0, 12, n)
        obs, reward, terminated, truncated, info = batch.step(actions)
        assert reward.dtype == np.float32
        for i, env in enumerate(envs):
            o, r, te, tr, inf = env.step(actions[i])
            np.testing.assert_array_equal(info.final_obs[i], o)
            assert (reward[i], terminated[i], truncated[i]) == (r, te, tr)
            assert info.distance[i] == inf["distance"]
            assert info.is_success[i] == inf["is_success"]
            assert info.limit_violation[i] == inf["limit_violation"]
            assert info.episode_steps[i] == inf["steps"]
            counts["success"] += int(inf["is_success"])
            counts["violation"] += int(inf["limit_violation"])
            if te or tr:
                counts["ends"] += 1
                o, _ = env.reset()
            np.testing.assert_array_equal(obs[i], o)
            np.testing.assert_array_equal(batch.q_deg[i], env.q_deg)
            np.testing.assert_array_equal(batch.target_q_deg[i], env.target_q_deg)
    assert counts["ends"] > n and counts["success"] > 0 and counts["violation"] > 0


def test_reset_reseeds_and_default_seed():
    batch = BatchedPandaReach(3, seed=5)
    first = batch.reset()
    batch.step(np.zeros(3, dtype=np.int64))
    np.testing.assert_array_equal(batch.reset(seed=5), first)
    assert not np.array_equal(batch.reset(), first)
    other = BatchedPandaReach(2)
    assert other.seed >= 0 and other.reset().shape == (2, 9)


def test_rejects_bad_input():
    batch = BatchedPandaReach(3, seed=0)
    with pytest.raises(RuntimeError):
        batch.step(np.zeros(3, dtype=np.int64))
    batch.reset()
    with pytest.raises(ValueError):
        batch.step(np.zeros(4, dtype=np.int64))
    with pytest.raises(ValueError):
        batch.step(np.full(3, 12))
    with pytest.raises(ValueError):
        batch.step(np.zeros(3))
    with pytest.raises(ValueError):
        BatchedPandaReach(0)
    with pytest.raises(ValueError):
        BatchedPandaReach(2, seed=-1)
