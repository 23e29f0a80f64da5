"""What the agent learns from beyond the sparse reward, the wrapper ShapedRewards: the
progress term (the environment's own distance, read back from observations), the reference
term (joint steps towards the nearer posture solution) and the limit penalty; the log keeps
the environment's reward."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")

from ivspec.envs.panda.batched import BatchedPandaReach  # noqa: E402
from ivspec.envs.panda.env import EnvParams  # noqa: E402
from ivspec.envs.panda.ik import posture_configurations  # noqa: E402
from ivspec.envs.panda.kinematics import forward_kinematics  # noqa: E402
from ivspec.errors import IvspecError  # noqa: E402
from ivspec.train.panda import TrainConfig, train_panda  # noqa: E402
from ivspec.train.shaping import (  # noqa: E402
    ProgressReward,
    ReferenceReward,
    ShapedRewards,
    joint_distance,
)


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


def _nearer_posture(targets, q, moved, softness=0.0, miss_penalty=3000.0):
    """The posture solution (B, 7) nearer the arm at both ``q`` and ``moved`` (B, 7), from
    the env's own angles, and where the same one is nearer at both (elsewhere the potential
    switches postures within the step)."""
    q_f, miss_f, q_m, miss_m = posture_configurations(targets)

    def facing_nearer(angles):
        facing = joint_distance(angles[:, :6] - q_f[:, :6], softness) + miss_penalty * miss_f
        mirrored = joint_distance(angles[:, :6] - q_m[:, :6], softness) + miss_penalty * miss_m
        return facing <= mirrored

    before, after = facing_nearer(q), facing_nearer(moved)
    return np.where(before[:, None], q_f, q_m), before == after


def test_reference_term_counts_joint_steps_towards_the_nearer_posture():
    """Against the env's own joint angles and target point: +scale for a step that brings
    the moved joint closer to the nearer posture's solution by a whole step, -scale for
    one that takes it away, 0 for a push against a limit that does not move the joint."""
    env = BatchedPandaReach(48, seed=9)
    obs = env.reset()
    term = ReferenceReward(3.0, EnvParams())
    targets = env.target_position
    for action in (0, 5, 7, 10):
        q, joint = env.q_deg, action // 2
        nxt, *_, info = env.step(np.full(48, action, dtype=np.int64))
        moved = env.q_deg  # ended episodes were reset: use their last observation's angles
        reference, stable = _nearer_posture(targets, q, moved)
        live = ~(info.is_success | (env.episode_steps == 0)) & stable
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
    config = TrainConfig().with_fields(
        episodes=4,
        n_envs=4,
        max_steps=20,
        learning_starts=10,
        batch_size=8,
        buffer_size=200,
        log_every=4,
        checkpoint_every=100,
        progress_reward=10.0,
        n_step=3,
    )
    result = train_panda(config)
    total = result.log[0].mean_return * config.ddqn.log_every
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
        slope = joint_distance(np.array([[x + h]]), s) - joint_distance(np.array([[x - h]]), s)
        np.testing.assert_allclose(slope / (2 * h), np.tanh(x / s), atol=1e-7)
    # summed over joints, like the plain one; huge errors do not overflow
    np.testing.assert_allclose(
        joint_distance(e, s),
        sum(joint_distance(e[:, [j]], s) for j in range(e.shape[1])),
        rtol=1e-12,
    )
    assert np.isfinite(joint_distance(np.array([[1e6]]), 1e-3)).all()


def test_soft_reference_term_fades_near_the_reference_and_cancels_a_step_back():
    env = BatchedPandaReach(1024, seed=9)
    obs = env.reset()
    plain = ReferenceReward(1.0, EnvParams())
    soft = ReferenceReward(1.0, EnvParams(), softness=30.0)
    q = env.q_deg.copy()
    nxt, *_, info = env.step(np.full(1024, 4, dtype=np.int64))  # joint 2 up by one step
    reference, stable = _nearer_posture(env.target_position, q, env.q_deg, softness=30.0)
    _, stable_plain = _nearer_posture(env.target_position, q, env.q_deg)
    live = ~(info.is_success | (env.episode_steps == 0) | info.limit_violation) & stable
    back, *_ = env.step(np.full(1024, 5, dtype=np.int64))
    error = q[:, 2] - reference[:, 2]
    there = soft(obs, nxt)
    # the step's worth is tanh of the error (mid-step) against the plain term's sign
    np.testing.assert_allclose(there[live], np.tanh(-(error[live] + 1.0) / 30.0), atol=1e-3)
    far = live & stable_plain & (np.abs(error) > 120)
    assert far.any()
    np.testing.assert_allclose(there[far], plain(obs, nxt)[far], atol=1e-3)
    near = live & (np.abs(error) < 10)
    assert (np.abs(there[near]) < 0.35).all()
    # a potential: a step and its reverse sum to zero
    undone = live & (env.episode_steps == 2)
    np.testing.assert_allclose((there + soft(nxt, back))[undone], 0.0, atol=1e-5)


@pytest.mark.parametrize(
    "name",
    [
        "progress_reward",
        "reference_reward",
        "reference_softness",
        "reference_miss_penalty",
        "limit_penalty",
    ],
)
def test_negative_or_infinite_weights_are_refused(name):
    for bad in (-1.0, float("inf"), float("nan")):
        with pytest.raises(IvspecError, match=name):
            TrainConfig().with_fields(**{name: bad}).validate()


def test_the_wrapper_changes_the_reward_only():
    """ShapedRewards with the limit penalty alone: the same steps as the plain env, the
    reward ``r - penalty * violation``, the env's own reward in ``info.env_reward``."""
    plain = BatchedPandaReach(8, seed=6, step_deg=6.0)  # big steps: joints hit their limits
    shaped = ShapedRewards(BatchedPandaReach(8, seed=6, step_deg=6.0), limit_penalty=2.0)
    np.testing.assert_array_equal(plain.reset(), shaped.reset())
    actions = np.random.default_rng(0).integers(0, 12, size=(120, 8))
    violations = 0
    for step in actions:
        expected = plain.step(step)
        obs, reward, terminated, truncated, info = shaped.step(step)
        np.testing.assert_array_equal(obs, expected[0])
        np.testing.assert_array_equal(terminated, expected[2])
        np.testing.assert_array_equal(truncated, expected[3])
        np.testing.assert_array_equal(info.env_reward, expected[1])
        np.testing.assert_array_equal(info.final_obs, expected[4].final_obs)
        np.testing.assert_array_equal(reward, expected[1] - 2.0 * expected[4].limit_violation)
        violations += int(info.limit_violation.sum())
    assert violations > 10
    np.testing.assert_array_equal(shaped.controller_actions(), plain.controller_actions())
    assert shaped.single_action_space.n == 12


