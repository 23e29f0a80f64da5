"""Probe helpers: one-step moves of every action, the progress potential, and the one-step
distance oracle (the ceiling of a myopic policy).

    .venv/bin/python research/probes.py              # the recorded run: 1,000 episodes
    .venv/bin/python research/probes.py --episodes 20

Episodes as in ``bench/controller.py`` (``BatchedPandaReach(episodes, seed=0)``, sub-env
``k`` seeded ``k``), tolerance 5 cm.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.controller import controller_episodes  # noqa: E402
from ivspec.envs.panda import BatchedPandaReach  # noqa: E402
from ivspec.envs.panda.constants import N_ACTIONS  # noqa: E402
from ivspec.envs.panda.env import EnvParams  # noqa: E402
from ivspec.envs.panda.kinematics import forward_kinematics  # noqa: E402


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


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    results = one_step_oracle(args.episodes, 0.05)
    print(f"episodes: {args.episodes} (seeds 0..{args.episodes - 1}), random starts")
    print(
        "one-step distance oracle (exact kinematics), tolerance 5 cm: "
        + ", ".join(f"{k}={v:.4g}" for k, v in results.items())
    )
    print(f"wall time: {time.perf_counter() - start:.1f} s")
    return results


if __name__ == "__main__":
    main()
