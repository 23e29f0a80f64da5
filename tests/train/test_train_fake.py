"""The training loop at a tiny size on a fake batched environment (fast, no Panda needed)."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import onnxruntime as ort
import pytest
import torch

from ivspec.errors import IvspecError
from ivspec.train.ddqn import DDQNConfig, load_checkpoint, train
from ivspec.train.log import FIELDS, read_log
from ivspec.train.panda import TrainConfig
from tests.train.fake_env import FakeBatchedReach

TINY = dict(
    episodes=60,
    n_envs=8,
    batch_size=32,
    buffer_size=5_000,
    learning_starts=200,
    target_update_every=50,
    log_every=20,
    progress_every=10,
    checkpoint_every=40,
    eval_every=20,
)


def _variant(variant: str, **overrides) -> DDQNConfig:
    """The algorithm's part of the Panda recipe, at the tiny size."""
    return TrainConfig.for_variant(variant, **{**TINY, **overrides}).ddqn


def _envs(config: DDQNConfig, tolerance: float = 0.05, eval_tolerance: float = 0.05, **kwargs):
    env = FakeBatchedReach(config.n_envs, seed=config.seed, tolerance=tolerance, **kwargs)
    eval_env = FakeBatchedReach(16, seed=config.seed + 1, tolerance=eval_tolerance, **kwargs)
    return env, eval_env


