"""Throughput of the interval bound: boxes per second, ivspec's sound float32 path against a
plain float64 numpy interval (no rounding care) over the same boxes, in chunks of 65,536;
and the whole engine in the paper's uniform mode (``ivspec.check(..., uniform=N)``), as
sub-areas per second of the report's ``time_s``.

    .venv/bin/python bench/bounds_throughput.py --write    # 2**20 boxes, 9-64-64-12, jobs=2
    .venv/bin/python bench/bounds_throughput.py --boxes 20000 --repeat 1   # smoke test

The network is the paper's size (9 inputs, two hidden layers of 64, 12 outputs), random;
the 12 atoms are y_j - y_0 (j = 1..11) and y_0. The boxes split [0, 1]^9 uniformly.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.results import machine, replace_section  # noqa: E402
from bench.scaling import problem  # noqa: E402
from ivspec.api import check  # noqa: E402
from ivspec.engine.bounds import Bounder  # noqa: E402
from ivspec.network import random_mlp  # noqa: E402

BASELINE_CHUNK = 65_536


def uniform_boxes(n: int, n_in: int) -> tuple[np.ndarray, np.ndarray]:
    """At least ``n`` equal boxes splitting [0, 1]^n_in (first ``n`` of a regular grid)."""
    splits = [1] * n_in
    i = 0
    while np.prod(splits) < n:
        splits[i % n_in] *= 2
        i += 1
    grids = np.meshgrid(*[np.arange(s) for s in splits], indexing="ij")
    idx = np.stack([g.reshape(-1)[:n] for g in grids], axis=1).astype(np.float64)
    size = 1.0 / np.asarray(splits, dtype=np.float64)
    return idx * size, (idx + 1.0) * size


def baseline(net, coeffs, consts, lo, hi):
    """Plain float64 interval arithmetic, atoms folded, no rounding accounted for."""
    weights = [layer.weight for layer in net.layers]
    biases = [layer.bias for layer in net.layers]
    weights[-1] = coeffs @ weights[-1]
    biases[-1] = coeffs @ biases[-1] + consts
    lower = np.empty((lo.shape[0], coeffs.shape[0]))
    upper = np.empty_like(lower)
    for s in range(0, lo.shape[0], BASELINE_CHUNK):
        c = (lo[s : s + BASELINE_CHUNK] + hi[s : s + BASELINE_CHUNK]) * 0.5
        r = (hi[s : s + BASELINE_CHUNK] - lo[s : s + BASELINE_CHUNK]) * 0.5
        for k, (w, b) in enumerate(zip(weights, biases, strict=False)):
            cz = c @ w.T + b
            rz = r @ np.abs(w).T
            if k == len(weights) - 1:
                lower[s : s + BASELINE_CHUNK] = cz - rz
                upper[s : s + BASELINE_CHUNK] = cz + rz
            else:
                lz = np.maximum(cz - rz, 0.0)
                uz = np.maximum(cz + rz, 0.0)
                c, r = (lz + uz) * 0.5, (uz - lz) * 0.5
    return lower, upper


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--boxes", type=int, default=2**20)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    parser.add_argument("--sizes", default="9,64,64,12")
    parser.add_argument("--write", action="store_true", help="update bench/RESULTS.md")
    args = parser.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    net = random_mlp(sizes, seed=0)
    m = sizes[-1]
    coeffs = np.zeros((m, m))
    coeffs[:, 0] = -1.0
    coeffs[np.arange(1, m), np.arange(1, m)] = 1.0
    coeffs[0, 0] = 1.0
    consts = np.zeros(m)
    lo, hi = uniform_boxes(args.boxes, sizes[0])
    bounder = Bounder(net, coeffs, consts, method="interval", jobs=args.jobs)
    bounder.bound(lo[:100], hi[:100])  # compile / load the cached kernels
    ours, base = [], []
    for _ in range(args.repeat):
        t = time.perf_counter()
        result = bounder.bound(lo, hi)
        ours.append(time.perf_counter() - t)
        t = time.perf_counter()
        b_lo, b_hi = baseline(net, coeffs, consts, lo, hi)
        base.append(time.perf_counter() - t)
    n = lo.shape[0]
    ok = bool(np.all(result.lower <= b_lo + 1e-9) and np.all(result.upper >= b_hi - 1e-9))
    gap_ratio = float(np.median((result.upper - result.lower) / (b_hi - b_lo)))
    print(f"network {args.sizes}, {m} atoms, {n} boxes, jobs={args.jobs}, best of {args.repeat}")
    print(f"ivspec interval (sound, float32): {n / min(ours):,.0f} boxes/s")
    print(f"plain float64 numpy baseline:     {n / min(base):,.0f} boxes/s")
    print(
        f"ratio: {min(base) / min(ours):.2f}x; sound bounds contain the baseline's: {ok};"
        f" median width ratio {gap_ratio:.6f}"
    )
    # The whole engine, uniform mode: grid, bounds, Kleene evaluation, bookkeeping.
    spec = problem(sizes[0], sizes[-1])
    check(net, spec, method="interval", uniform=1000, jobs=args.jobs)  # warm up the kernels
    runs = [
        check(net, spec, method="interval", uniform=n, jobs=args.jobs, timeout=600).properties[0]
        for _ in range(args.repeat)
    ]
    best = min(runs, key=lambda r: r.time_s)
    engine_rate = best.subareas / best.time_s
    print(
        f"engine, uniform mode: {best.subareas:,} sub-areas in {best.time_s:.2f}s of time_s = "
        f"{engine_rate:,.0f} sub-areas/s ({engine_rate * min(base) / n:.2f}x the baseline)"
    )
    load = os.getloadavg()
    print(f"load average: {load}")
    if args.write:
        replace_section(
            "engine-throughput",
            "\n".join(
                [
                    "## Engine: bound throughput",
                    "",
                    f"Machine: {machine()}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
                    f"load average {load[0]:.2f} after the run. Command: `python "
                    f"bench/bounds_throughput.py --boxes {args.boxes} --jobs {args.jobs} --write`. "
                    f"Network {args.sizes} (random), {m} atoms, {n:,} equal boxes of [0, 1]^9, "
                    f"best of {args.repeat}.",
                    "",
                    "| what | sub-areas/s | against the baseline |",
                    "|---|---:|---:|",
                    f"| plain float64 numpy interval, chunks of {BASELINE_CHUNK:,} (baseline, not "
                    f"sound) | {n / min(base):,.0f} | 1.00x |",
                    "| ivspec interval bounds alone (sound, float32 GEMMs) | "
                    f"{n / min(ours):,.0f} | {min(base) / min(ours):.2f}x |",
                    f"| ivspec engine, `uniform={best.subareas}` (the report's `time_s`) | "
                    f"{engine_rate:,.0f} | {engine_rate * min(base) / n:.2f}x |",
                ]
            ),
        )


if __name__ == "__main__":
    main()
