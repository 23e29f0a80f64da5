"""The Panda case study's training recipe: the environment, its reward shaping and the
paper's two models, on top of the environment-agnostic :mod:`ivspec.train.ddqn`.

Model A is plain Double DQN; model B adds the paper's two optimisations: a discount
factor that decreases linearly over training (delayed rewards first, short-term ones at
the end) and mixed exploration (a share of the random actions replaced by the
directional controller's action). :meth:`TrainConfig.for_variant` builds either with
the settings that learned fastest (``research/training-log.md``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from ivspec.errors import IvspecError
from ivspec.train.ddqn import DDQNConfig, TrainProgress, TrainResult, invalid, train

VARIANT_RECIPE: dict[str, Any] = {
    "progress_reward": 50.0,
    "reference_reward": 1.0,
    "reference_softness": 30.0,
    "limit_penalty": 1.0,
    "n_step": 1,
    "gamma": 0.5,
    "gamma_end": 0.1,
    "learning_rate_end": 1e-4,
    "centred_inputs": True,
    "tolerance": 0.02,
    "eval_tolerance": 0.05,
}
"""What :meth:`TrainConfig.for_variant` sets beyond the two optimisations (both variants),
fields of :class:`~ivspec.train.ddqn.DDQNConfig` and of :class:`PandaRecipe` alike."""

EVAL_SEED_OFFSET = 10_007
"""The greedy measurements' environments are seeded ``seed + EVAL_SEED_OFFSET``."""


@dataclass(frozen=True)
class PandaRecipe:
    """The Panda side of a training run: the environment, the dense rewards the agent
    learns from (:class:`ivspec.train.shaping.ShapedRewards`) and the greedy measurement."""

    tolerance: float = 0.05
    """Metres: an episode succeeds (and ends) when the flange is this close to the target."""
    step_deg: float = 2.0
    """Degrees a joint turns per action (the paper's omega)."""
    max_steps: int = 300
    """Steps before an episode is truncated (with reward -1)."""
    start: str = "random"
    """Starting joint configuration: ``random`` or ``zero``."""
    limits: str = "paper"
    """Joint ranges: ``paper`` (+-120 degrees on joints 1-6) or ``franka``."""
    progress_reward: float = 0.0
    """A dense progress term (an addition beyond the paper,
    :class:`ivspec.train.shaping.ProgressReward`): each step's reward gains
    ``progress_reward * (d - d')``, the metres the flange came closer to the target; 0
    turns it off (the log's returns stay the environment's)."""
    reference_reward: float = 0.0
    """A joint-space progress term (an addition beyond the paper,
    :class:`ivspec.train.shaping.ReferenceReward`): each step's reward gains
    ``reference_reward`` for a step towards the nearer of the target's two posture
    solutions and loses it for a step away; 0 turns it off."""
    reference_softness: float = 0.0
    """Degrees over which the reference term fades out near the solution: a step's worth is
    ``tanh(e / s)`` of a full one at joint error ``e`` (the change of ``s log cosh(e / s)``,
    :func:`ivspec.train.shaping.joint_distance`) instead of +-1 up to the solution; 0 is the
    plain ``|e|``."""
    reference_miss_penalty: float = 3000.0
    """Degrees of joint distance the reference term charges per metre a posture's solution
    misses the target by."""
    limit_penalty: float = 0.0
    """Subtracted from the reward the agent learns from on every step flagged
    ``limit_violation`` (an addition beyond the paper); 0 turns it off."""
    eval_episodes: int = 100
    """Episodes per greedy measurement (``DDQNConfig.eval_every``)."""
    eval_tolerance: float = 0.0
    """Metres: the greedy measurement's tolerance; 0 uses ``tolerance``. (Training to 2 cm
    and measuring at 5 cm logs the criterion the models are judged by.)"""

    def env_kwargs(self) -> dict[str, Any]:
        """The environment's constructor arguments."""
        return {
            "tolerance": self.tolerance,
            "step_deg": self.step_deg,
            "max_steps": self.max_steps,
            "start": self.start,
            "limits": self.limits,
        }

    @property
    def eval_tolerance_m(self) -> float:
        """The greedy measurement's tolerance in metres."""
        return self.eval_tolerance or self.tolerance

    def problems(self) -> list[str]:
        """Every value out of range, described."""
        problems = [
            f"{name} must be at least 1"
            for name in ("max_steps", "eval_episodes")
            if getattr(self, name) < 1
        ]
        for name in ("tolerance", "step_deg"):
            if not getattr(self, name) > 0:
                problems.append(f"{name} must be positive")
        for name in (
            "progress_reward",
            "reference_reward",
            "reference_softness",
            "reference_miss_penalty",
            "limit_penalty",
            "eval_tolerance",
        ):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                problems.append(f"{name} must not be negative")
        return problems

    def make_env(self, n_envs: int, seed: int):
        """The training environment: ``BatchedPandaReach`` with the dense rewards."""
        from ivspec.envs.panda.batched import BatchedPandaReach
        from ivspec.train.shaping import ShapedRewards

        return ShapedRewards(
            BatchedPandaReach(n_envs, seed=seed, **self.env_kwargs()),
            progress=self.progress_reward,
            reference=self.reference_reward,
            softness=self.reference_softness,
            miss_penalty=self.reference_miss_penalty,
            limit_penalty=self.limit_penalty,
        )

    def make_eval_env(self, seed: int):
        """The greedy measurement's environment: ``eval_episodes`` plain (sparse-reward)
        ones at ``eval_tolerance_m``."""
        from ivspec.envs.panda.batched import BatchedPandaReach

        kwargs = {**self.env_kwargs(), "tolerance": self.eval_tolerance_m}
        return BatchedPandaReach(self.eval_episodes, seed=seed + EVAL_SEED_OFFSET, **kwargs)


