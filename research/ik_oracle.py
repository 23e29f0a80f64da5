"""Planners that know the Panda's kinematics: how far a policy could get, and with what reward.

    .venv/bin/python research/ik_oracle.py              # the recorded run: 1,000 episodes
    .venv/bin/python research/ik_oracle.py --episodes 20

Episodes as in ``bench/controller.py`` (``BatchedPandaReach(episodes, seed=0)``,
sub-env ``k`` seeded ``k``), tolerance 5 cm:

- *nearest-IK*: IK for the target from several seeds (the start, two fixed postures,
  random blends of the start), the solution within the limits closest to the start in
  L1, then the joint with the largest remaining error stepped towards it (the
  directional controller's rule, aimed at that solution instead of the configuration
  the target was drawn from). A planner, not something the network can copy (the
  solution depends on the start); it shows that 300 steps leave room for far more than
  95% once a policy looks past the joint limits.
- *greedy on the dense reward*: each step, the action with the largest one-step reward
  the trainer adds (``ReferenceReward`` weight ``reference``, ``ProgressReward`` weight
  ``progress``; first action on ties): the ceiling of a policy that has learned that
  reward's one-step values exactly. ``reference=0, progress=50`` is the one-step
  distance oracle of ``research/probes.py``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.controller import first_episodes  # noqa: E402
from ivspec.envs.panda import BatchedPandaReach  # noqa: E402
from ivspec.envs.panda.constants import (  # noqa: E402
    N_ACTIONS,
    N_ACTIVE,
    N_JOINTS,
    joint_limits_deg,
)
from ivspec.envs.panda.kinematics import forward_kinematics  # noqa: E402
from research.panda_ik import (  # noqa: E402
    reference_configuration,
    reference_potential,
    solve_ik,
    solve_references,
)
from research.probes import flange_potential, one_step_moves  # noqa: E402

DENSE_WEIGHTS = ((1.0, 0.0, 0.0), (1.0, 50.0, 0.0), (0.0, 50.0, 0.0), (1.0, 50.0, 30.0))
"""(reference weight, progress weight, reference softness in degrees) of the dense rows."""

IK_TOLERANCE = 0.01
"""Metres: an IK solution counts when its flange is this close to the target."""


def nearest_solutions(
    target: np.ndarray, start: np.ndarray, limits: str = "paper", random_seeds: int = 8
) -> tuple[np.ndarray, np.ndarray]:
    """The IK solution (n, 6) degrees closest to ``start`` (n, 6) in L1 among those found
    from several seeds, and whether one was found for each row (else it keeps the start)."""
    lo, hi = (np.asarray(v)[:N_ACTIVE] for v in joint_limits_deg(limits))
    rng = np.random.default_rng(1)
    azimuth = np.degrees(np.arctan2(target[:, 1], target[:, 0]))
    seeds = [start]
    for sign in (1.0, -1.0):  # reaching forwards, and over the shoulder
        posture = np.zeros_like(start)
        posture[:, 0] = azimuth if sign > 0 else azimuth - 180.0 * np.sign(azimuth)
        posture[:, 1], posture[:, 3], posture[:, 5] = 30.0 * sign, -90.0 * sign, 90.0 * sign
        seeds.append(np.clip(posture, lo, hi))
    for _ in range(random_seeds):
        seeds.append(0.5 * rng.uniform(lo, hi, size=start.shape) + 0.5 * start)
    best = np.full(start.shape[0], np.inf)
    chosen = start.copy()
    for seed in seeds:
        full = np.zeros((start.shape[0], N_JOINTS))
        full[:, :N_ACTIVE] = seed
        q, miss = solve_ik(target, full, limits, iterations=150)
        q = q[:, :N_ACTIVE]
        length = np.abs(q - start).sum(axis=1)
        better = (miss < IK_TOLERANCE) & (length < best)
        best[better] = length[better]
        chosen[better] = q[better]
    return chosen, np.isfinite(best)


def ik_oracle(episodes: int, tolerance: float) -> dict[str, float]:
    batch = BatchedPandaReach(episodes, seed=0, tolerance=tolerance)
    batch.reset()
    start = batch.q_deg[:, :N_ACTIVE]
    goal, found = nearest_solutions(batch.target_position, start, batch.params.limits)
    path = np.abs(goal - start).sum(axis=1)
    drawn = np.abs(batch.target_q_deg[:, :N_ACTIVE] - start).sum(axis=1)
    rows = np.arange(episodes)

    def towards_goal(batch: BatchedPandaReach) -> np.ndarray:
        error = goal - batch.q_deg[:, :N_ACTIVE]
        joint = np.abs(error).argmax(axis=1)
        return 2 * joint + (error[rows, joint] < 0)

    success, lengths = first_episodes(batch, towards_goal)
    return {
        "success_rate": float(success.mean()),
        "mean_steps_successful": float(lengths[success].mean()) if success.any() else 0.0,
        "ik_solution_found": float(found.mean()),
        "median_l1_to_nearest_solution_deg": float(np.median(path)),
        "median_l1_to_drawn_configuration_deg": float(np.median(drawn)),
    }


def dense_reward_oracle(
    episodes: int,
    tolerance: float,
    reference: float,
    progress: float,
    softness: float = 0.0,
    nearer: bool = False,
    progress_softness: float = 0.0,
) -> dict[str, float]:
    """Greedy on the dense reward's exact one-step values; ``nearer``: the reference
    potential to the nearer of the two postures (``nearer_posture_distance``) instead of
    the reference configuration; ``progress_softness``: the progress term's potential is
    ``flange_potential(d, progress_softness)``."""
    batch = BatchedPandaReach(episodes, seed=0, tolerance=tolerance)
    batch.reset()
    p = batch.params
    _, miss = reference_configuration(batch.target_position, p.limits)
    rule = "nearer" if nearer else "target"
    solved = solve_references(batch.target_position, rule, p.limits)

    def potential(q: np.ndarray) -> np.ndarray:
        return reference_potential(q, solved, rule, softness)

    def best_dense_reward(batch: BatchedPandaReach) -> np.ndarray:
        q, target = batch.q_deg, batch.target_position
        here = flange_potential(
            np.linalg.norm(forward_kinematics(np.radians(q))[0] - target, axis=1), progress_softness
        )
        before = potential(q[:, :N_ACTIVE])
        reward = np.empty((episodes, N_ACTIONS))
        for action, _, moved in one_step_moves(q, p):
            gained_deg = before - potential(moved[:, :N_ACTIVE])
            there = flange_potential(
                np.linalg.norm(forward_kinematics(np.radians(moved))[0] - target, axis=1),
                progress_softness,
            )
            reward[:, action] = reference * gained_deg / p.step_deg + progress * (here - there)
        return reward.argmax(axis=1)

    success, lengths = first_episodes(batch, best_dense_reward)
    return {
        "success_rate": float(success.mean()),
        "mean_steps_successful": float(lengths[success].mean()) if success.any() else 0.0,
        "reference_within_2mm": float((miss <= 0.002).mean()),
    }


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    results = {"nearest-IK joint-space oracle": ik_oracle(args.episodes, 0.05)}
    for reference, progress, softness in DENSE_WEIGHTS:
        name = (
            f"greedy on the dense reward (reference={reference:g}, progress={progress:g}"
            f"{f', softness={softness:g}' if softness else ''})"
        )
        results[name] = dense_reward_oracle(args.episodes, 0.05, reference, progress, softness)
    name = "greedy on the dense reward (reference=1, progress=50, softness=30, nearer posture)"
    results[name] = dense_reward_oracle(args.episodes, 0.05, 1.0, 50.0, 30.0, nearer=True)
    print(f"episodes: {args.episodes} (seeds 0..{args.episodes - 1}), random starts, 5 cm")
    for name, values in results.items():
        print(f"{name}: " + ", ".join(f"{k}={v:.4g}" for k, v in values.items()))
    print(f"wall time: {time.perf_counter() - start:.1f} s")
    return results


if __name__ == "__main__":
    main()
