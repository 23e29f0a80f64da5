"""``ivspec lint SPEC...``: parse and check; exit 0 when clean (warnings printed), 3 on errors.

A ``.vnnlib`` file is checked as VNN-LIB (as every other command reads it), anything else
as ``.ivs``; ``-`` is standard input (``.ivs``, or VNN-LIB with ``--stdin-format vnnlib``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ivspec.cli import ExitCode, specs
from ivspec.errors import SpecError


def register(subparsers) -> None:
    parser = subparsers.add_parser("lint", help="check .ivs and .vnnlib files without a network")
    parser.add_argument(
        "specs",
        nargs="+",
        metavar="SPEC",
        help=".ivs or .vnnlib files to check ('-': standard input)",
    )
    specs.add_flags(parser)
    parser.set_defaults(run=run)


def lint_file(path: str | Path, args: argparse.Namespace | None = None) -> list[str]:
    """The rendered warnings of one spec file (or ``-``); a SpecError for its errors."""
    spec = specs.read(path, args or argparse.Namespace())
    if spec.vnnlib:
        specs.problems(spec, None, None)
        return []
    checked = specs.parse(spec)
    return [warning.render(checked.source) for warning in checked.warnings]


def run(args: argparse.Namespace) -> ExitCode:
    specs.once_stdin(args.specs)
    code = ExitCode.OK
    for path in args.specs:
        try:
            warnings = lint_file(path, args)
        except SpecError as exc:
            print(exc.render(), file=sys.stderr)
            code = ExitCode.BAD_INPUT
            continue
        for warning in warnings:
            print(warning, file=sys.stderr)
    return code