@dataclass(frozen=True)
class TrainConfig:
    """A Panda training run: the algorithm's settings and the Panda recipe's."""

    ddqn: DDQNConfig = field(default_factory=DDQNConfig)
    """The Double-DQN settings."""
    panda: PandaRecipe = field(default_factory=PandaRecipe)
    """The environment, its shaping and the greedy measurement."""

    @classmethod
    def field_defaults(cls) -> dict[str, Any]:
        """Every settable field of both parts, by name, with its default."""
        return {f.name: f.default for part in (DDQNConfig, PandaRecipe) for f in fields(part)}

    @classmethod
    def for_variant(cls, variant: str, **overrides: Any) -> TrainConfig:
        """The case study's recipes: model ``A`` (Double DQN) or ``B`` (the same with the
        paper's scaling gamma and mixed exploration).

        Both learn from two dense terms, progress towards the target
        (``progress_reward=50``) and joint steps towards the nearer posture solution
        (``reference_reward=1``, ``reference_softness=30``), and a penalty for pushing
        against a joint limit (``limit_penalty=1``), with one-step targets, gamma 0.5 (B:
        0.5 -> 0.1), Adam's step size falling from 1e-3 to 1e-4 over the second half
        (``learning_rate_end``) and centred inputs (``centred_inputs``: the same
        9-64-64-12 network once exported); episodes end at 2 cm (``tolerance``, where the
        controller's fine approach takes over) while the greedy measurements count 5 cm
        (``eval_tolerance``). The plain ``TrainConfig()`` defaults are the sparse reward
        alone. ``overrides``, fields of either part by name, win over both."""
        key = variant.upper()
        if key not in ("A", "B"):
            raise IvspecError(f"unknown variant {variant!r} (expected A or B)", code="T002")
        on = key == "B"
        base = {"label": key, "gamma_schedule": on, "mixed_exploration": on, **VARIANT_RECIPE}
        return cls().with_fields(**{**base, **overrides})

    def with_fields(self, **values: Any) -> TrainConfig:
        """A copy with ``values`` set, each given to the part that has the field."""
        ddqn_names = {f.name for f in fields(DDQNConfig)}
        panda_names = {f.name for f in fields(PandaRecipe)}
        unknown = sorted(set(values) - ddqn_names - panda_names)
        if unknown:
            raise TypeError(f"no training field named {', '.join(unknown)}")
        return TrainConfig(
            replace(self.ddqn, **{k: v for k, v in values.items() if k in ddqn_names}),
            replace(self.panda, **{k: v for k, v in values.items() if k in panda_names}),
        )

    def validate(self) -> None:
        """Raise an :class:`IvspecError` naming every value out of range, in both parts."""
        invalid(self.ddqn.problems() + self.panda.problems())


def train_panda(
    config: TrainConfig, progress: Callable[[TrainProgress], bool | None] | None = None
) -> TrainResult:
    """Train on the Panda reaching task: :func:`ivspec.train.ddqn.train` on the recipe's
    shaped environment (seeded ``config.ddqn.seed``), the greedy measurements on plain
    ones. With an ``out_dir``, the recipe goes to ``panda.json`` beside the algorithm's
    ``config.json``."""
    config.validate()
    ddqn, panda = config.ddqn, config.panda
    if ddqn.out_dir is not None:
        out = Path(ddqn.out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "panda.json").write_text(json.dumps(asdict(panda), indent=2) + "\n")
    env = panda.make_env(ddqn.n_envs, ddqn.seed)
    eval_env = panda.make_eval_env(ddqn.seed) if ddqn.eval_every else None
    return train(ddqn, env, progress, eval_env=eval_env)
