"""Train a PPO policy on CartPole-v1 with Stable-Baselines3 and export it to ONNX.

The policy is SB3's default ``MlpPolicy`` (two hidden layers of 64 Tanh units for the
actor, two more for the critic), trained with RL Zoo's tuned CartPole hyperparameters
(8 environments, 32 steps each per rollout, 20 epochs, linearly decayed learning rate and
clip range), seeded. Writes, beside this file unless ``--out`` says otherwise:

- ``ppo_cartpole.onnx``: the actor, observation -> the logits of the 2 actions
  (0 pushes the cart left, 1 right), exported as SB3's "Exporting models" page shows
  (``torch.onnx.export`` of the features extractor, ``mlp_extractor`` and ``action_net``);
- ``ppo_cartpole_value.onnx``: the critic, observation -> its value estimate;

then plays greedy episodes with the exported actor through onnxruntime and prints their
mean return (CartPole-v1 stops at 500). Run from the repository root:

    .venv/bin/python examples/sb3/train.py                 # or: make example-sb3 TRAIN=1
    .venv/bin/python examples/sb3/train.py --timesteps 2000 --out /tmp/sb3
"""

from __future__ import annotations

import argparse
import io
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
TIMESTEPS = 60_000
SEED = 0
EVAL_EPISODES = 20
ENV_ID = "CartPole-v1"
N_ENVS = 8


def linear(start: float):
    """SB3's schedule: ``start`` at the beginning of training, 0 at the end."""
    return lambda progress_remaining: progress_remaining * start


def make_model(timesteps: int, seed: int):
    """PPO on CartPole with RL Zoo's hyperparameters (``hyperparams/ppo.yml``, CartPole-v1)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env(ENV_ID, n_envs=N_ENVS, seed=seed)
    return PPO(
        "MlpPolicy",
        env,
        n_steps=32,
        batch_size=256,
        gae_lambda=0.8,
        gamma=0.98,
        n_epochs=20,
        ent_coef=0.0,
        learning_rate=linear(1e-3),
        clip_range=linear(0.2),
        seed=seed,
        device="cpu",
        verbose=0,
    )


def progress_callback(total: int, lines: int = 10):
    """An SB3 callback printing one line per ``total / lines`` timesteps: the timesteps
    done, the mean return of the last 100 finished episodes, the seconds so far."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Progress(BaseCallback):
        def _on_training_start(self) -> None:
            self.start = time.perf_counter()
            self.next_report = total / lines

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_report:
                self.next_report += total / lines
                episodes = self.model.ep_info_buffer
                mean = np.mean([e["r"] for e in episodes]) if episodes else float("nan")
                elapsed = time.perf_counter() - self.start
                print(
                    f"timesteps {self.num_timesteps:,}/{total:,}  "
                    f"mean return (last 100 episodes) {mean:.1f}  {elapsed:.1f}s",
                    flush=True,
                )
            return True

    return Progress()


def onnx_bytes(torch, module) -> bytes:
    """``module`` exported with the TorchScript exporter (SB3's documented path), a
    dynamic batch, the input named ``obs``."""
    buffer = io.BytesIO()
    with warnings.catch_warnings():  # torch's notice that this exporter is the legacy one
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            module,
            torch.zeros(1, 4),
            buffer,
            opset_version=17,
            input_names=["obs"],
            output_names=["out"],
            dynamic_axes={"obs": {0: "batch"}, "out": {0: "batch"}},
            dynamo=False,
        )
    return buffer.getvalue()


def heads(torch, policy):
    """The actor (observation -> action logits) and the critic (observation -> value) of
    an ``ActorCriticPolicy``, each as ``policy.forward`` computes it."""

    class Actor(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.policy = policy

        def forward(self, obs):
            features = self.policy.extract_features(obs, self.policy.pi_features_extractor)
            return self.policy.action_net(self.policy.mlp_extractor.forward_actor(features))

    class Critic(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.policy = policy

        def forward(self, obs):
            features = self.policy.extract_features(obs, self.policy.vf_features_extractor)
            return self.policy.value_net(self.policy.mlp_extractor.forward_critic(features))

    return Actor().eval(), Critic().eval()


def export(torch, policy, out: Path) -> tuple[Path, Path]:
    """Write both heads to ``out``; each ONNX file must match torch on random states."""
    import onnxruntime as ort

    paths = out / "ppo_cartpole.onnx", out / "ppo_cartpole_value.onnx"
    states = np.random.default_rng(0).uniform(-2, 2, (256, 4)).astype(np.float32)
    for module, path in zip(heads(torch, policy), paths, strict=True):
        path.write_bytes(onnx_bytes(torch, module))
        session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        with torch.no_grad():
            expected = module(torch.as_tensor(states)).numpy()
        actual = session.run(None, {"obs": states})[0]
        np.testing.assert_allclose(actual, expected, rtol=1e-5, atol=1e-5)
    return paths


def evaluate(actor: Path, episodes: int, seed: int) -> np.ndarray:
    """Returns of greedy episodes (argmax of the exported logits, run by onnxruntime)."""
    import gymnasium as gym
    import onnxruntime as ort

    session = ort.InferenceSession(str(actor), providers=["CPUExecutionProvider"])
    env = gym.make(ENV_ID)
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, done = 0.0, False
        while not done:
            logits = session.run(None, {"obs": obs[None].astype(np.float32)})[0]
            obs, reward, terminated, truncated, _ = env.step(int(np.argmax(logits)))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return np.asarray(returns)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--timesteps", type=int, default=TIMESTEPS, help="training steps (default %(default)s)"
    )
    parser.add_argument("--seed", type=int, default=SEED, help="default %(default)s")
    parser.add_argument(
        "--episodes",
        type=int,
        default=EVAL_EPISODES,
        help="greedy evaluation episodes (default %(default)s)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=HERE,
        help="folder for the .onnx files (default: beside this file)",
    )
    args = parser.parse_args(argv)
    if args.timesteps < 1 or args.episodes < 1:
        parser.error("--timesteps and --episodes must be at least 1")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    import torch

    torch.set_num_threads(1)  # small networks: one thread is fastest, and reproducible
    args.out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    model = make_model(args.timesteps, args.seed)
    model.learn(total_timesteps=args.timesteps, callback=progress_callback(args.timesteps))
    seconds = time.perf_counter() - start
    # SB3 collects whole rollouts (8 environments x 32 steps), so it may run a few more
    print(f"trained {model.num_timesteps:,} timesteps (seed {args.seed}) in {seconds:.1f}s")
    for path in export(torch, model.policy, args.out):
        print(f"wrote {path} ({path.stat().st_size:,} bytes)")
    returns = evaluate(args.out / "ppo_cartpole.onnx", args.episodes, seed=10_000 + args.seed)
    print(
        f"greedy return over {args.episodes} episodes (onnxruntime): "
        f"mean {returns.mean():.1f}, min {returns.min():.0f}, max {returns.max():.0f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
