"""Time per sub-area against network size, like the paper's scalability figure.

    .venv/bin/python bench/scaling.py                 # writes bench/scaling.png
    .venv/bin/python bench/scaling.py --subareas 20000 --write

Random 9-input, 12-output ReLU networks with 1 to 5 hidden layers of 64, and 2 of
256; each is bounded on a uniform grid of N sub-areas (one bound per sub-area, no
refinement) with both methods (10,000 sub-areas for symbolic, 500,000 for interval
by default). Time per sub-area = the report's ``time_s`` (engine
time: start-up and compilation excluded) / sub-areas.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.results import machine, replace_section  # noqa: E402
from ivspec.api import check  # noqa: E402
from ivspec.network import random_mlp  # noqa: E402
from ivspec.problem import AtomRef, Case, Or, Problem  # noqa: E402

SHAPES = [
    ("1x64", [64]),
    ("2x64", [64] * 2),
    ("3x64", [64] * 3),
    ("4x64", [64] * 4),
    ("5x64", [64] * 5),
    ("2x256", [256] * 2),
]


def problem(n_in: int = 9, n_out: int = 12) -> Problem:
    """The paper's form: y0 is below at least one other output, on [0, 1]^9."""
    coeffs = np.zeros((n_out - 1, n_out))
    coeffs[:, 0] = -1.0
    coeffs[np.arange(n_out - 1), np.arange(1, n_out)] = 1.0
    case = Case(
        np.zeros((1, n_in)),
        np.ones((1, n_in)),
        coeffs,
        np.zeros(n_out - 1),
        np.ones(n_out - 1, bool),
        Or(tuple(AtomRef(i) for i in range(n_out - 1))),
    )
    return Problem.unscaled("y0_not_max", (case,))


def measure(
    subareas: dict[str, int], jobs: int, methods: list[str]
) -> list[tuple[str, str, float, int]]:
    rows = []
    p = problem()
    for label, hidden in SHAPES:
        net = random_mlp([9, *hidden, 12], seed=0)
        for method in methods:
            r = check(
                net, p, method=method, uniform=subareas[method], jobs=jobs, timeout=600
            ).properties[0]
            per = r.time_s / max(1, r.subareas)
            rows.append((label, method, per, r.subareas))
            print(
                f"{label:6s} {method:9s} {r.subareas:8d} sub-areas {r.time_s:7.2f}s "
                f"{per * 1e6:9.2f} us/sub-area",
                flush=True,
            )
    return rows


def plot(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6))
    labels = [s[0] for s in SHAPES]
    for method in sorted({r[1] for r in rows}):
        ys = [next(r[2] for r in rows if r[0] == lab and r[1] == method) * 1e6 for lab in labels]
        ax.plot(labels, ys, marker="o", label=method)
    ax.set_yscale("log")
    ax.set_xlabel("hidden layers x width (9 inputs, 12 outputs)")
    ax.set_ylabel("engine time per sub-area (us)")
    ax.set_title("Bounding cost against network size")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def write(rows, subareas: dict[str, int], jobs: int, png: Path) -> None:

    lines = [
        "## Engine: time per sub-area against network size",
        "",
        f"Machine: {machine()}, shared with other jobs while measured. "
        f"Command: `python bench/scaling.py --subareas {subareas['symbolic']} "
        f"--interval-subareas {subareas['interval']} --jobs {jobs} --write`; "
        "a uniform grid on [0, 1]^9 (at most that many sub-areas), one bound each; "
        "engine time includes the counterexample search (a fixed ~0.1 s). "
        f"Plot: `{png.relative_to(REPO)}`.",
        "",
        "| network | method | sub-areas | us per sub-area |",
        "|---|---|---:|---:|",
    ]
    for label, method, per, n in rows:
        lines.append(f"| 9-{label}-12 | {method} | {n} | {per * 1e6:.2f} |")
    replace_section("engine-scaling", "\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subareas", type=int, default=10_000, help="N for symbolic")
    ap.add_argument("--interval-subareas", type=int, default=500_000, help="N for interval")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--method", choices=["symbolic", "interval"], action="append")
    ap.add_argument("--png", type=Path, default=REPO / "bench" / "scaling.png")
    ap.add_argument("--write", action="store_true", help="update bench/RESULTS.md")
    args = ap.parse_args(argv)
    sizes = {"symbolic": args.subareas, "interval": args.interval_subareas}
    rows = measure(sizes, args.jobs, args.method or ["interval", "symbolic"])
    plot(rows, args.png)
    if args.write:
        write(rows, sizes, args.jobs, args.png)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