def test_tiny_run_writes_log_checkpoint_and_model(tmp_path):
    seen = []
    config = _variant("B", seed=4, out_dir=str(tmp_path))
    env, eval_env = _envs(config)
    result = train(config, env, seen.append, eval_env=eval_env)

    assert result.episodes >= 60 and result.gradient_steps > 0
    assert result.env_steps % 8 == 0 and result.env_steps >= 60 * 1
    with (tmp_path / "train_log.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert tuple(rows[0]) == FIELDS
    assert [int(r["episodes"]) for r in rows] == [20, 40, 60]
    assert all(0.0 <= float(r["success_rate"]) <= 1.0 for r in rows)
    assert all(r["greedy_success_rate"] != "" for r in rows)
    assert float(rows[-1]["gamma"]) < float(rows[0]["gamma"]) <= 0.99
    assert read_log(tmp_path / "train_log.csv") == list(result.log)

    episodes = [p.episodes for p in seen]
    assert episodes == sorted(episodes) and episodes[-1] >= 60 and len(episodes) >= 6

    policy, loaded_config, raw = load_checkpoint(result.checkpoint_path)
    assert loaded_config == config and raw["episodes"] == result.episodes
    assert policy.centred and config.centred_inputs  # the recipe centres; the ONNX folds it
    _assert_same_values(result, policy)
    summary = json.loads((tmp_path / "result.json").read_text())
    assert summary["label"] == "B" and summary["episodes"] == result.episodes
    assert json.loads((tmp_path / "config.json").read_text())["mixed_exploration"] is True


def _assert_same_values(result, policy):
    """The reloaded checkpoint's ``policy`` and the exported ONNX compute what training left."""
    x = np.random.default_rng(0).random((11, 9), dtype=np.float32)
    with torch.no_grad():
        expected = result.policy(torch.from_numpy(x)).numpy()
        np.testing.assert_array_equal(policy(torch.from_numpy(x)).numpy(), expected)
    session = ort.InferenceSession(str(result.model_path), providers=["CPUExecutionProvider"])
    np.testing.assert_allclose(session.run(None, {"input": x})[0], expected, rtol=1e-5, atol=1e-5)


def _log_without_time(result):
    return [(r.episodes, r.env_steps, r.success_rate, r.loss, r.mean_length) for r in result.log]


def test_network_sizes_come_from_the_environment(tmp_path):
    """The network's inputs and outputs are the env's spaces', its hidden widths the
    config's; the checkpoint and the ONNX model keep both."""
    config = _variant("A", seed=2, out_dir=str(tmp_path), hidden=(16, 8, 4), eval_every=0)
    result = train(config, FakeBatchedReach(8, seed=2, n_actions=7))
    widths = [m.out_features for m in result.policy.layers if isinstance(m, torch.nn.Linear)]
    assert widths == [16, 8, 4, 7] and result.policy.layers[0].in_features == 9
    policy, loaded, _ = load_checkpoint(result.checkpoint_path)
    assert loaded.hidden == (16, 8, 4)
    _assert_same_values(result, policy)


class _NoLimits(FakeBatchedReach):
    """An environment without the Panda task's ``limit_violation`` info field."""

    def step(self, actions):
        obs, reward, terminated, truncated, info = super().step(actions)
        del info["limit_violation"]
        return obs, reward, terminated, truncated, info


def test_an_environment_without_limit_violations_trains():
    """``limit_violation`` is optional: without it the log counts no violation."""
    config = _variant("A", seed=3, eval_every=0)
    result = train(config, _NoLimits(8, seed=3))
    assert result.episodes >= config.episodes
    assert result.log and all(row.limit_violations == 0 for row in result.log)


def test_same_seed_same_run_other_seed_other_run():
    config = _variant("A", seed=1, eval_every=0)
    first = train(config, FakeBatchedReach(8, seed=1))
    second = train(config, FakeBatchedReach(8, seed=1))
    assert _log_without_time(first) == _log_without_time(second)
    for a, b in zip(first.policy.parameters(), second.policy.parameters(), strict=True):
        assert torch.equal(a, b)
    other = train(_variant("A", seed=2, eval_every=0), FakeBatchedReach(8, seed=2))
    assert _log_without_time(other) != _log_without_time(first)
    assert math.isnan(first.greedy_success_rate)


@pytest.mark.parametrize("variant, calls", [("A", False), ("B", True)])
def test_controller_consulted_only_under_mixed_exploration(variant, calls):
    config = _variant(variant, episodes=20)
    env, eval_env = _envs(config)
    train(config, env, eval_env=eval_env)
    assert (env.controller_calls > 0) is calls


def test_progress_returning_false_stops_and_still_exports(tmp_path):
    config = _variant("A", out_dir=str(tmp_path), episodes=400)
    env, eval_env = _envs(config)
    result = train(config, env, lambda p: p.episodes < 30, eval_env=eval_env)
    assert result.stopped and 30 <= result.episodes < 400
    assert result.model_path.is_file() and result.checkpoint_path.is_file()
    assert json.loads((tmp_path / "result.json").read_text())["stopped"] is True


def test_bad_checkpoint_is_a_user_error(tmp_path):
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(IvspecError, match="cannot read checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")
    with pytest.raises(IvspecError):
        load_checkpoint(tmp_path / "missing.pt")


def test_greedy_measurements_need_an_eval_env():
    config = _variant("A")
    with pytest.raises(IvspecError, match="eval_every needs an eval_env"):
        train(config, FakeBatchedReach(8))


def test_the_greedy_measurement_leaves_training_alone():
    """Another eval env (here: another tolerance) changes only the log's greedy column."""
    config = _variant("B", seed=3)
    plain_env, plain_eval = _envs(config, 0.3, 0.3)
    plain = train(config, plain_env, eval_env=plain_eval)
    wider_env, wider_eval = _envs(config, 0.3, 0.6)
    wider = train(config, wider_env, eval_env=wider_eval)
    assert _log_without_time(plain) == _log_without_time(wider)
    for a, b in zip(plain.policy.parameters(), wider.policy.parameters(), strict=True):
        assert torch.equal(a, b)


def test_the_panda_recipe_measures_at_eval_tolerance():
    """``PandaRecipe.make_eval_env``: ``eval_episodes`` plain environments at
    ``eval_tolerance`` (0: the training tolerance), seeded apart from training's."""
    from ivspec.envs.panda.batched import BatchedPandaReach

    recipe = TrainConfig.for_variant("B", tolerance=0.3, eval_tolerance=0.0, eval_episodes=16).panda
    plain = recipe.make_eval_env(seed=3)
    assert isinstance(plain, BatchedPandaReach)
    assert (plain.n_envs, plain.params.tolerance, plain.seed) == (16, 0.3, 3 + 10_007)
    wider = TrainConfig.for_variant("B", tolerance=0.3, eval_tolerance=0.6).panda
    assert wider.make_eval_env(seed=3).params.tolerance == 0.6
    assert wider.make_env(8, seed=3).env.params.tolerance == 0.3
