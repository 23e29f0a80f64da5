"""Shield lookup latency against the number of unsafe sub-areas, beside a linear scan.

    .venv/bin/python bench/shield_latency.py            # 10^2 .. 10^6 sub-areas
    .venv/bin/python bench/shield_latency.py --small    # smoke run: 10^2 .. 10^3

The sub-areas are 9-D boxes shaped like bisection leaves: the unit cube bisected at
random leaves along random dimensions until there are N of them (the generator the
index tests use, ``tests/shield/helpers.py``), each labelled with one of 12 actions (so
every query point lies in some forbidden sub-area, the worst case for the scan). For
each N it times one-observation ``Shield.allowed()`` calls on random points and on
points with three coordinates on the dyadic faces of the leaves (where the tree must
follow both sides of a split), and the same answers by a linear scan over every box:
compiled (numba, the paper's search at its best) and numpy. The answers are checked to
agree. Results go to a markdown file with the machine's name.
"""

from __future__ import annotations

import argparse
import functools
import os
import platform
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.results import machine  # noqa: E402
from ivspec.shield import Shield, reference  # noqa: E402
from tests.shield.helpers import bisect_leaves  # noqa: E402

D = 9
ACTIONS = 12


def make_shield(lo: np.ndarray, hi: np.ndarray, rng: np.random.Generator) -> Shield:
    """12 properties, each forbidding one action on the whole cube; leaves spread among them."""
    return Shield.from_arrays(
        n_actions=ACTIONS,
        property_names=[f"p{k}" for k in range(ACTIONS)],
        property_actions=list(range(ACTIONS)),
        unsafe_lo=lo,
        unsafe_hi=hi,
        unsafe_property=rng.integers(0, ACTIONS, lo.shape[0]),
        region_lo=np.zeros((ACTIONS, D)),
        region_hi=np.ones((ACTIONS, D)),
        region_property=np.arange(ACTIONS),
    )


def per_call_us(fn, points: np.ndarray, repeats: int, chunk: int = 25) -> float:
    """Median over chunks of ``chunk`` calls (one per point, ``repeats`` passes) of the mean
    time per call: robust to the pre-emptions of a shared machine."""
    chunk = max(1, min(chunk, len(points)))
    times = []
    for _ in range(repeats):
        for at in range(0, len(points) - chunk + 1, chunk):
            part = points[at : at + chunk]
            start = time.perf_counter()
            for x in part:
                fn(x)
            times.append((time.perf_counter() - start) / chunk)
    return float(np.median(times)) * 1e6


