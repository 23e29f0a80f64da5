"""Greedy evaluation: an exported model, the controller with the fine approach, bad models."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ivspec.envs.panda.constants import N_ACTIONS, OBS_DIM
from ivspec.errors import ModelError
from ivspec.train.ddqn import QNetwork
from ivspec.train.evaluate import FINE_GOAL, evaluate, evaluate_policy
from ivspec.train.export import export_onnx


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    torch.manual_seed(0)
    return export_onnx(QNetwork(OBS_DIM, N_ACTIONS), tmp_path_factory.mktemp("eval") / "model.onnx")


def test_evaluate_exported_model(model):
    result = evaluate(model, episodes=4, tolerance=0.05, seed=1, max_steps=50)
    again = evaluate(model, episodes=4, tolerance=0.05, seed=1, max_steps=50)
    assert result.episodes == 4 and result.final_distances.shape == (4,)
    assert np.array_equal(result.final_distances, again.final_distances)
    assert (result.steps <= 50).all() and (result.steps >= 1).all()
    assert result.success_rate == result.successes.mean()
    assert (result.final_distances[result.successes] <= 0.05).all()
    assert (result.final_distances[~result.successes] > 0.05).all()
    assert 0 <= result.limit_violations <= result.steps.sum()


def test_greedy_actions_follow_the_model(model, monkeypatch):
    from ivspec.train.evaluate import OnnxPolicy

    policy = OnnxPolicy(model)
    obs = np.random.default_rng(3).random(9, dtype=np.float32)
    torch.manual_seed(0)
    with torch.no_grad():
        expected = int(QNetwork(OBS_DIM, N_ACTIONS)(torch.from_numpy(obs)[None]).argmax())
    assert policy(obs) == expected


def test_controller_with_fine_approach_reaches_a_millimetre():
    from ivspec.envs.panda import DirectionalController

    result = evaluate_policy(
        DirectionalController(), episodes=12, tolerance=0.001, seed=0, fine_approach=True
    )
    assert result.reached_fine > 0.3
    reached = result.final_distances <= 0.02
    assert result.fine_precision >= 0.9
    assert (result.final_distances[reached] <= FINE_GOAL).mean() >= 0.9
    plain = evaluate_policy(DirectionalController(), episodes=12, tolerance=0.001, seed=0)
    assert np.median(plain.final_distances) > np.median(result.final_distances)


def test_bad_models(tmp_path):
    with pytest.raises(ModelError):
        evaluate(tmp_path / "missing.onnx", episodes=1)
    (tmp_path / "junk.onnx").write_bytes(b"not onnx")
    with pytest.raises(ModelError):
        evaluate(tmp_path / "junk.onnx", episodes=1)
    small = torch.nn.Sequential(torch.nn.Linear(9, 4))
    path = export_onnx(small, tmp_path / "small.onnx")
    with pytest.raises(ModelError, match="12"):
        evaluate(path, episodes=1)
