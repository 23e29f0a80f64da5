"""What the agent learns from beyond the sparse reward: the progress term (the
environment's own distance, read back from observations) and the limit penalty; the log
keeps the environment's reward."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")

from ivspec.envs.panda.batched import BatchedPandaReach  # noqa: E402
from ivspec.envs.panda.env import EnvParams  # noqa: E402
from ivspec.envs.panda.ik import reference_configuration  # noqa: E402
from ivspec.envs.panda.kinematics import forward_kinematics  # noqa: E402
from ivspec.errors import IvspecError  # noqa: E402
from ivspec.train.ddqn import TrainConfig, train  # noqa: E402
from ivspec.train.shaping import ProgressReward, ReferenceReward, joint_distance  # noqa: E402


def test_distance_from_the_observation_is_the_environments():
    env = BatchedPandaReach(64, seed=3)
    env.reset()
    progress = ProgressReward(2.0, EnvParams())
    for action in range(12):
        nxt, _, _, _, info = env.step(np.full(64, action, dtype=np.int64))
        final = np.where(info.is_success[:, None], info.final_obs, nxt)
        # float32 observations: the angles are known to ~1e-7 of their range
        np.testing.assert_allclose(progress.distance(final), info.distance, atol=1e-6)


def test_moving_closer_is_rewarded_by_the_metres_gained():
    """Against the env's own state (joint angles, target point), not the observation."""
    progress = ProgressReward(10.0, EnvParams())
    env = BatchedPandaReach(32, seed=5)
    obs = env.reset()
    flange, _ = forward_kinematics(np.radians(env.q_deg))
    before = np.linalg.norm(flange - env.target_position, axis=1)
    nxt, *_, info = env.step(np.zeros(32, dtype=np.int64))
    live = ~info.is_success
    term = progress(obs, nxt)
    np.testing.assert_allclose(term[live], 10.0 * (before - info.distance)[live], atol=1e-5)
    assert term.dtype == np.float32 and (term[live] != 0).all()


def test_reference_term_counts_joint_steps_towards_the_targets_reference():
    """Against the env's own joint angles and target point: +scale for a step that brings
    the moved joint closer to the reference configuration by a whole step, -scale for
    one that takes it away, 0 for a push against a limit that does not move the joint."""
    env = BatchedPandaReach(48, seed=9)
    obs = env.reset()
    term = ReferenceReward(3.0, EnvParams())
    reference, _ = reference_configuration(env.target_position)
    for action in (0, 5, 7, 10):
        q, joint = env.q_deg, action // 2
        nxt, *_, info = env.step(np.full(48, action, dtype=np.int64))
        moved = env.q_deg  # ended episodes were reset: use their last observation's angles
        live = ~(info.is_success | (env.episode_steps == 0))
        before = np.abs(q[:, joint] - reference[:, joint])
        after = np.abs(moved[:, joint] - reference[:, joint])
        expected = 3.0 * (before - after) / 2.0
        got = term(obs, nxt)
        np.testing.assert_allclose(got[live], expected[live], atol=1e-3)
        whole = live & (np.abs(before - after) > 1.999)
        assert set(np.round(got[whole]).tolist()) <= {3.0, -3.0} and whole.sum() > 10
        obs = nxt
    for _ in range(125):  # joint 1 up, past its whole range: the last steps push at the limit
        q = env.q_deg
        nxt, *_, info = env.step(np.zeros(48, dtype=np.int64))
        blocked = info.limit_violation & (env.q_deg[:, 0] == q[:, 0]) & (env.episode_steps > 0)
        np.testing.assert_allclose(term(obs, nxt)[blocked], 0.0, atol=1e-3)
        obs = nxt
    assert blocked.sum() > 10


def test_reference_term_is_cached_per_target():
    env = BatchedPandaReach(4, seed=1)
    obs = env.reset()
    term = ReferenceReward(1.0, EnvParams())
    first = term.reference(obs)
    nxt, *_ = env.step(np.zeros(4, dtype=np.int64))
    np.testing.assert_array_equal(term.reference(nxt), first)  # same targets, same solution
    assert len(term._references) == 4


