"""Panda env throughput: single Gymnasium env and the batched twin, steps per second.

    .venv/bin/python bench/env_throughput.py            # the recorded run
    .venv/bin/python bench/env_throughput.py --quick    # a smoke run (seconds)

Reports wall-clock and process-CPU rates (the machine is shared: CPU time is what this
process got) and the load average before and after. Random actions throughout, plus the
directional controller as the batched action source.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.results import machine  # noqa: E402
from ivspec.envs.panda import BatchedPandaReach, PandaReachEnv  # noqa: E402


def _rates(steps: int, wall: float, cpu: float) -> dict[str, float]:
    return {"steps": steps, "wall_steps_per_s": steps / wall, "cpu_steps_per_s": steps / cpu}


def bench_single(steps: int, seed: int = 0) -> dict[str, float]:
    env = PandaReachEnv()
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).integers(0, 12, steps).tolist()
    wall, cpu = time.perf_counter(), time.process_time()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return _rates(steps, time.perf_counter() - wall, time.process_time() - cpu)


def bench_batched(
    n_envs: int, calls: int, *, parallel: bool, controller: bool, seed: int = 0
) -> dict[str, float]:
    batch = BatchedPandaReach(n_envs, seed=seed, parallel=parallel)
    batch.reset()
    actions = np.random.default_rng(seed).integers(0, 12, (calls, n_envs))
    batch.step(actions[0])  # compile / load the kernel outside the timing
    wall, cpu = time.perf_counter(), time.process_time()
    for k in range(calls):
        batch.step(batch.controller_actions() if controller else actions[k])
    return _rates(calls * n_envs, time.perf_counter() - wall, time.process_time() - cpu)


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes, for a smoke test")
    parser.add_argument("--n-envs", type=int, default=4096)
    args = parser.parse_args(argv)
    single_steps, calls = (2_000, 5) if args.quick else (200_000, 250)
    n_envs = 64 if args.quick else args.n_envs
    load_before = os.getloadavg()
    bench_single(200)  # warm up
    results = {
        "single env, random actions": bench_single(single_steps),
        f"batched x{n_envs}, serial, random actions": bench_batched(
            n_envs, calls, parallel=False, controller=False
        ),
        f"batched x{n_envs}, serial, controller actions": bench_batched(
            n_envs, calls, parallel=False, controller=True
        ),
        f"batched x{n_envs}, parallel, random actions": bench_batched(
            n_envs, calls, parallel=True, controller=False
        ),
    }
    load_after = os.getloadavg()
    print(f"machine: {machine()}")
    print(f"load average (1, 5, 15 min) before: {load_before}, after: {load_after}")
    print("| run | steps | steps/s (wall) | steps/s (process CPU) |")
    print("|-----|------:|---------------:|----------------------:|")
    for name, r in results.items():
        print(
            f"| {name} | {r['steps']:,} | {r['wall_steps_per_s']:,.0f} "
            f"| {r['cpu_steps_per_s']:,.0f} |"
        )
    return results


if __name__ == "__main__":
    main()
