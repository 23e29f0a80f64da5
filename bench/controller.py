"""The directional controller: success rates at 5 cm and 2 cm, and the fine approach's precision.

    .venv/bin/python bench/controller.py              # the recorded run: 1,000 episodes
    .venv/bin/python bench/controller.py --episodes 20

Episode ``k`` is the first episode of ``PandaReachEnv(...).reset(seed=k)``: random start,
random target, 300 steps. The success rates come from the batched twin (sub-env ``k``
seeded ``k``, which follows the single env exactly); the fine approach runs on the single
env with ``tolerance=0.001``: the directional controller until the flange is within 2 cm,
then shrinking single-joint steps, all within the same 300-step limit. Beside them, a
one-step distance oracle: the ceiling of a myopic policy (see docs/training.md).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Iterator

import numpy as np

from ivspec.envs.panda import BatchedPandaReach, PandaReachEnv, run_controller_episode
from ivspec.envs.panda.constants import N_ACTIONS
from ivspec.envs.panda.env import EnvParams
from ivspec.envs.panda.kinematics import forward_kinematics


def first_episodes(
    batch: BatchedPandaReach, choose: Callable[[BatchedPandaReach], np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Run every sub-env's current episode to its end with ``choose(batch)`` as the actions;
    (success, lengths) per sub-env."""
    n = batch.n_envs
    done = np.zeros(n, dtype=bool)
    success = np.zeros(n, dtype=bool)
    lengths = np.zeros(n, dtype=np.int64)
    while not done.all():
        _, _, terminated, truncated, info = batch.step(choose(batch).astype(np.int64))
        ended = (terminated | truncated) & ~done
        success[ended] = info.is_success[ended]
        lengths[ended] = info.episode_steps[ended]
        done |= ended
    return success, lengths


def one_step_moves(
    q: np.ndarray, params: EnvParams
) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """For each action: (action, blocked, moved): ``q`` (n, 7) degrees after one step of it,
    clipped to the limits, and where the step would have passed a limit."""
    for action in range(N_ACTIONS):
        joint = action // 2
        raw = q[:, joint] + (params.step_deg if action % 2 == 0 else -params.step_deg)
        moved = q.copy()
        moved[:, joint] = np.clip(raw, params.lo[joint], params.hi[joint])
        yield action, (raw < params.lo[joint]) | (raw > params.hi[joint]), moved


def flange_potential(distance_m: np.ndarray, softness: float = 0.0) -> np.ndarray:
    """The progress term's potential of a flange-target distance ``d`` (metres): ``d``
    itself, or with ``softness`` c > 0 the smooth ``sqrt(d^2 + c^2) - c`` (``d - c`` far
    from the target, ``d^2 / 2c`` near it), whose gradient turns smoothly through 0 at
    the target instead of being a unit vector that flips direction across it."""
    d = np.asarray(distance_m, dtype=np.float64)
    if softness > 0:
        return np.hypot(d, softness) - softness
    return d


def controller_episodes(episodes: int, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Directional controller alone, first episode of each sub-env: (success, lengths)."""
    batch = BatchedPandaReach(episodes, seed=0, tolerance=tolerance)
    batch.reset()
    return first_episodes(batch, BatchedPandaReach.controller_actions)


def success_rate(episodes: int, tolerance: float) -> dict[str, float]:
    success, lengths = controller_episodes(episodes, tolerance)
    return {
        "success_rate": float(success.mean()),
        "mean_steps_successful": float(lengths[success].mean()) if success.any() else 0.0,
    }


def one_step_oracle(episodes: int, tolerance: float) -> dict[str, float]:
    """A reference, not a policy the network can copy: the action whose next flange position
    is closest to the target (exact kinematics), on the same episodes. It is the best a
    myopic policy can do; its failures show where reaching needs more than one step of
    foresight. ``either_oracle_or_controller`` counts episodes won by this or by the
    directional controller."""
    batch = BatchedPandaReach(episodes, seed=0, tolerance=tolerance)
    batch.reset()
    done = np.zeros(episodes, dtype=bool)
    success = np.zeros(episodes, dtype=bool)
    stuck = np.zeros(episodes, dtype=bool)  # no action came closer, before the episode ended
    while not done.all():
        q, target = batch.q_deg, batch.target_position
        here = np.linalg.norm(forward_kinematics(np.radians(q))[0] - target, axis=1)
        after = np.empty((episodes, N_ACTIONS))
        for action, _, moved in one_step_moves(q, batch.params):
            after[:, action] = np.linalg.norm(
                forward_kinematics(np.radians(moved))[0] - target, axis=1
            )
        stuck |= (after.min(axis=1) >= here) & ~done
        _, _, terminated, truncated, info = batch.step(after.argmin(axis=1))
        ended = (terminated | truncated) & ~done
        success[ended] = info.is_success[ended]
        done |= ended
    won, _ = controller_episodes(episodes, tolerance)
    return {
        "success_rate": float(success.mean()),
        "failed_at_a_local_minimum": float((stuck & ~success).mean()),
        "either_oracle_or_controller": float((success | won).mean()),
    }


def fine_precision(episodes: int) -> dict[str, float]:
    env = PandaReachEnv(tolerance=0.001)
    results = [run_controller_episode(env, seed=k, fine=True) for k in range(episodes)]
    fine = [r for r in results if r.reached_fine]
    dist = np.array([r.final_distance for r in fine])
    return {
        "reached_2cm": len(fine) / episodes,
        "within_1mm_of_those": float((dist <= 0.001).mean()) if fine else 0.0,
        "median_final_distance_m": float(np.median(dist)) if fine else float("nan"),
        "p95_final_distance_m": float(np.percentile(dist, 95)) if fine else float("nan"),
        "median_fine_steps": float(np.median([r.fine_steps for r in fine])) if fine else 0.0,
        "failures_at_time_limit": sum(r.final_distance > 0.001 and r.steps >= 300 for r in fine),
    }


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    results = {
        "directional, tolerance 5 cm": success_rate(args.episodes, 0.05),
        "directional, tolerance 2 cm": success_rate(args.episodes, 0.02),
        "directional + fine approach, tolerance 1 mm": fine_precision(args.episodes),
        "one-step distance oracle (exact kinematics), tolerance 5 cm": one_step_oracle(
            args.episodes, 0.05
        ),
    }
    print(f"episodes: {args.episodes} (seeds 0..{args.episodes - 1}), random starts")
    for name, values in results.items():
        shown = ", ".join(
            f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in values.items()
        )
        print(f"{name}: {shown}")
    print(f"wall time: {time.perf_counter() - start:.1f} s")
    return results


if __name__ == "__main__":
    main()
