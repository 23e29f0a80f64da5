"""``ivspec evaluate MODEL.onnx``: greedy episodes of a Panda policy, and how they went.

Success rate, mean steps, final distance and limit violations over random starts and
targets; ``--fine-approach`` lets the directional controller finish episodes that reach
2 cm (use it with a tolerance under 2 cm, e.g. ``--tolerance 0.001``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ivspec.cli import ExitCode
from ivspec.cli.argtypes import non_negative_int, positive_int
from ivspec.cli.episodes import metres, percent
from ivspec.cli.progress import choose_style


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "evaluate",
        help="run a Panda policy greedily and report its success rate",
        description="Run an ONNX Panda policy (9 inputs, 12 action values) greedily on "
        "ivspec/PandaReach-v0 from random starts to random targets.",
    )
    parser.add_argument("model", metavar="MODEL.onnx", help="the policy")
    parser.add_argument(
        "--episodes", type=positive_int, default=1000, metavar="N", help="episodes (default 1000)"
    )
    parser.add_argument(
        "--tolerance",
        type=metres,
        default=0.05,
        metavar="M",
        help="success radius in metres (default 0.05)",
    )
    parser.add_argument(
        "--seed",
        type=non_negative_int,
        default=0,
        help="episode i starts from reset(seed=SEED+i) (default 0)",
    )
    parser.add_argument(
        "--fine-approach",
        action="store_true",
        help="let the controller's fine approach finish episodes within 2 cm",
    )
    parser.add_argument(
        "--max-steps",
        type=positive_int,
        default=300,
        metavar="N",
        help="episode time limit in steps (default 300)",
    )
    parser.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress display")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> ExitCode:
    from ivspec.cli.common import check_model_path, check_output_path

    check_model_path(args.model, missing=False)  # by stat: a pipe or a device is refused
    if args.json is not None:
        check_output_path("--json", args.json)  # before the episodes, not after
    from ivspec.train.evaluate import FINE_GOAL, FINE_RADIUS, evaluate

    style = choose_style(sys.stderr, args.quiet)

    def progress(done: int, total: int) -> None:
        if style == "tty" and (done % 10 == 0 or done == total):
            sys.stderr.write(f"\repisode {done:,}/{total:,}")
            sys.stderr.flush()

    result = evaluate(
        args.model,
        args.episodes,
        args.tolerance,
        args.seed,
        args.fine_approach,
        max_steps=args.max_steps,
        progress=progress,
    )
    if style == "tty":
        sys.stderr.write("\n")
    fine = "with" if result.fine_approach else "without"
    print(
        f"{args.model}: {result.episodes:,} greedy episodes, tolerance {result.tolerance:g} m, "
        f"{fine} the fine approach"
    )
    print(f"  success rate      {percent(result.success_rate)}")
    print(f"  mean steps        {result.mean_steps:.1f}")
    print(
        f"  final distance    mean {1000 * result.mean_final_distance:.1f} mm, "
        f"median {1000 * result.median_final_distance:.1f} mm"
    )
    print(
        f"  limit violations  {result.limit_violations:,} steps, in "
        f"{percent(result.episodes_with_violation)} of episodes"
    )
    within = f"within {100 * FINE_RADIUS:g} cm".ljust(18)
    line = f"  {within}{percent(result.reached_fine)} of episodes"
    if result.fine_approach and not math.isnan(result.fine_precision):
        line += f", {percent(result.fine_precision)} of them end within {1000 * FINE_GOAL:g} mm"
    print(line)
    if args.json:
        summary = {
            "model": str(args.model),
            "episodes": result.episodes,
            "tolerance": result.tolerance,
            "seed": args.seed,
            "fine_approach": result.fine_approach,
            "success_rate": result.success_rate,
            "mean_steps": result.mean_steps,
            "mean_final_distance": result.mean_final_distance,
            "median_final_distance": result.median_final_distance,
            "limit_violations": result.limit_violations,
            "episodes_with_violation": result.episodes_with_violation,
            "reached_fine": result.reached_fine,
            "fine_precision": None if math.isnan(result.fine_precision) else result.fine_precision,
        }
        Path(args.json).write_text(json.dumps(summary, indent=2) + "\n")
    return ExitCode.OK