def test_the_wrapper_adds_the_terms_of_the_step_actually_taken():
    """Where an episode ends, the terms are of the step to its final observation, not to
    the next episode's first."""
    env = ShapedRewards(
        BatchedPandaReach(16, seed=2, max_steps=3), progress=10.0, reference=1.0, softness=30.0
    )
    progress = ProgressReward(10.0, env.env.params)
    reference = ReferenceReward(1.0, env.env.params, 30.0)
    obs = env.reset()
    for _ in range(4):  # past the time limit: every env ends once
        nxt, reward, terminated, truncated, info = env.step(np.zeros(16, dtype=np.int64))
        real = np.where((terminated | truncated)[:, None], info.final_obs, nxt)
        expected = info.env_reward + progress(obs, real) + reference(obs, real)
        np.testing.assert_array_equal(reward, expected)
        obs = nxt
    with pytest.raises(RuntimeError, match="reset"):
        ShapedRewards(BatchedPandaReach(2)).step(np.zeros(2, dtype=np.int64))


def test_the_log_counts_the_environments_reward_the_buffer_the_learned_one(monkeypatch):
    """n_step=1: what reaches the buffer is the reward the env returns, what the log sums is
    ``info["env_reward"]``."""
    from ivspec.train import ddqn
    from ivspec.train.ddqn import DDQNConfig
    from tests.train.fake_env import FakeBatchedReach

    steps, stored = [], []

    class Shaped(FakeBatchedReach):
        def step(self, actions):
            obs, reward, terminated, truncated, info = super().step(actions)
            learned = reward - 2.0 * info["limit_violation"]
            steps.append(learned.copy())
            return obs, learned, terminated, truncated, {**info, "env_reward": reward}

    class RecordingBuffer(ddqn.ReplayBuffer):
        def add(self, obs, actions, rewards, *rest, **kwargs):
            stored.append(np.asarray(rewards, dtype=np.float32).copy())
            super().add(obs, actions, rewards, *rest, **kwargs)

    monkeypatch.setattr(ddqn, "ReplayBuffer", RecordingBuffer)
    config = DDQNConfig(
        episodes=16,
        n_envs=8,
        learning_starts=10_000,
        batch_size=8,
        buffer_size=2_000,
        log_every=8,
        checkpoint_every=100,
        n_step=1,
    )
    result = ddqn.train(config, Shaped(8, step_deg=6.0))
    np.testing.assert_array_equal(np.concatenate(stored), np.concatenate(steps))
    assert (np.concatenate(steps) < -1.5).any()  # the penalty was paid on some steps
    for row in result.log:  # but the log's returns stay sparse sums
        total = row.mean_return * config.log_every
        assert total == pytest.approx(round(total), abs=1e-9)


def test_variants_share_the_recipe_and_overrides_win():
    from ivspec.train.panda import VARIANT_RECIPE

    def value(config, name):
        return getattr(config.ddqn if hasattr(config.ddqn, name) else config.panda, name)

    for variant in "AB":
        config = TrainConfig.for_variant(variant)
        assert {k: value(config, k) for k in VARIANT_RECIPE} == VARIANT_RECIPE
    assert TrainConfig.for_variant("B", limit_penalty=0.0).panda.limit_penalty == 0.0
    assert TrainConfig().panda.progress_reward == 0.0 and TrainConfig().panda.limit_penalty == 0.0
    with pytest.raises(TypeError, match="dueling"):
        TrainConfig.for_variant("A", dueling=True)


def test_nearer_rule_pulls_towards_the_posture_nearer_the_arm():
    """Against posture_configurations and the potential computed by hand; a step and its
    reverse still sum to zero."""
    from ivspec.train.shaping import nearer_posture_distance

    env = BatchedPandaReach(64, seed=11)
    obs = env.reset()
    q = env.q_deg.copy()
    term = ReferenceReward(1.0, EnvParams(), softness=30.0, miss_penalty=3000.0)
    q_f, miss_f, q_m, miss_m = posture_configurations(env.target_position)
    expected = nearer_posture_distance(q[:, :6], q_f[:, :6], q_m[:, :6], miss_f, miss_m, 30.0)
    np.testing.assert_allclose(term.joint_distance(obs), expected, atol=1e-3)
    nxt, *_, info = env.step(np.full(64, 2, dtype=np.int64))
    back, *_ = env.step(np.full(64, 3, dtype=np.int64))
    undone = ~(info.is_success | info.limit_violation) & (env.episode_steps == 2)
    assert undone.any()
    np.testing.assert_allclose((term(obs, nxt) + term(nxt, back))[undone], 0.0, atol=1e-5)
