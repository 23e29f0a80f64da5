"""The training loop at a tiny size on a fake batched environment (fast, no Panda needed)."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import onnxruntime as ort
import pytest
import torch

from ivspec.train.ddqn import TrainConfig, load_checkpoint, train
from ivspec.train.log import FIELDS, read_log
from tests.train.fake_env import FakeBatchedReach, make_fake

TINY = dict(
    episodes=60, n_envs=8, max_steps=30, batch_size=32, buffer_size=5_000, learning_starts=200,
    target_update_every=50, log_every=20, progress_every=10, checkpoint_every=40,
    eval_every=20, eval_episodes=16,
    progress_reward=0.0,  # the fake env has no Panda kinematics to measure progress with
)


def test_tiny_run_writes_log_checkpoint_and_model(tmp_path):
    seen = []
    config = TrainConfig.for_variant("B", seed=4, out_dir=str(tmp_path), **TINY)
    result = train(config, seen.append, make_env=make_fake)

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


def test_dueling_run_round_trips_through_checkpoint_and_onnx(tmp_path):
    config = TrainConfig.for_variant("A", seed=2, out_dir=str(tmp_path), dueling=True, **TINY)
    result = train(config, make_env=make_fake)
    policy, loaded_config, _ = load_checkpoint(result.checkpoint_path)
    assert loaded_config.dueling and policy.value is not None
    _assert_same_values(result, policy)


def test_same_seed_same_run_other_seed_other_run():
    config = TrainConfig.for_variant("A", seed=1, **{**TINY, "eval_every": 0})
    first, second = train(config, make_env=make_fake), train(config, make_env=make_fake)
    assert _log_without_time(first) == _log_without_time(second)
    for a, b in zip(first.policy.parameters(), second.policy.parameters(), strict=True):
        assert torch.equal(a, b)
    other = train(TrainConfig.for_variant("A", seed=2, **TINY), make_env=make_fake)
    assert _log_without_time(other) != _log_without_time(first)
    assert math.isnan(first.greedy_success_rate)


@pytest.mark.parametrize("variant, calls", [("A", False), ("B", True)])
def test_controller_consulted_only_under_mixed_exploration(variant, calls):
    envs = []

    def make_env(n, seed=0, **kwargs):
        envs.append(FakeBatchedReach(n, seed=seed, **kwargs))
        return envs[-1]

    train(TrainConfig.for_variant(variant, **{**TINY, "episodes": 20}), make_env=make_env)
    assert (envs[0].controller_calls > 0) is calls


def test_progress_returning_false_stops_and_still_exports(tmp_path):
    config = TrainConfig.for_variant("A", out_dir=str(tmp_path), **{**TINY, "episodes": 400})
    result = train(config, lambda p: p.episodes < 30, make_env=make_fake)
    assert result.stopped and 30 <= result.episodes < 400
    assert result.model_path.is_file() and result.checkpoint_path.is_file()
    assert json.loads((tmp_path / "result.json").read_text())["stopped"] is True


def test_bad_checkpoint_is_a_user_error(tmp_path):
    from ivspec.errors import IvspecError

    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(IvspecError, match="cannot read checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")
    with pytest.raises(IvspecError):
        load_checkpoint(tmp_path / "missing.pt")


def test_greedy_measurement_uses_eval_tolerance_and_leaves_training_alone():
    made = []

    def recording(n_envs, seed=0, **kwargs):
        made.append((n_envs, kwargs["tolerance"]))
        return make_fake(n_envs, seed=seed, **kwargs)

    base = TrainConfig.for_variant("B", seed=3, **{**TINY, "tolerance": 0.3, "eval_tolerance": 0})
    plain = train(base, make_env=recording)
    assert made == [(8, 0.3), (16, 0.3)]
    made.clear()
    wider = train(TrainConfig.for_variant("B", seed=3, **{**TINY, "tolerance": 0.3,
                                                          "eval_tolerance": 0.6}),
                  make_env=recording)
    assert made == [(8, 0.3), (16, 0.6)]
    # the same training: only the greedy column of the log may differ
    assert _log_without_time(plain) == _log_without_time(wider)
    for a, b in zip(plain.policy.parameters(), wider.policy.parameters(), strict=True):
        assert torch.equal(a, b)
