"""ShieldedPolicy and the Gymnasium wrapper: corrected actions and intervention counts."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from ivspec import shield as shield_module
from ivspec.shield import Kind, Shield, ShieldedPolicy
from tests.shield.helpers import N_IN, N_OUT, never_chosen, pinned_region, report, result


@pytest.fixture(scope="module")
def shield() -> Shield:
    """Action 0 forbidden on all of x0 == 1 (nothing proven safe), action 1 on all of x0 == 0."""
    props = []
    for action, value in ((0, 1.0), (1, 0.0)):
        lo, hi = pinned_region(0, value)
        props.append(result(never_chosen(f"p{action}", lo, hi, action), lo, hi, 1.0))
    return Shield.from_report(report(*props))


def q_prefers_0(x: np.ndarray) -> np.ndarray:
    q = np.zeros(N_OUT, dtype=np.float32)
    q[0], q[5] = 2.0, 1.0
    return q


def test_shielded_policy_counts_interventions(shield: Shield) -> None:
    policy = ShieldedPolicy(q_prefers_0, shield)
    free = np.full(N_IN, 0.5)
    limit = free.copy()
    limit[0] = 1.0
    actions = [policy(x) for x in (free, limit, free, limit, limit)]
    assert actions == [0, 5, 0, 5, 5]
    assert (policy.steps, policy.interventions, policy.breaches) == (5, 3, 0)
    assert policy.last is not None and policy.last.kind is Kind.SUBSTITUTED
    policy.reset_counts()
    assert (policy.steps, policy.interventions) == (0, 0)


def test_policy_rounds_the_observation_to_the_network_precision(shield: Shield) -> None:
    near = np.full(N_IN, 0.5)
    near[0] = 1.0 - 1e-12  # float32 rounds it onto the limit x0 == 1
    assert ShieldedPolicy(q_prefers_0, shield)(near) == 5
    assert ShieldedPolicy(q_prefers_0, shield, dtype=np.float64)(near) == 0


class Slider(gym.Env):
    """x0 moves up by 0.25 on action 0 and down on action 1, clipped to [0, 1]."""

    observation_space = gym.spaces.Box(0.0, 1.0, (N_IN,), dtype=np.float32)
    action_space = gym.spaces.Discrete(N_OUT)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = np.full(N_IN, 0.5, dtype=np.float32)
        self.taken: list[int] = []
        return self.x.copy(), {}

    def step(self, action):
        self.taken.append(int(action))
        over = (action == 0 and self.x[0] == 1.0) or (action == 1 and self.x[0] == 0.0)
        delta = {0: 0.25, 1: -0.25}.get(int(action), 0.0)
        self.x[0] = np.clip(self.x[0] + delta, 0.0, 1.0)
        return self.x.copy(), 0.0, False, False, {"limit_violation": bool(over)}


def test_wrapper_corrects_actions_and_counts(shield: Shield) -> None:
    env = shield_module.ShieldWrapper(Slider(), shield, q_prefers_0)
    assert isinstance(env, gym.Wrapper)
    env.reset(seed=0)
    violations, kinds = 0, []
    for _ in range(6):
        _, _, _, _, info = env.step(0)  # the raw policy always pushes x0 up
        violations += info["limit_violation"]
        kinds.append(info["shield"]["kind"])
    assert violations == 0
    assert env.unwrapped.taken == [0, 0, 5, 5, 5, 5]
    assert kinds == ["kept", "kept", "substituted", "substituted", "substituted", "substituted"]
    assert (env.steps, env.interventions, env.breaches) == (6, 4, 0)

    raw = Slider()
    raw.reset(seed=0)
    assert sum(raw.step(0)[4]["limit_violation"] for _ in range(6)) == 4


def test_wrapper_without_q_function_picks_the_lowest_index_candidate(shield: Shield) -> None:
    env = shield_module.ShieldWrapper(Slider(), shield)
    env.reset()
    for _ in range(3):
        env.step(0)
    # at x0 == 1 action 0 is forbidden; 1 (turn back) is the lowest index outside every
    # region holding the observation (1's region is x0 == 0)
    assert env.unwrapped.taken == [0, 0, 1]
    with pytest.raises(RuntimeError, match="reset"):
        shield_module.ShieldWrapper(Slider(), shield).step(0)
