"""Regenerate model.onnx: a tiny 2-16-16-3 ReLU policy for a cart on a rail.

The cart at position ``pos`` (metres, [-2, 2]) with velocity ``vel`` (m/s, [-1, 1])
chooses an action among ``left``, ``stay`` and ``right`` to reach the target at 0. The
network is trained here, with numpy only, to imitate the rule

    s = pos / 2 + vel / 2;   right if s < -0.3,  left if s > 0.3,  else stay

on inputs scaled to [-1, 1] (the spec's ``pos in [-2, 2] -> [-1, 1]``). Seeded: the same
numpy gives the same file. Run from the repository root:

    .venv/bin/python examples/quickstart/make_model.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ivspec.network.mlp import mlp_onnx_bytes

SIZES = (2, 16, 16, 3)
SEED = 7
STEPS = 2000
LEARNING_RATE = 1.0


def expert(x: np.ndarray) -> np.ndarray:
    """The rule to imitate, on network-unit inputs (pos/2, vel): 0 left, 1 stay, 2 right."""
    s = x[:, 0] + x[:, 1] / 2
    return np.where(s > 0.3, 0, np.where(s < -0.3, 2, 1))


def train() -> tuple[list[np.ndarray], list[np.ndarray]]:
    rng = np.random.default_rng(SEED)
    pairs = zip(SIZES[:-1], SIZES[1:], strict=True)
    weights = [rng.normal(0, np.sqrt(2 / a), size=(b, a)) for a, b in pairs]
    biases = [np.zeros(b) for b in SIZES[1:]]
    x = rng.uniform(-1, 1, size=(1024, 2))
    target = np.eye(3)[expert(x)]
    for _ in range(STEPS):
        acts = [x]
        for k, (w, b) in enumerate(zip(weights, biases, strict=True)):
            z = acts[-1] @ w.T + b
            acts.append(np.maximum(z, 0) if k < len(weights) - 1 else z)
        logits = acts[-1] - acts[-1].max(axis=1, keepdims=True)
        prob = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
        grad = (prob - target) / len(x)  # cross-entropy through softmax
        for k in reversed(range(len(weights))):
            gw, gb = grad.T @ acts[k], grad.sum(axis=0)
            if k:
                grad = (grad @ weights[k]) * (acts[k] > 0)
            weights[k] -= LEARNING_RATE * gw
            biases[k] -= LEARNING_RATE * gb
    return weights, biases


def main() -> None:
    weights, biases = train()
    out = Path(__file__).with_name("model.onnx")
    out.write_bytes(mlp_onnx_bytes(weights, biases))
    x = np.random.default_rng(1).uniform(-1, 1, size=(2000, 2))
    h = x
    for k, (w, b) in enumerate(zip(weights, biases, strict=True)):
        h = h @ w.T + b
        h = np.maximum(h, 0) if k < len(weights) - 1 else h
    agree = float(np.mean(h.argmax(axis=1) == expert(x)))
    print(f"wrote {out} ({out.stat().st_size} bytes); agrees with the rule on {agree:.1%}")


if __name__ == "__main__":
    main()
