"""Double DQN on a batched environment, in one loop that reads top to bottom.

The loop is CleanRL's single-file DQN (act epsilon-greedily, step, store, learn, update
the target network, log) for an environment that steps ``n_envs`` episodes at once and
resets finished ones itself, with Double-DQN targets and two options of the paper's
model B: a discount factor that decreases linearly over training and mixed
exploration (a share of the random actions replaced by the environment's guide, the
Panda task's directional controller). Nothing here knows the Panda task: the sizes come
from the environment's spaces, and reward shaping is a wrapper of the environment
(:mod:`ivspec.train.shaping`); :mod:`ivspec.train.panda` is the case study's recipe.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import pickle
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from ivspec.errors import IvspecError
from ivspec.train.log import LogRow, LogWriter
from ivspec.train.nstep import NStepWriter
from ivspec.train.replay import Batch, ReplayBuffer

# Action sources reported by `select_actions`.
GREEDY, RANDOM, CONTROLLER = 0, 1, 2


@dataclass(frozen=True)
class DDQNConfig:
    """Everything the algorithm depends on; two runs with equal configs and equal
    environments are identical."""

    episodes: int = 20_000
    """Training stops once this many episodes have finished (all environments together)."""
    seed: int = 0
    """Seeds torch and numpy (network initialisation, exploration, replay sampling); the
    environments are seeded by whoever builds them."""
    label: str = ""
    """A name for the run in logs and plots (the CLI sets ``A`` or ``B``)."""
    n_envs: int = 16
    """Environments stepped at once (the batched environment's size)."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden layer widths of the Q network (ReLU); the paper's is 9-64-64-12."""
    centred_inputs: bool = False
    """The network's first layer sees ``2 * obs - 1`` (observations in [0, 1] centred on 0:
    an addition beyond the paper that makes Adam fit the same network faster); the
    exported model folds it into the first layer's weights, so it still takes the
    environment's observation."""
    learning_rate: float = 1e-3
    """Adam's step size."""
    learning_rate_end: float = 0.0
    """If positive, the step size falls linearly from ``learning_rate`` to this over the
    second half of the episodes (less noise in the late Q values, where the greedy ranking
    of close actions is decided); 0 keeps it constant."""
    batch_size: int = 512
    """Transitions per gradient step."""
    buffer_size: int = 500_000
    """Capacity of the replay buffer, in transitions."""
    learning_starts: int = 5_000
    """Transitions collected before the first gradient step."""
    train_every: int = 1
    """Batched environment steps between two rounds of gradient steps."""
    gradient_steps: int = 2
    """Gradient steps per round."""
    target_update_every: int = 1_000
    """Gradient steps between two copies of the online network into the target network
    (hard updates, when ``target_tau`` is 0)."""
    target_tau: float = 0.005
    """Polyak averaging: after every gradient step the target network moves this share of
    the way to the online one; 0 turns it off (hard copies every ``target_update_every``)."""
    n_step: int = 10
    """Steps of reward per transition (n-step returns, an addition beyond the paper's
    one-step DDQN); 1 is plain one-step Double DQN."""
    epsilon_start: float = 1.0
    """Exploration rate at the start of training."""
    epsilon_end: float = 0.1
    """Exploration rate once the decay is over."""
    epsilon_decay: float = 0.6
    """Fraction of the training episodes over which epsilon decreases linearly."""
    gamma: float = 0.99
    """Discount factor (the starting one when ``gamma_schedule`` is on)."""
    gamma_end: float = 0.95
    """Discount factor at the end of training when ``gamma_schedule`` is on."""
    gamma_schedule: bool = False
    """Model B: gamma decreases linearly from ``gamma`` to ``gamma_end`` over training."""
    mixed_exploration: bool = False
    """Model B: a share of the epsilon-random actions is the environment's guide action
    (``env.controller_actions()``; the Panda task's directional controller)."""
    controller_share: float = 0.25
    """Share of the epsilon-random actions replaced under mixed exploration (paper: 25%)."""
    huber_delta: float = 1.0
    """Where the Huber loss turns from quadratic to linear."""
    max_grad_norm: float = 10.0
    """Gradients are clipped to this global L2 norm."""
    log_every: int = 100
    """Episodes per CSV row (the success rate is over each window of this many)."""
    progress_every: int = 10
    """The progress callback is called each time this many more episodes have finished (and
    after every log row)."""
    eval_every: int = 0
    """Every this many episodes (a multiple of ``log_every``), run one greedy episode in
    each environment of the ``eval_env`` given to :func:`train`; 0 turns it off."""
    checkpoint_every: int = 1_000
    """Episodes between two checkpoints (one is always written at the end)."""
    torch_threads: int = 1
    """Threads torch may use (set with ``torch.set_num_threads``)."""
    out_dir: str | None = None
    """Where the log, checkpoint and ONNX model go; None keeps everything in memory."""

    def problems(self) -> list[str]:
        """Every value out of range, described."""
        problems = []
        positive = (
            "episodes",
            "n_envs",
            "batch_size",
            "buffer_size",
            "train_every",
            "gradient_steps",
            "target_update_every",
            "log_every",
            "progress_every",
            "checkpoint_every",
            "torch_threads",
            "n_step",
        )
        problems += [f"{name} must be at least 1" for name in positive if getattr(self, name) < 1]
        for name in ("epsilon_start", "epsilon_end", "controller_share", "target_tau"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                problems.append(f"{name} must be in [0, 1]")
        for name in ("gamma", "gamma_end"):
            if not 0.0 <= getattr(self, name) < 1.0:
                problems.append(f"{name} must be in [0, 1)")
        if not 0.0 < self.epsilon_decay <= 1.0:
            problems.append("epsilon_decay must be in (0, 1]")
        for name in ("learning_rate", "huber_delta", "max_grad_norm"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                problems.append(f"{name} must be positive and finite")
        if not (math.isfinite(self.learning_rate_end) and self.learning_rate_end >= 0):
            problems.append("learning_rate_end must not be negative")
        if self.seed < 0:
            problems.append("seed must not be negative")
        if self.learning_starts < 0 or self.eval_every < 0:
            problems.append("learning_starts and eval_every must not be negative")
        if self.eval_every and self.eval_every % self.log_every:
            problems.append("eval_every must be a multiple of log_every")
        if not self.hidden or min(self.hidden) < 1:
            problems.append("hidden needs at least one layer, each of width at least 1")
        return problems

    def validate(self) -> None:
        """Raise an :class:`IvspecError` naming every value out of range."""
        invalid(self.problems())


def invalid(problems: list[str]) -> None:
    """Raise the T003 error listing ``problems``, if there are any."""
    if problems:
        raise IvspecError("invalid training configuration: " + "; ".join(problems), code="T003")


@dataclass(frozen=True)
class TrainProgress:
    """What the progress callback is told."""

    episodes: int
    """Episodes finished so far."""
    total_episodes: int
    """``DDQNConfig.episodes``."""
    env_steps: int
    """Environment steps so far."""
    wall_s: float
    """Seconds since training started."""
    success_rate: float
    """Training success rate over the last ``log_every`` episodes (nan before the first)."""
    epsilon: float
    """Current exploration rate."""
    gamma: float
    """Current discount factor."""
    greedy_success_rate: float
    """The last greedy measurement (nan if none yet)."""


@dataclass(frozen=True, eq=False)
class TrainResult:
    """A finished run."""

    config: DDQNConfig
    """The configuration it ran with."""
    policy: nn.Module
    """The trained online Q network (CPU, eval mode)."""
    episodes: int
    """Episodes finished (at least ``config.episodes``: the last batched step may end several)."""
    env_steps: int
    """Environment steps taken."""
    gradient_steps: int
    """Gradient steps taken."""
    wall_s: float
    """Seconds the run took."""
    log: tuple[LogRow, ...]
    """The CSV log's rows."""
    success_rate: float
    """Training success rate over the last ``log_every`` episodes."""
    greedy_success_rate: float
    """The last greedy measurement (nan when ``eval_every`` is 0)."""
    wall_to_95: float | None
    """Seconds until the success rate first reached 95% (greedy measurements when
    ``eval_every`` is set, training windows otherwise); None if it never did."""
    stopped: bool = False
    """Whether the progress callback stopped training before ``config.episodes``."""
    model_path: Path | None = None
    """The exported ONNX model, when ``out_dir`` is set."""
    checkpoint_path: Path | None = None
    """The last checkpoint, when ``out_dir`` is set."""
    log_path: Path | None = None
    """The CSV log, when ``out_dir`` is set."""

    @property
    def env_steps_per_s(self) -> float:
        return self.env_steps / self.wall_s if self.wall_s > 0 else math.nan


class BatchedEnv(Protocol):
    """What the trainer needs of a batched environment (``BatchedPandaReach``, or one
    wrapped by :class:`ivspec.train.shaping.ShapedRewards`).

    ``step`` returns ``(obs, reward, terminated, truncated, info)`` for all environments
    at once and resets the finished ones itself; ``info`` (attributes or a mapping of
    arrays) has ``is_success`` and ``final_obs`` (the finished episodes' last
    observations), and may have ``limit_violation`` (steps that broke a limit, counted in
    the log; 0 without it) and ``env_reward``: the environment's own reward where a wrapper
    changed the one returned (the log's returns are of that one).
    ``controller_actions()`` is needed under mixed exploration only."""

    single_observation_space: Any
    """A ``gymnasium.spaces.Box`` of shape ``(obs_dim,)``."""
    single_action_space: Any
    """A ``gymnasium.spaces.Discrete``: the network has ``n`` outputs."""

    def reset(self) -> np.ndarray: ...

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Any]: ...

    def controller_actions(self) -> np.ndarray: ...


class QNetwork(nn.Module):
    """The Q network: ``obs_dim`` -> hidden ReLU layers -> ``n_actions`` action values; with
    ``centred``, the first layer is applied to ``2 * obs - 1``, a parametrisation of the
    same Linear/ReLU network (:meth:`as_mlp`)."""

    def __init__(
        self,
        obs_dim: int,
        n_actions: int,
        hidden: tuple[int, ...] = (64, 64),
        centred: bool = False,
    ) -> None:
        super().__init__()
        self.centred = centred
        sizes = (obs_dim, *hidden, n_actions)
        layers: list[nn.Module] = []
        for k, (n_in, n_out) in enumerate(itertools.pairwise(sizes)):
            layers.append(nn.Linear(n_in, n_out))
            if k < len(sizes) - 2:
                layers.append(nn.ReLU())
        self.layers = nn.Sequential(*layers)

    @classmethod
    def for_config(cls, config: DDQNConfig, obs_dim: int, n_actions: int) -> QNetwork:
        """The network ``config`` describes for these sizes: its hidden widths and centring."""
        return cls(obs_dim, n_actions, tuple(config.hidden), config.centred_inputs)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(2.0 * x - 1.0 if self.centred else x)

    def as_mlp(self) -> nn.Sequential:
        """The same function as a plain Linear/ReLU stack on the observation (a copy): the
        centring folded into the first layer, ``W (2x - 1) + b = (2W) x + (b - W 1)``."""
        layers = copy.deepcopy(self.layers)
        if self.centred:
            with torch.no_grad():
                first = layers[0]
                first.bias -= first.weight.sum(dim=1)
                first.weight *= 2.0
        return layers


def double_dqn_targets(
    online: nn.Module,
    target: nn.Module,
    rewards: torch.Tensor,
    next_obs: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
    n_steps: torch.Tensor | None = None,
) -> torch.Tensor:
    """``r + gamma**n * (1 - terminated) * Q_target(s', argmax_a Q_online(s', a))``.

    The online network picks the next action and the target network values it
    (van Hasselt et al., 2016); plain DQN would take ``max_a Q_target(s', a)``.
    Truncated transitions have ``terminated == 0``: they bootstrap. ``n_steps``
    (default 1) is the number of environment steps between ``obs`` and ``next_obs``
    of each transition (n-step returns: ``rewards`` are then the discounted sums).
    """
    with torch.no_grad():
        next_actions = online(next_obs).argmax(dim=1, keepdim=True)
        next_values = target(next_obs).gather(1, next_actions).squeeze(1)
        discount = gamma if n_steps is None else torch.pow(gamma, n_steps)
        return rewards + discount * (1.0 - terminated) * next_values


def epsilon_at(config: DDQNConfig, fraction: float) -> float:
    """Exploration rate after ``fraction`` (0..1) of the training episodes."""
    t = min(1.0, max(0.0, fraction) / config.epsilon_decay)
    return config.epsilon_start + (config.epsilon_end - config.epsilon_start) * t


def gamma_at(config: DDQNConfig, fraction: float) -> float:
    """Discount factor after ``fraction`` (0..1) of the training episodes."""
    if not config.gamma_schedule:
        return config.gamma
    t = min(1.0, max(0.0, fraction))
    return config.gamma + (config.gamma_end - config.gamma) * t


def learning_rate_at(config: DDQNConfig, fraction: float) -> float:
    """Adam's step size after ``fraction`` (0..1) of the training episodes."""
    if config.learning_rate_end <= 0:
        return config.learning_rate
    t = min(1.0, max(0.0, 2.0 * fraction - 1.0))
    return config.learning_rate + (config.learning_rate_end - config.learning_rate) * t


def select_actions(
    q_values: np.ndarray,
    epsilon: float,
    rng: np.random.Generator,
    controller: np.ndarray | None = None,
    controller_share: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Epsilon-greedy actions for a batch, and where each came from (GREEDY, RANDOM, CONTROLLER).

    With ``controller`` given, each epsilon-random action is replaced by the
    controller's with probability ``controller_share`` (mixed exploration).
    """
    n, n_actions = q_values.shape
    explore = rng.random(n) < epsilon
    random_actions = rng.integers(0, n_actions, size=n)
    use_controller = rng.random(n) < controller_share
    actions = np.where(explore, random_actions, q_values.argmax(axis=1)).astype(np.int64)
    source = np.where(explore, RANDOM, GREEDY)
    if controller is not None:
        replace_mask = explore & use_controller
        actions[replace_mask] = np.asarray(controller)[replace_mask]
        source[replace_mask] = CONTROLLER
    return actions, source


def info_field(info: Any, name: str, default: Any = None) -> np.ndarray:
    """``info.name`` (``BatchedStepInfo``) or ``info[name]`` (a dict of arrays); ``default``
    where ``info`` has no such field and a default is given."""
    has = name in info if isinstance(info, Mapping) else hasattr(info, name)
    if not has and default is not None:
        return np.asarray(default)
    return np.asarray(info[name] if isinstance(info, Mapping) else getattr(info, name))


def final_observations(next_obs: np.ndarray, done: np.ndarray, info: Any) -> np.ndarray:
    """The observation each step really led to: for finished episodes, the final observation
    the auto-resetting environment put in ``info`` rather than the next episode's first."""
    if not done.any():
        return next_obs
    final = info_field(info, "final_obs")
    out = np.array(next_obs, dtype=np.float32, copy=True)
    out[done] = np.asarray(final, dtype=np.float32)[done]
    return out


def store_step(
    buffer: ReplayBuffer,
    obs: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    next_obs: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
    info: Any,
) -> None:
    """Add one batched step to the buffer: truncation bootstraps from the final observation,
    termination does not bootstrap at all."""
    done = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
    real_next = final_observations(next_obs, done, info)
    buffer.add(obs, actions, rewards, real_next, np.asarray(terminated, dtype=np.float32))


def gradient_step(
    online: nn.Module,
    target: nn.Module,
    optimizer: torch.optim.Optimizer,
    batch: Batch,
    gamma: float,
    config: DDQNConfig,
) -> float:
    """One Double-DQN step on ``batch``: Huber loss, clipped gradients. Returns the loss."""
    obs = torch.from_numpy(batch.obs)
    actions = torch.from_numpy(batch.actions)
    targets = double_dqn_targets(
        online,
        target,
        torch.from_numpy(batch.rewards),
        torch.from_numpy(batch.next_obs),
        torch.from_numpy(batch.terminated),
        gamma,
        None if batch.n_steps is None else torch.from_numpy(batch.n_steps),
    )
    q = online(obs).gather(1, actions.unsqueeze(1)).squeeze(1)
    loss = F.huber_loss(q, targets, delta=config.huber_delta)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    nn.utils.clip_grad_norm_(online.parameters(), config.max_grad_norm)
    optimizer.step()
    return float(loss.item())


def polyak_update(target: nn.Module, online: nn.Module, tau: float) -> None:
    """``target <- (1 - tau) * target + tau * online``, parameter by parameter."""
    with torch.no_grad():
        for t, o in zip(target.parameters(), online.parameters(), strict=True):
            t.lerp_(o, tau)


def make_optimizer(policy: nn.Module, config: DDQNConfig) -> torch.optim.Optimizer:
    """Adam, fused where this torch has a fused CPU kernel (fewer small ops per step)."""
    try:
        return torch.optim.Adam(policy.parameters(), lr=config.learning_rate, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(policy.parameters(), lr=config.learning_rate)


def greedy_q(policy: nn.Module, obs: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return policy(torch.from_numpy(np.asarray(obs, dtype=np.float32))).numpy()


def greedy_success_rate(policy: nn.Module, env: BatchedEnv) -> float:
    """Run one greedy episode in each of ``env``'s environments (until every one has ended:
    the environment's time limit bounds it); the share that succeeded."""
    obs = env.reset()
    n = obs.shape[0]
    finished = np.zeros(n, dtype=bool)
    success = np.zeros(n, dtype=bool)
    while not finished.all():
        obs, _, terminated, truncated, info = env.step(greedy_q(policy, obs).argmax(axis=1))
        newly = (np.asarray(terminated) | np.asarray(truncated)) & ~finished
        success[newly] = info_field(info, "is_success").astype(bool)[newly]
        finished |= newly
    return float(success.mean())


@dataclass
class _Episodes:
    """Running per-environment tallies and the finished episodes not yet logged."""

    n: int
    returns: np.ndarray = field(init=False)
    lengths: np.ndarray = field(init=False)
    violations: np.ndarray = field(init=False)
    pending: list[tuple[bool, float, int, int]] = field(default_factory=list)
    finished: int = 0

    def __post_init__(self) -> None:
        self.returns = np.zeros(self.n)
        self.lengths = np.zeros(self.n, dtype=np.int64)
        self.violations = np.zeros(self.n, dtype=np.int64)

    def record(self, rewards, done, success, violation) -> int:
        self.returns += rewards
        self.lengths += 1
        self.violations += violation
        ended = np.flatnonzero(done)
        for i in ended:
            self.pending.append(
                (
                    bool(success[i]),
                    float(self.returns[i]),
                    int(self.lengths[i]),
                    int(self.violations[i]),
                )
            )
        self.returns[ended] = 0.0
        self.lengths[ended] = 0
        self.violations[ended] = 0
        self.finished += len(ended)
        return len(ended)


def train(
    config: DDQNConfig,
    env: BatchedEnv,
    progress: Callable[[TrainProgress], bool | None] | None = None,
    *,
    eval_env: BatchedEnv | None = None,
) -> TrainResult:
    """Train a Double-DQN policy on ``env``; write its log, checkpoints and ONNX model to
    ``config.out_dir``.

    ``env`` steps ``config.n_envs`` environments at once (:class:`BatchedEnv`); the Q
    network's input and output sizes are its spaces'. ``eval_env`` (needed when
    ``config.eval_every`` is set) runs the greedy measurements, one episode per
    environment. ``progress`` gets a :class:`TrainProgress` every ``progress_every``
    episodes; returning False stops training early (the model trained so far is still
    checkpointed and exported, and ``TrainResult.stopped`` is set).
    """
    config.validate()
    if config.eval_every and eval_env is None:
        raise IvspecError(
            "eval_every needs an eval_env to measure the greedy policy on", code="T003"
        )
    torch.set_num_threads(config.torch_threads)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)

    obs = np.asarray(env.reset(), dtype=np.float32)
    obs_dim = env.single_observation_space.shape[0]
    n_actions = int(env.single_action_space.n)
    online = QNetwork.for_config(config, obs_dim, n_actions)
    target = QNetwork.for_config(config, obs_dim, n_actions)
    target.load_state_dict(online.state_dict())
    target.eval()
    optimizer = make_optimizer(online, config)
    buffer = ReplayBuffer(config.buffer_size, obs_dim)
    nstep = NStepWriter(buffer, config.n_step) if config.n_step > 1 else None

    out = Path(config.out_dir) if config.out_dir is not None else None
    writer = None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.json").write_text(json.dumps(asdict(config), indent=2) + "\n")
        writer = LogWriter(out / "train_log.csv")

    episodes = _Episodes(config.n_envs)
    rows: list[LogRow] = []
    losses: list[float] = []
    env_steps = grad_steps = batched_steps = 0
    greedy_rate = math.nan
    wall_to_95: float | None = None
    next_progress = config.progress_every
    next_checkpoint = config.checkpoint_every
    checkpoint_path = None
    stopped = False
    start = time.perf_counter()
    try:
        while episodes.finished < config.episodes:
            # Act: epsilon-greedy, some random actions the environment's guide's.
            fraction = episodes.finished / config.episodes
            epsilon, gamma = epsilon_at(config, fraction), gamma_at(config, fraction)
            for group in optimizer.param_groups:
                group["lr"] = learning_rate_at(config, fraction)
            controller = env.controller_actions() if config.mixed_exploration else None
            actions, _ = select_actions(
                greedy_q(online, obs), epsilon, rng, controller, config.controller_share
            )
            next_obs, rewards, terminated, truncated, info = env.step(actions)
            next_obs = np.asarray(next_obs, dtype=np.float32)
            done = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
            violation = info_field(info, "limit_violation", np.zeros(len(actions))).astype(np.int64)

            # Store: one-step transitions, or n-step ones once a window is full.
            if nstep is None:
                store_step(buffer, obs, actions, rewards, next_obs, terminated, truncated, info)
            else:
                real_next = final_observations(next_obs, done, info)
                nstep.add(obs, actions, rewards, real_next, terminated, done, gamma)
            episodes.record(
                np.asarray(env_rewards(rewards, info), dtype=np.float64),
                done,
                info_field(info, "is_success").astype(bool),
                violation,
            )
            obs = next_obs
            env_steps += len(actions)
            batched_steps += 1

            # Learn: Double-DQN gradient steps, then the target network follows.
            if len(buffer) >= max(config.learning_starts, config.batch_size) and (
                batched_steps % config.train_every == 0
            ):
                for _ in range(config.gradient_steps):
                    batch = buffer.sample(config.batch_size, rng)
                    losses.append(gradient_step(online, target, optimizer, batch, gamma, config))
                    grad_steps += 1
                    if config.target_tau > 0:
                        polyak_update(target, online, config.target_tau)
                    elif grad_steps % config.target_update_every == 0:
                        target.load_state_dict(online.state_dict())

            # Log: a row per log_every finished episodes, with a greedy measurement.
            logged_rows = len(rows)
            while len(episodes.pending) >= config.log_every:
                window = episodes.pending[: config.log_every]
                del episodes.pending[: config.log_every]
                logged = (len(rows) + 1) * config.log_every
                greedy = math.nan
                if eval_env is not None and config.eval_every and logged % config.eval_every == 0:
                    greedy = greedy_rate = greedy_success_rate(online, eval_env)
                wall_s = time.perf_counter() - start
                row = _row(window, logged, env_steps, wall_s, epsilon, gamma, losses, greedy)
                losses = []
                rows.append(row)
                if writer is not None:
                    writer.write(row)
                measured = row.greedy_success_rate if config.eval_every else row.success_rate
                if wall_to_95 is None and measured >= 0.95:
                    wall_to_95 = row.wall_s

            if out is not None and episodes.finished >= next_checkpoint:
                checkpoint_path = save_checkpoint(
                    out / "checkpoint.pt",
                    online,
                    target,
                    optimizer,
                    config,
                    episodes.finished,
                    env_steps,
                )
                next_checkpoint = (episodes.finished // config.checkpoint_every + 1) * (
                    config.checkpoint_every
                )
            if progress is not None and (
                episodes.finished >= next_progress
                or episodes.finished >= config.episodes
                or len(rows) > logged_rows
            ):
                go_on = progress(
                    TrainProgress(
                        episodes=episodes.finished,
                        total_episodes=config.episodes,
                        env_steps=env_steps,
                        wall_s=time.perf_counter() - start,
                        success_rate=rows[-1].success_rate if rows else math.nan,
                        epsilon=epsilon,
                        gamma=gamma,
                        greedy_success_rate=greedy_rate,
                    )
                )
                next_progress = (episodes.finished // config.progress_every + 1) * (
                    config.progress_every
                )
                if go_on is False:
                    stopped = True
                    break
    finally:
        if writer is not None:
            writer.close()
    wall = time.perf_counter() - start

    online.eval()
    model_path = log_path = None
    if out is not None:
        from ivspec.train.export import export_onnx

        checkpoint_path = save_checkpoint(
            out / "checkpoint.pt", online, target, optimizer, config, episodes.finished, env_steps
        )
        model_path = export_onnx(online, out / "model.onnx")
        log_path = out / "train_log.csv"
    result = TrainResult(
        config=config,
        policy=online,
        episodes=episodes.finished,
        env_steps=env_steps,
        gradient_steps=grad_steps,
        wall_s=wall,
        log=tuple(rows),
        success_rate=rows[-1].success_rate if rows else math.nan,
        greedy_success_rate=greedy_rate,
        wall_to_95=wall_to_95,
        stopped=stopped,
        model_path=model_path,
        checkpoint_path=checkpoint_path,
        log_path=log_path,
    )
    if out is not None:
        (out / "result.json").write_text(json.dumps(_summary(result), indent=2) + "\n")
    return result


def env_rewards(rewards: np.ndarray, info: Any) -> np.ndarray:
    """The environment's own rewards of a step: ``info``'s ``env_reward`` where a wrapper put
    it there (:class:`ivspec.train.shaping.ShapedRewards`), else ``rewards``."""
    return info_field(info, "env_reward", rewards)


def _row(window, episodes, env_steps, wall_s, epsilon, gamma, losses, greedy) -> LogRow:
    success, returns, lengths, violations = (np.array(col) for col in zip(*window, strict=True))
    return LogRow(
        episodes=episodes,
        env_steps=env_steps,
        wall_s=wall_s,
        success_rate=float(success.mean()),
        mean_return=float(returns.mean()),
        mean_length=float(lengths.mean()),
        limit_violations=float(violations.mean()),
        epsilon=float(epsilon),
        gamma=float(gamma),
        loss=float(np.mean(losses)) if losses else math.nan,
        greedy_success_rate=float(greedy),
    )


def _summary(result: TrainResult) -> dict[str, Any]:
    def number(x: float | None) -> float | None:
        return None if x is None or math.isnan(x) else round(float(x), 6)

    return {
        "label": result.config.label,
        "seed": result.config.seed,
        "episodes": result.episodes,
        "env_steps": result.env_steps,
        "gradient_steps": result.gradient_steps,
        "wall_s": number(result.wall_s),
        "env_steps_per_s": number(result.env_steps_per_s),
        "success_rate": number(result.success_rate),
        "greedy_success_rate": number(result.greedy_success_rate),
        "wall_to_95": number(result.wall_to_95),
        "stopped": result.stopped,
        "torch": torch.__version__,
    }


def save_checkpoint(
    path: Path,
    online: nn.Module,
    target: nn.Module,
    optimizer: torch.optim.Optimizer,
    config: DDQNConfig,
    episodes: int,
    env_steps: int,
) -> Path:
    """Write the networks, the optimiser state, the config and the counters to ``path``."""
    tmp = Path(path).with_suffix(".tmp")
    torch.save(
        {
            "online": online.state_dict(),
            "target": target.state_dict(),
            "optimizer": optimizer.state_dict(),
            "config": asdict(config),
            "episodes": episodes,
            "env_steps": env_steps,
        },
        tmp,
    )
    tmp.replace(path)
    return Path(path)


def load_checkpoint(path: str | Path) -> tuple[QNetwork, DDQNConfig, dict[str, Any]]:
    """The online network of a checkpoint (eval mode), its config, and the raw checkpoint."""
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
        known = {f.name for f in fields(DDQNConfig)}
        values = {k: v for k, v in data["config"].items() if k in known}
        values["hidden"] = tuple(values.get("hidden", (64, 64)))
        config = replace(DDQNConfig(), **values)
        online = data["online"]
        weights = [v for k, v in online.items() if k.startswith("layers.") and k.endswith("weight")]
        policy = QNetwork.for_config(config, weights[0].shape[1], weights[-1].shape[0])
        policy.load_state_dict(online)
    except (OSError, RuntimeError, KeyError, TypeError, IndexError, pickle.UnpicklingError) as exc:
        raise IvspecError(
            f"cannot read checkpoint {path}: {exc}".splitlines()[0], code="T004"
        ) from None
    policy.eval()
    return policy, config, data