def test_reference_cache_overflow_keeps_every_answer(monkeypatch):
    """When the cache fills up it starts again, and still answers for every row asked."""
    monkeypatch.setattr(ReferenceReward, "_CACHE_SIZE", 6)
    env = BatchedPandaReach(4, seed=1)
    obs = env.reset()
    term = ReferenceReward(1.0, EnvParams())
    expected = term.reference(obs)
    other = BatchedPandaReach(3, seed=50).reset()
    # two cached rows and three new ones: 4 + 3 > 6, so the cache starts again mid-call
    mixed = term.reference(np.concatenate([obs[:2], other]))
    np.testing.assert_array_equal(mixed[:2], expected[:2])
    assert len(term._references) == 5


def test_training_logs_the_environments_returns_not_the_progress_term():
    """Returns in the log stay sparse (+1 / -1 / 0 sums) whatever progress_reward is."""
    config = TrainConfig(
        episodes=4, n_envs=4, max_steps=20, learning_starts=10, batch_size=8,
        buffer_size=200, log_every=4, checkpoint_every=100, progress_reward=10.0, n_step=3,
    )
    result = train(config)
    total = result.log[0].mean_return * config.log_every
    assert total == pytest.approx(round(total), abs=1e-9)


def test_soft_joint_distance_is_the_plain_one_far_away_and_smooth_near_zero():
    e = np.array([[-150.0, -40.0, -1.0, 0.0, 2.0, 90.0]])
    np.testing.assert_array_equal(joint_distance(e), [np.abs(e).sum()])
    s = 10.0
    single = [joint_distance(np.array([[x]]), s)[0] for x in (-150.0, 0.0, 0.5, 90.0)]
    assert single[1] == 0.0
    np.testing.assert_allclose(single[0], 150.0 - s * np.log(2.0), rtol=1e-12)
    np.testing.assert_allclose(single[3], 90.0 - s * np.log(2.0), atol=1e-6)
    np.testing.assert_allclose(single[2], 0.5**2 / (2 * s), rtol=1e-3)  # quadratic near 0
    # its slope is tanh(e / s): the worth of a small step, per degree
    for x in (-25.0, -3.0, 4.0, 60.0):
        h = 1e-4
        slope = (joint_distance(np.array([[x + h]]), s) - joint_distance(np.array([[x - h]]), s))
        np.testing.assert_allclose(slope / (2 * h), np.tanh(x / s), atol=1e-7)
    # summed over joints, like the plain one; huge errors do not overflow
    np.testing.assert_allclose(joint_distance(e, s), sum(
        joint_distance(e[:, [j]], s) for j in range(e.shape[1])), rtol=1e-12)
    assert np.isfinite(joint_distance(np.array([[1e6]]), 1e-3)).all()


def test_soft_reference_term_fades_near_the_reference_and_cancels_a_step_back():
    env = BatchedPandaReach(48, seed=9)
    obs = env.reset()
    plain = ReferenceReward(1.0, EnvParams())
    soft = ReferenceReward(1.0, EnvParams(), softness=30.0)
    reference, _ = reference_configuration(env.target_position)
    q = env.q_deg.copy()
    nxt, *_, info = env.step(np.full(48, 4, dtype=np.int64))  # joint 2 up by one step
    live = ~(info.is_success | (env.episode_steps == 0) | info.limit_violation)
    back, *_ = env.step(np.full(48, 5, dtype=np.int64))
    error = q[:, 2] - reference[:, 2]
    there = soft(obs, nxt)
    # the step's worth is tanh of the error (mid-step) against the plain term's sign
    np.testing.assert_allclose(there[live], np.tanh(-(error[live] + 1.0) / 30.0), atol=1e-3)
    far = live & (np.abs(error) > 120)
    assert far.any()
    np.testing.assert_allclose(there[far], plain(obs, nxt)[far], atol=1e-3)
    near = live & (np.abs(error) < 10)
    assert (np.abs(there[near]) < 0.35).all()
    # a potential: a step and its reverse sum to zero
    undone = live & (env.episode_steps == 2)
    np.testing.assert_allclose((there + soft(nxt, back))[undone], 0.0, atol=1e-5)


