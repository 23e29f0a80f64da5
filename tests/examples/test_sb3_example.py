"""The Stable-Baselines3 example (``examples/sb3``) gives what its README says.

The committed actor and critic are checked through the API: every property's verdict is
the one the README's tables show; a VIOLATED property's counterexamples break it when
onnxruntime runs them on the file; a VERIFIED property holds at dense samples of its
region, judged by a predicate written here (not by ivspec's formula code). ``train.py``
runs at a tiny size into a temporary folder.
"""

from __future__ import annotations

import importlib
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ivspec
from ivspec.network import load_network

REPO = Path(__file__).resolve().parents[2]
SB3 = REPO / "examples" / "sb3"
CHECKS = [
    ("ppo_cartpole.onnx", "props.ivs"),
    ("ppo_cartpole_value.onnx", "value.ivs"),
]
MAX_RETURN = 1 / (1 - 0.98)
HOLDS = {
    # argmax != push_left: push_right strictly above (a tie is push_left)
    "falling_right_never_left": lambda y: y[:, 1] > y[:, 0],
    "falling_right_never_left_wide": lambda y: y[:, 1] > y[:, 0],
    "value_upright": lambda y: y[:, 0] >= 46,
    "value_below_max_return": lambda y: y[:, 0] <= MAX_RETURN,
}
"""Each property's postcondition on a batch of outputs, written out independently."""
SAMPLES = 200_000


def _need(module: str):
    """``module``, skipping where it is not installed; under CI (``CI`` set) its absence
    fails instead, since ``make test`` installs every optional test dependency."""
    if os.environ.get("CI"):
        return importlib.import_module(module)
    return pytest.importorskip(module)


def readme_verdicts() -> dict[str, str]:
    """``name -> verdict`` from the result tables of examples/sb3/README.md; a property
    shown twice must show the same verdict."""
    rows = re.findall(
        r"^ {4}(\w+) +(VERIFIED|VIOLATED|UNKNOWN) ", (SB3 / "README.md").read_text(), re.M
    )
    verdicts: dict[str, str] = {}
    for name, verdict in rows:
        assert verdicts.setdefault(name, verdict) == verdict, f"README disagrees on {name}"
    return verdicts


def run_onnx(model: Path, x: np.ndarray) -> np.ndarray:
    import onnxruntime as ort

    session = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
    name = session.get_inputs()[0].name
    return session.run(None, {name: x.astype(np.float32)})[0].astype(np.float64)


def test_the_readme_shows_every_property():
    assert set(readme_verdicts()) == set(HOLDS)


@pytest.mark.parametrize("model,spec", CHECKS)
def test_check_gives_the_readme_verdicts(model, spec):
    model = SB3 / model
    report = ivspec.check(str(model), str(SB3 / spec), timeout=60)
    expected = readme_verdicts()
    assert len(report.properties) == 2
    for result in report.properties:
        assert result.verdict.name == expected[result.name], result.name
        holds = HOLDS[result.name]
        if result.verdict is ivspec.Verdict.VIOLATED:
            assert result.counterexamples
            x = np.stack([c.input for c in result.counterexamples])
            assert np.array_equal(x, x.astype(np.float32))
            y = run_onnx(model, x)
            assert not np.any(holds(y)), result.name
            np.testing.assert_array_equal(y, np.stack([c.output for c in result.counterexamples]))
            for cex in result.counterexamples:
                assert result.problem.cases[cex.case].contains(cex.input[None])[0]
        else:
            assert result.verdict is ivspec.Verdict.VERIFIED
            for case in result.problem.cases:
                x = np.random.default_rng(0).uniform(case.lo[0], case.hi[0], (SAMPLES, 4))
                x = x.astype(np.float32).astype(np.float64)
                x = x[case.contains(x)]
                assert len(x) > SAMPLES // 2
                assert np.all(holds(run_onnx(model, x))), result.name


def test_train_smoke(tmp_path):
    """train.py at a tiny size: trains, exports both heads (each loads, with 4 inputs),
    evaluates, and prints a line per step of the way."""
    for module in ("torch", "stable_baselines3", "gymnasium"):
        _need(module)
    run = subprocess.run(
        [sys.executable, str(SB3 / "train.py"), "--timesteps", "256", "--episodes", "1"]
        + ["--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
    )
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert any(line.startswith("timesteps 256/256") for line in lines)
    assert any(line.startswith("trained 256 timesteps (seed 0)") for line in lines)
    assert lines[-1].startswith("greedy return over 1 episodes (onnxruntime): mean ")
    for name, n_out in [("ppo_cartpole.onnx", 2), ("ppo_cartpole_value.onnx", 1)]:
        net = load_network(tmp_path / name)
        assert (net.n_inputs, net.n_outputs) == (4, n_out)
        assert len(net.layers) == 3
