"""Greedy evaluation of an exported policy on the Panda reaching task (onnxruntime, no torch)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ivspec.envs.panda.constants import FINE_GOAL, FINE_RADIUS, N_ACTIONS, OBS_DIM
from ivspec.errors import Diagnostic, ModelError

__all__ = ["FINE_GOAL", "FINE_RADIUS", "EvalResult", "OnnxPolicy", "evaluate", "evaluate_policy"]


@dataclass(frozen=True, eq=False)
class EvalResult:
    """Greedy episodes of one model, each from a random start to a random target."""

    episodes: int
    """Episodes run."""
    tolerance: float
    """Success radius used, metres."""
    fine_approach: bool
    """Whether the controller's fine approach finished episodes that reached ``FINE_RADIUS``."""
    success_rate: float
    """Share of episodes that ended within ``tolerance`` of the target."""
    mean_steps: float
    """Mean episode length, env steps (fine-approach steps included)."""
    mean_final_distance: float
    """Mean flange-to-target distance at the end of the episodes, metres."""
    median_final_distance: float
    """Median of the same, metres."""
    limit_violations: int
    """Limit-violating steps, all episodes together."""
    episodes_with_violation: float
    """Share of episodes with at least one limit-violating step."""
    reached_fine: float
    """Share of episodes in which the flange came within ``FINE_RADIUS`` of the target."""
    fine_precision: float
    """Among the episodes that reached ``FINE_RADIUS``: the share that ended within
    ``FINE_GOAL`` (nan if none reached it)."""
    final_distances: np.ndarray
    """(episodes,) final distances, metres."""
    steps: np.ndarray
    """(episodes,) episode lengths."""
    successes: np.ndarray
    """(episodes,) bool."""


class OnnxPolicy:
    """A greedy policy read from an ONNX file: ``argmax`` of its outputs (ties to the lowest).

    The model goes through ``load_network`` (so an unreadable or unsupported file is the
    same clear error as in ``ivspec check``) and runs in onnxruntime on the file's bytes.
    """

    def __init__(self, path: str | Path) -> None:
        from ivspec.network import load_network

        self.path = Path(path)
        self.network = load_network(self.path)
        if (self.network.n_inputs, self.network.n_outputs) != (OBS_DIM, N_ACTIONS):
            raise ModelError(
                Diagnostic(
                    "M002",
                    f"{self.path}: the Panda task needs one input of {OBS_DIM} and one output "
                    f"of {N_ACTIONS} values",
                    help=f"the model has {self.network.n_inputs} inputs and "
                    f"{self.network.n_outputs} outputs",
                )
            )

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        return self.network.run_onnx(np.asarray(obs).reshape(1, -1))[0]

    def __call__(self, obs: np.ndarray) -> int:
        return int(np.argmax(self.q_values(obs)))


def evaluate(
    model_path: str | Path,
    episodes: int = 1000,
    tolerance: float = 0.05,
    seed: int = 0,
    fine_approach: bool = False,
    *,
    max_steps: int = 300,
    step_deg: float = 2.0,
    limits: str = "paper",
    progress: Callable[[int, int], None] | None = None,
) -> EvalResult:
    """Run ``episodes`` greedy episodes of the ONNX policy at ``model_path``.

    Episode ``i`` starts from ``PandaReachEnv.reset(seed=seed + i)``. With
    ``fine_approach``, once the flange is within 2 cm the controller's fine
    approach finishes the episode (useful with ``tolerance`` under 2 cm, e.g.
    0.001). ``progress(done, episodes)`` is called after every episode.
    """
    policy = OnnxPolicy(model_path)
    return evaluate_policy(
        lambda obs, info: policy(obs),
        episodes,
        tolerance,
        seed,
        fine_approach,
        max_steps=max_steps,
        step_deg=step_deg,
        limits=limits,
        progress=progress,
    )


def evaluate_policy(
    policy: Callable[[np.ndarray, dict[str, Any]], int],
    episodes: int = 1000,
    tolerance: float = 0.05,
    seed: int = 0,
    fine_approach: bool = False,
    *,
    max_steps: int = 300,
    step_deg: float = 2.0,
    limits: str = "paper",
    progress: Callable[[int, int], None] | None = None,
) -> EvalResult:
    """:func:`evaluate` for any policy ``(obs, info) -> action`` (the directional controller,
    for one: ``ivspec.envs.panda.DirectionalController()``)."""
    from ivspec.envs.panda.controller import fine_approach as finish
    from ivspec.envs.panda.env import PandaReachEnv

    if episodes < 1:
        raise ValueError("episodes must be at least 1")
    env = PandaReachEnv(tolerance=tolerance, step_deg=step_deg, limits=limits, max_steps=max_steps)
    distances = np.zeros(episodes)
    steps = np.zeros(episodes, dtype=np.int64)
    successes = np.zeros(episodes, dtype=bool)
    reached = np.zeros(episodes, dtype=bool)
    violating = np.zeros(episodes, dtype=np.int64)
    for i in range(episodes):
        obs, info = env.reset(seed=seed + i)
        done = False
        while not done:
            reached[i] |= info["distance"] <= FINE_RADIUS
            if fine_approach and reached[i]:
                result = finish(env, goal=min(FINE_GOAL, tolerance))
                if result is not None:
                    info = result[4]
                    violating[i] += int(info["limit_violation"])
                break
            obs, _, terminated, truncated, info = env.step(policy(obs, info))
            violating[i] += int(info["limit_violation"])
            done = terminated or truncated
        reached[i] |= info["distance"] <= FINE_RADIUS
        distances[i] = info["distance"]
        steps[i] = info["steps"]
        successes[i] = info["is_success"]
        if progress is not None:
            progress(i + 1, episodes)
    return EvalResult(
        episodes=episodes,
        tolerance=tolerance,
        fine_approach=fine_approach,
        success_rate=float(successes.mean()),
        mean_steps=float(steps.mean()),
        mean_final_distance=float(distances.mean()),
        median_final_distance=float(np.median(distances)),
        limit_violations=int(violating.sum()),
        episodes_with_violation=float((violating > 0).mean()),
        reached_fine=float(reached.mean()),
        fine_precision=float((distances[reached] <= FINE_GOAL).mean()) if reached.any() else np.nan,
        final_distances=distances,
        steps=steps,
        successes=successes,
    )
