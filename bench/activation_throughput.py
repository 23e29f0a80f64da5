"""Throughput of the bounds on a Tanh network against the same network with ReLU.

One random 4-64-64-2 network (He-style weights, float32), its hidden activations Tanh or
ReLU, the atom ``y0 - y1``; random boxes a tenth of [-1, 1]^4 wide. ``Bounder.bound``
boxes/s with each method, best of ``--repeat`` runs, the two networks taking turns so both
see the same load of a shared machine. ReLU keeps the engine's fast paths (float32 interval
kernels, the exact one-sided relaxation); Tanh takes the float64 interval steps and the
two-sided relaxation of ``ivspec.engine.activations`` (docs/soundness.md §9).

    .venv/bin/python bench/activation_throughput.py --write
    .venv/bin/python bench/activation_throughput.py --boxes 4096 --repeat 1   # smoke test
"""

from __future__ import annotations

import argparse
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.results import machine, replace_section  # noqa: E402
from ivspec.engine.bounds import Bounder  # noqa: E402
from ivspec.network import random_mlp  # noqa: E402
from ivspec.network.network import RELU, Activation  # noqa: E402

SIZES = (4, 64, 64, 2)
NETWORKS = (("ReLU", RELU), ("Tanh", Activation("tanh")))
METHODS = ("interval", "symbolic")


def boxes(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-1.0, 0.8, (n, SIZES[0]))
    return lo, lo + 0.2


def rates(n_interval: int, n_symbolic: int, repeat: int, jobs: int) -> dict:
    """{(network, method): (boxes/s, unstable share)}, the networks alternating per run."""
    counts = {"interval": n_interval, "symbolic": n_symbolic}
    data = {m: boxes(counts[m]) for m in METHODS}
    bounders = {}
    for name, act in NETWORKS:
        net = random_mlp(list(SIZES), seed=0, activation=act)
        for method in METHODS:
            b = Bounder(net, np.array([[1.0, -1.0]]), np.zeros(1), method, jobs=jobs)
            lo, hi = data[method]
            b.bound(lo[:64], hi[:64])  # load the kernels
            bounders[name, method] = b
    best = dict.fromkeys(bounders, np.inf)
    for _ in range(repeat):
        for method in METHODS:
            lo, hi = data[method]
            for name, _ in NETWORKS:
                t = time.perf_counter()
                bounders[name, method].bound(lo, hi)
                best[name, method] = min(best[name, method], time.perf_counter() - t)
    for b in bounders.values():
        b.close()
    return {key: counts[key[1]] / seconds for key, seconds in best.items()}


def table(found: dict) -> str:
    lines = ["| method | ReLU boxes/s | Tanh boxes/s | Tanh / ReLU |", "|---|---:|---:|---:|"]
    for method in METHODS:
        relu, tanh = found["ReLU", method], found["Tanh", method]
        lines.append(f"| `{method}` | {relu:,.0f} | {tanh:,.0f} | {tanh / relu:.2f}x |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--boxes", type=int, default=262_144, help="boxes, interval method")
    parser.add_argument("--symbolic-boxes", type=int, default=16_384, help="boxes, symbolic method")
    parser.add_argument("--repeat", type=int, default=3, help="runs per network, best kept")
    parser.add_argument("--jobs", type=int, default=1, help="Bounder threads")
    parser.add_argument("--write", action="store_true", help="record in bench/RESULTS.md")
    args = parser.parse_args(argv)
    n_symbolic = min(args.symbolic_boxes, args.boxes)
    found = rates(args.boxes, n_symbolic, args.repeat, args.jobs)
    text = table(found)
    print(text)
    if args.write:
        import os

        when = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        command = "python bench/activation_throughput.py " + " ".join(
            argv if argv is not None else sys.argv[1:]
        )
        body = (
            "## Engine: bound throughput, Tanh against ReLU\n\n"
            f"Machine: {machine()}; {when}; load average {load:.2f} after the run. "
            f"Command: `{command.strip()}`. One random {'-'.join(map(str, SIZES))} float32 "
            f"network (seed 0), hidden activations ReLU or Tanh, the atom `y0 - y1`; "
            f"{args.boxes:,} (interval) and {n_symbolic:,} (symbolic) random boxes a tenth "
            f"of [-1, 1]^4 wide; jobs={args.jobs}; best of {args.repeat} runs, the two "
            "networks alternating. ReLU takes the float32 interval kernels and the exact "
            "one-sided relaxation; Tanh the float64 interval steps through its image and "
            "the two-sided relaxation (chord and tangents, intercepts bounded rigorously, "
            "onnxruntime's measured error), docs/soundness.md §9.\n\n" + text + "\n"
        )
        replace_section("activation-throughput", body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