def run(sizes: list[int], queries: int, repeats: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    make_shield(*bisect_leaves(4, D, rng), rng).allowed(np.zeros(D))  # load the compiled kernels
    rows = []
    for n in sizes:
        lo, hi = bisect_leaves(n, D, rng)
        start, cpu = time.perf_counter(), time.process_time()
        shield = make_shield(lo, hi, rng)
        build_s, build_cpu_s = time.perf_counter() - start, time.process_time() - cpu
        index = shield._unsafe
        uniform = rng.random((queries, D))
        faces = uniform.copy()
        snap = rng.integers(0, D, (queries, 3))
        rows_idx = np.arange(queries)[:, None]
        faces[rows_idx, snap] = np.round(faces[rows_idx, snap] * 8) / 8
        shield.allowed(uniform[0])  # warm (numba cache load)
        index.hits_linear(uniform[0])
        # the answers agree: the tree against the compiled scan on (a share of) the timed
        # points, half of them on faces, and against the numpy scan on a few
        count = max(50, min(queries, 40_000_000 // n))
        both = np.vstack([uniform[:count], faces[:count]])
        tree = shield.allowed(both)
        linear = np.array([~index.hits_linear(x) for x in both])
        few = max(4, min(len(both), 2_000_000 // n))
        scan = ~reference.hits(index.lo, index.hi, index.labels, ACTIONS, both[:few])
        if not (np.array_equal(tree, linear) and np.array_equal(tree[:few], scan)):
            raise SystemExit(f"disagreement at n={n}: the index is wrong")
        lin_points = uniform[: max(20, min(queries, 20_000_000 // n))]
        np_points = uniform[: max(3, min(queries, 200_000 // n))]
        row = {
            "n": n,
            "stored": index.stats["stored"],
            "build_s": build_s,
            "build_cpu_s": build_cpu_s,
            "tree_us": per_call_us(shield.allowed, uniform, repeats),
            "face_us": per_call_us(shield.allowed, faces, repeats),
            "linear_us": per_call_us(index.hits_linear, lin_points, repeats),
            "numpy_us": per_call_us(
                functools.partial(reference.hits, index.lo, index.hi, index.labels, ACTIONS),
                np_points,
                1,
            ),
        }
        row["checked"] = len(both)
        rows.append(row)
        print(
            f"n={n:>8}  allowed {row['tree_us']:7.2f} us (faces {row['face_us']:7.2f})  "
            f"linear {row['linear_us']:10.1f} us  numpy {row['numpy_us']:10.1f} us  "
            f"build {build_s:6.2f} s",
            file=sys.stderr,
        )
    return rows


def render(rows: list[dict], args: argparse.Namespace, load: tuple[str, str]) -> str:
    lines = [
        "## Shield lookup latency (`bench/shield_latency.py`)",
        "",
        f"Command: `.venv/bin/python bench/shield_latency.py{' --small' if args.small else ''}"
        f" --queries {args.queries} --seed {args.seed}`  ",
        f"Machine: {machine()}; Python {platform.python_version()}, numpy {np.__version__}, "
        f"numba {numba.__version__}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.  ",
        f"Load average {load[0]} before, {load[1]} after (2 cores; other work shares them)"
        ": each time is the median, over chunks of 25 "
        f"calls in {args.repeats} passes, of the mean time per call.",
        "",
        "One call = one observation, `Shield.allowed(obs)` (validation, k-d tree descent, leaf "
        "scan, mask), against a linear scan over every sub-area: compiled (numba, "
        "`BoxIndex.hits_linear`) and numpy (`reference.hits`). Sub-areas: random bisection "
        "leaves of [0, 1]^9, all forbidden for some action. *faces*: three coordinates of "
        "each point on a dyadic face (multiples of 1/8), where the tree follows both sides "
        "of a split. *checked*: points (half on faces) where `allowed()` was compared with the "
        "compiled scan, and found equal; the first few also with the numpy scan.",
        "",
        "| sub-areas | stored in leaves | build s (CPU s) | allowed() µs | allowed() µs, faces "
        "| linear scan µs (numba) | linear scan µs (numpy) | linear / allowed | checked |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['n']:,} | {r['stored']:,} | {r['build_s']:.2f} ({r['build_cpu_s']:.2f}) | "
            f"{r['tree_us']:.2f} | "
            f"{r['face_us']:.2f} | {r['linear_us']:,.1f} | {r['numpy_us']:,.1f} | "
            f"{r['linear_us'] / r['tree_us']:,.0f}× | {r['checked']:,} |"
        )
    big = rows[-1]
    verdict = "meets" if big["tree_us"] < 10 else "misses"
    lines += [
        "",
        f"At {big['n']:,} sub-areas `allowed()` takes {big['tree_us']:.2f} µs per "
        f"call: it {verdict} the 10 µs target.",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--small", action="store_true", help="smoke run: 10^2 and 10^3")
    parser.add_argument("--queries", type=int, default=2000, help="points timed per size")
    parser.add_argument("--repeats", type=int, default=3, help="passes; the best is kept")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("results_shield.md"))
    args = parser.parse_args(argv)
    sizes = [10**2, 10**3] if args.small else [10**k for k in range(2, 7)]
    before = f"{os.getloadavg()[0]:.1f}"
    rows = run(sizes, args.queries, args.repeats, args.seed)
    after = f"{os.getloadavg()[0]:.1f}"
    args.out.write_text(render(rows, args, (before, after)), encoding="utf-8")
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
