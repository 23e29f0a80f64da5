"""A training smoke run on the real batched Panda env: trains, logs, exports, is checked."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest

from ivspec.train.panda import TrainConfig, train_panda

REPO = Path(__file__).resolve().parents[2]
SPEC = REPO / "specs" / "panda_workspace.ivs"

TINY = dict(
    episodes=24,
    n_envs=8,
    max_steps=40,
    batch_size=32,
    buffer_size=4_000,
    learning_starts=100,
    target_update_every=20,
    log_every=8,
    checkpoint_every=8,
    eval_every=8,
    eval_episodes=8,
)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("panda_run")
    return train_panda(TrainConfig.for_variant("B", seed=3, out_dir=str(out), **TINY))


def test_smoke_run_trains_logs_and_exports(tiny_run):
    result = tiny_run
    assert result.episodes >= 24 and result.gradient_steps > 0
    assert result.env_steps_per_s > 0
    with result.log_path.open() as handle:
        rows = list(csv.DictReader(handle))
    assert [int(r["episodes"]) for r in rows] == [8, 16, 24]
    assert all(0 <= float(r["mean_length"]) <= 40 for r in rows)
    assert result.checkpoint_path.is_file()
    recipe = json.loads((result.model_path.parent / "panda.json").read_text())
    assert recipe["max_steps"] == 40 and recipe["reference_softness"] == 30.0
    session = ort.InferenceSession(str(result.model_path), providers=["CPUExecutionProvider"])
    x = np.random.default_rng(0).random((4, 9), dtype=np.float32)
    assert session.run(None, {"input": x})[0].shape == (4, 12)


def test_smoke_model_is_checked(tiny_run):
    import ivspec
    from ivspec.engine.result import Verdict

    report = ivspec.check(tiny_run.model_path, SPEC, timeout=0.25)
    assert [r.name for r in report.properties][:2] == ["theta_0L", "theta_1L"]
    assert len(report.properties) == 24
    network = ivspec.load_network(tiny_run.model_path)
    for result in report.properties:
        assert result.time_s > 0
        if result.verdict is Verdict.VIOLATED:
            # Every counterexample replays on the exported file and breaks its property.
            for cex in result.counterexamples:
                case = result.problem.cases[cex.case]
                assert not case.holds(network.run_onnx(cex.input[None]))[0]
        else:
            assert not result.counterexamples
