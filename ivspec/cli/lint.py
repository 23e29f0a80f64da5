"""``ivspec lint SPEC...``: parse and check; exit 0 when clean (warnings printed), 3 on errors."""

from __future__ import annotations

import argparse
import sys

from ivspec.cli import ExitCode
from ivspec.errors import SpecError


def register(subparsers) -> None:
    parser = subparsers.add_parser("lint", help="check .ivs files without a network")
    parser.add_argument("specs", nargs="+", metavar="SPEC", help=".ivs files to check")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> ExitCode:
    from ivspec.spec import parse_spec

    code = ExitCode.OK
    for path in args.specs:
        try:
            spec = parse_spec(_as_path(path))
        except SpecError as exc:
            print(exc.render(), file=sys.stderr)
            code = ExitCode.BAD_INPUT
            continue
        for warning in spec.warnings:
            print(warning.render(spec.source), file=sys.stderr)
    return code


def _as_path(path: str):
    from pathlib import Path

    return Path(path)  # a command-line argument always names a file