@pytest.mark.parametrize("name", ["progress_reward", "reference_reward", "reference_softness",
                                  "reference_miss_penalty", "limit_penalty"])
def test_negative_or_infinite_weights_are_refused(name):
    for bad in (-1.0, float("inf"), float("nan")):
        with pytest.raises(IvspecError, match=name):
            TrainConfig(**{name: bad}).validate()


def test_limit_penalty_is_taken_off_the_learned_reward_of_violating_steps(monkeypatch):
    """n_step=1, no progress term: what reaches the buffer is r - penalty * violation."""
    from ivspec.train import ddqn
    from tests.train.fake_env import FakeBatchedReach

    steps, stored = [], []

    class RecordingEnv(FakeBatchedReach):
        def step(self, actions):
            out = super().step(actions)
            steps.append((out[1].copy(), out[4]["limit_violation"].copy()))
            return out

    class RecordingBuffer(ddqn.ReplayBuffer):
        def add(self, obs, actions, rewards, *rest, **kwargs):
            stored.append(np.asarray(rewards, dtype=np.float32).copy())
            super().add(obs, actions, rewards, *rest, **kwargs)

    monkeypatch.setattr(ddqn, "ReplayBuffer", RecordingBuffer)
    config = TrainConfig(
        episodes=16, n_envs=8, max_steps=30, learning_starts=10_000, batch_size=8,
        buffer_size=2_000, log_every=8, checkpoint_every=100, n_step=1, limit_penalty=2.0,
        step_deg=6.0,  # big steps: the fake's joints hit their limits often
    )
    train(config, make_env=lambda n, seed=0, **kw: RecordingEnv(n, seed=seed, **kw))
    rewards = np.concatenate([r for r, _ in steps])
    violations = np.concatenate([v for _, v in steps])
    assert violations.sum() > 10
    np.testing.assert_array_equal(np.concatenate(stored), rewards - 2.0 * violations)


def test_variants_share_the_recipe_and_overrides_win():
    from ivspec.train.ddqn import VARIANT_RECIPE

    for variant in "AB":
        config = TrainConfig.for_variant(variant)
        assert {k: getattr(config, k) for k in VARIANT_RECIPE} == VARIANT_RECIPE
    assert TrainConfig.for_variant("B", limit_penalty=0.0).limit_penalty == 0.0
    assert TrainConfig().progress_reward == 0.0 and TrainConfig().limit_penalty == 0.0


def test_nearer_rule_pulls_towards_the_posture_nearer_the_arm():
    """Against posture_configurations and the potential computed by hand; a step and its
    reverse still sum to zero; the target rule is unchanged by the option."""
    from ivspec.envs.panda.ik import posture_configurations
    from ivspec.train.shaping import nearer_posture_distance

    env = BatchedPandaReach(64, seed=11)
    obs = env.reset()
    q = env.q_deg.copy()
    term = ReferenceReward(1.0, EnvParams(), softness=30.0, rule="nearer", miss_penalty=3000.0)
    q_f, miss_f, q_m, miss_m = posture_configurations(env.target_position)
    expected = nearer_posture_distance(q[:, :6], q_f[:, :6], q_m[:, :6], miss_f, miss_m, 30.0)
    np.testing.assert_allclose(term.joint_distance(obs), expected, atol=1e-3)
    nxt, *_, info = env.step(np.full(64, 2, dtype=np.int64))
    back, *_ = env.step(np.full(64, 3, dtype=np.int64))
    undone = ~(info.is_success | info.limit_violation) & (env.episode_steps == 2)
    assert undone.any()
    np.testing.assert_allclose((term(obs, nxt) + term(nxt, back))[undone], 0.0, atol=1e-5)
    # the nearer rule sometimes pulls where the target's rule does not
    target_rule = ReferenceReward(1.0, EnvParams(), softness=30.0)
    assert not np.allclose(term(obs, nxt), target_rule(obs, nxt), atol=1e-3)
    with pytest.raises(ValueError, match="rule"):
        ReferenceReward(1.0, EnvParams(), rule="closest")
    with pytest.raises(IvspecError, match="reference_rule"):
        TrainConfig(reference_rule="closest").validate()
