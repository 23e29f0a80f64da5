"""Environment steps per second while training the Panda DDQN policy, at a small size.

    .venv/bin/python bench/train_throughput.py              # 200 episodes of model B
    .venv/bin/python bench/train_throughput.py --small      # smoke run: 20 short episodes

It times a short training run of model B (mixed exploration and the gamma schedule on,
so the controller is consulted each step) after a tiny warm-up run (imports, numba
kernels), and beside it the two parts alone: the batched environment stepped with
random actions, and Double-DQN gradient steps on a full replay buffer. The results replace
their own section of ``bench/results_train.md`` (the rest stays), with the machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.results import machine, replace_section  # noqa: E402
from ivspec.envs.panda.batched import BatchedPandaReach  # noqa: E402
from ivspec.envs.panda.constants import N_ACTIONS, OBS_DIM  # noqa: E402
from ivspec.train.ddqn import (  # noqa: E402
    DDQNConfig,
    QNetwork,
    gradient_step,
    make_optimizer,
)
from ivspec.train.panda import TrainConfig, train_panda  # noqa: E402
from ivspec.train.replay import ReplayBuffer  # noqa: E402

RESULTS = Path(__file__).with_name("results_train.md")


def env_only(n_envs: int, steps: int, seed: int) -> float:
    env = BatchedPandaReach(n_envs, seed=seed)
    env.reset()
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, N_ACTIONS, size=(steps, n_envs))
    env.step(actions[0])
    start = time.perf_counter()
    for a in actions:
        env.step(a)
        env.controller_actions()
    return steps * n_envs / (time.perf_counter() - start)


def gradient_only(config: DDQNConfig, steps: int) -> float:
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    online, target = (
        QNetwork.for_config(config, OBS_DIM, N_ACTIONS),
        QNetwork.for_config(config, OBS_DIM, N_ACTIONS),
    )
    optimizer = make_optimizer(online, config)
    buffer = ReplayBuffer(50_000, OBS_DIM)
    n = 50_000
    buffer.add(
        rng.random((n, OBS_DIM), dtype=np.float32),
        rng.integers(0, N_ACTIONS, n),
        rng.choice([-1.0, 0.0, 1.0], n),
        rng.random((n, OBS_DIM), dtype=np.float32),
        rng.random(n) < 0.01,
    )
    for _ in range(20):
        gradient_step(
            online, target, optimizer, buffer.sample(config.batch_size, rng), 0.99, config
        )
    start = time.perf_counter()
    for _ in range(steps):
        gradient_step(
            online, target, optimizer, buffer.sample(config.batch_size, rng), 0.99, config
        )
    return steps / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--n-envs", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--small", action="store_true", help="a smoke run (seconds)")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)

    run = TrainConfig.for_variant(
        "B",
        episodes=args.episodes,
        n_envs=args.n_envs,
        seed=args.seed,
        learning_starts=1_000,
        eval_every=0,
    )
    if args.small:
        run = run.with_fields(episodes=20, max_steps=60, learning_starts=200)
    load_before = os.getloadavg()[0]
    train_panda(
        run.with_fields(episodes=4, max_steps=20, learning_starts=32, batch_size=32)
    )  # warm-up
    result = train_panda(run)
    config = run.ddqn
    env_rate = env_only(config.n_envs, 300 if args.small else 3_000, args.seed)
    grad_rate = gradient_only(config, 200 if args.small else 2_000)
    load_after = os.getloadavg()[0]

    per_batched_step_ms = 1000 * result.wall_s / max(1, result.env_steps / config.n_envs)
    command = "bench/train_throughput.py" + (" --small" if args.small else "")
    if not args.small and (args.episodes, args.n_envs, args.seed) != (200, 16, 0):
        command += f" --episodes {args.episodes} --n-envs {args.n_envs} --seed {args.seed}"
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    lines = [
        "## Training throughput (`bench/train_throughput.py`)",
        "",
        f"Command: `.venv/bin/python {command}`  ",
        f"Machine: {machine()}; Python "
        f"{platform.python_version()}, torch {torch.__version__} "
        f"({config.torch_threads} thread); {stamp}.  ",
        f"Load average {load_before:.1f} before, {load_after:.1f} after (the machine is "
        "shared: numbers are for one run, not the best of several).",
        "",
        f"Model B, {config.n_envs} environments stepped at once, {config.gradient_steps} "
        f"gradient step(s) (batch {config.batch_size}, {config.n_step}-step returns) per "
        f"batched step after {config.learning_starts:,} "
        f"transitions; {result.episodes:,} episodes, {result.env_steps:,} env steps, "
        f"{result.gradient_steps:,} gradient steps in {result.wall_s:.1f} s.",
        "",
        "| measure | value |",
        "|---|---:|",
        f"| env steps/s during training | {result.env_steps_per_s:,.0f} |",
        f"| ms per batched step (act + env + learn) | {per_batched_step_ms:.2f} |",
        f"| batched env alone, steps/s (random actions + controller) | {env_rate:,.0f} |",
        f"| gradient steps/s alone | {grad_rate:,.0f} |",
        "",
    ]
    text = "\n".join(lines)
    replace_section("train-throughput", text, args.out)  # other sections of the file stay
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
