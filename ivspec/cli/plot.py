"""``ivspec plot MODEL SPEC --property NAME --dims xi,xj -o map.png``: a verdict map.

Runs a measure check of one property and draws a 2-D slice of its region: sub-areas
proven safe green, proven unsafe red, undecided grey, counterexamples marked; the axes
are the spec's element names in raw units. ``--at name=value`` (raw units) fixes the
inputs not plotted (default: the centre of the region).
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from ivspec.cli import ExitCode
from ivspec.cli.common import (
    add_engine_flags,
    add_model_and_specs,
    check_output_path,
    load_model,
    load_specs,
    options_from_args,
    spec_files,
)
from ivspec.errors import Diagnostic, IvspecError
from ivspec.problem import Problem

PLOT_TIMEOUT_S = 20.0
"""Default engine time of a plot's measure run (``--timeout`` overrides)."""
PLOT_MAX_DEPTH = 16
"""Default finest sub-area of a plot (``--max-depth`` overrides): finer cells would be
smaller than a pixel on most slices, and cost time to draw."""


def _element(problem: Problem, text: str) -> int:
    names = problem.input_names
    if text in names:
        return names.index(text)
    if text.isdigit() and int(text) < len(names):
        return int(text)
    shown = ", ".join(names[:12]) + (", ..." if len(names) > 12 else "")
    raise IvspecError(
        Diagnostic(
            "E907",
            f"no input named {text!r} in property {problem.name!r}",
            help=f"inputs are {shown} (or their 0-based indices)",
        )
    )


def parse_dims(problem: Problem, text: str) -> tuple[int, int]:
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 2:
        raise IvspecError(
            Diagnostic(
                "E907", f"--dims needs two inputs, got {text!r}", help="write e.g. --dims x0,x1"
            )
        )
    dims = (_element(problem, parts[0]), _element(problem, parts[1]))
    if dims[0] == dims[1]:
        raise IvspecError(Diagnostic("E907", f"--dims names the same input twice: {text!r}"))
    return dims


def parse_at(problem: Problem, items: list[str], dims: tuple[int, int]) -> dict[int, float]:
    """``name=value`` in raw units -> {input index: network-unit value}."""
    at: dict[int, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise IvspecError(Diagnostic("E907", f"--at needs name=value, got {item!r}"))
        d = _element(problem, name.strip())
        if d in dims:
            raise IvspecError(Diagnostic("E907", f"--at fixes {name.strip()!r}, a plotted input"))
        try:
            raw = float(value)
        except ValueError:
            raise IvspecError(Diagnostic("E907", f"--at {name}: not a number: {value!r}")) from None
        if not math.isfinite(raw):
            raise IvspecError(Diagnostic("E907", f"--at {name}: not a finite number: {value!r}"))
        net = float(problem.input_scale[d] * raw + problem.input_offset[d])
        lo, hi = _range(problem, d)
        slack = 1e-9 * max(1.0, abs(lo), abs(hi))  # the raw -> network rounding
        if not lo - slack <= net <= hi + slack:
            raw_lo, raw_hi = sorted(
                float(problem.raw_inputs(_at(problem, d, v))[d]) for v in (lo, hi)
            )
            raise IvspecError(
                Diagnostic(
                    "E907",
                    f"--at {name.strip()}={value} lies outside property {problem.name!r}'s region",
                    help=f"{problem.input_names[d]} ranges over [{raw_lo:.6g}, {raw_hi:.6g}] there",
                )
            )
        at[d] = min(max(net, lo), hi)
    return at


def _range(problem: Problem, d: int) -> tuple[float, float]:
    """Network-unit range of input ``d`` over the property's region (all its cases)."""
    lo = min(float(np.min(case.lo[..., d])) for case in problem.cases)
    hi = max(float(np.max(case.hi[..., d])) for case in problem.cases)
    return lo, hi


def _at(problem: Problem, d: int, value: float) -> np.ndarray:
    x = np.zeros(problem.n_inputs)
    x[d] = value
    return x


def run(args: argparse.Namespace) -> ExitCode:
    from ivspec import api
    from ivspec.report.plot import check_image_path, plot_verdict_map

    fixed = {"mode": "measure", "estimate": 0}  # a map shows sub-areas, not an estimate
    if args.timeout is None:
        fixed["timeout"] = PLOT_TIMEOUT_S
    if args.max_depth is None:
        fixed["max_depth"] = PLOT_MAX_DEPTH
    options = options_from_args(args, **fixed)
    if args.output == "":
        check_output_path("--output", args.output)  # E906: an empty path
    check_image_path(args.output)  # before the run: a bad suffix or folder fails fast
    network = load_model(args.model)
    selection = load_specs(network, spec_files(args.specs), [args.property], None, args)
    if len(selection.problems) != 1:
        names = ", ".join(p.name for p in selection.problems)
        raise IvspecError(
            Diagnostic(
                "E907",
                f"--property {args.property!r} matches {len(selection.problems)} properties",
                help=f"name one of: {names}",
            )
        )
    problem = selection.problems[0]
    dims = parse_dims(problem, args.dims)
    at = parse_at(problem, args.at or [], dims)
    (result,) = api.iter_check(network, problem, options=options)
    try:
        shown = plot_verdict_map(result, dims, args.output, at=at)
    except OSError as exc:
        raise IvspecError(
            Diagnostic("E906", f"cannot write {args.output}: {exc.strerror or exc}")
        ) from None
    proven = int(np.count_nonzero(shown.proven))
    print(
        f"{args.output}: {result.name} {result.verdict.name}; slice shows "
        f"{proven} proven-unsafe and {len(shown.proven) - proven} undecided sub-areas, "
        f"{len(shown.points)} counterexamples",
        file=sys.stdout,
    )
    return ExitCode.OK


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "plot",
        help="draw a 2-D verdict map of one property's region",
        description="Draw a 2-D slice of a property's region coloured by sub-area verdict.",
    )
    add_model_and_specs(parser, ".ivs or .vnnlib file(s), or '-' (standard input)")
    parser.add_argument(
        "--property",
        "-p",
        required=True,
        metavar="NAME",
        help="the property to draw (a name or a glob matching one)",
    )
    parser.add_argument(
        "--dims",
        required=True,
        metavar="XI,XJ",
        help="the two inputs on the axes, by spec name (or index)",
    )
    parser.add_argument(
        "--at",
        action="append",
        metavar="NAME=VALUE",
        help="value of an input not plotted, raw units (repeatable; default: the region's centre)",
    )
    parser.add_argument(
        "--output",
        "-o",
        required=True,
        metavar="PATH",
        help="the image; its suffix gives the type (.png, .svg, .pdf, ...)",
    )
    add_engine_flags(parser, mode=False)
    parser.set_defaults(run=run, quiet=True)
