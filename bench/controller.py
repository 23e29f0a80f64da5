"""The directional controller: success rates at 5 cm and 2 cm, and the fine approach's precision.

    .venv/bin/python bench/controller.py              # the recorded run: 1,000 episodes
    .venv/bin/python bench/controller.py --episodes 20

Episode ``k`` is the first episode of ``PandaReachEnv(...).reset(seed=k)``: random start,
random target, 300 steps. The success rates come from the batched twin (sub-env ``k``
seeded ``k``, which follows the single env exactly); the fine approach runs on the single
env with ``tolerance=0.001``: the directional controller until the flange is within 2 cm,
then shrinking single-joint steps, all within the same 300-step limit. (The one-step
distance oracle, the ceiling of a myopic policy, is a probe: ``research/probes.py``.)
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from ivspec.envs.panda import BatchedPandaReach, PandaReachEnv, run_controller_episode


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
