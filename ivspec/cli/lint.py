"""``ivspec lint SPEC...``: parse and check; exit 0 when clean (warnings printed), 3 on errors.

A ``.vnnlib`` file is checked as VNN-LIB (as every other command reads it), anything else
as ``.ivs``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ivspec.cli import ExitCode
from ivspec.errors import SpecError


def register(subparsers) -> None:
    parser = subparsers.add_parser("lint", help="check .ivs and .vnnlib files without a network")
    parser.add_argument("specs", nargs="+", metavar="SPEC", help=".ivs or .vnnlib files to check")
    parser.set_defaults(run=run)


def lint_file(path: Path) -> list[str]:
    """The rendered warnings of one spec file; a SpecError for its errors."""
    from ivspec.spec import parse_spec, read_source

    if path.suffix.lower() == ".vnnlib":
        from ivspec.spec.vnnlib import parse_vnnlib

        text, file = read_source(path)
        try:
            parse_vnnlib(text, file, None, None)
        except SpecError as exc:
            exc.sources.setdefault(file, text)  # for the caret under the culprit
            raise
        return []
    spec = parse_spec(path)  # a command-line argument always names a file
    return [warning.render(spec.source) for warning in spec.warnings]


def run(args: argparse.Namespace) -> ExitCode:
    code = ExitCode.OK
    for path in args.specs:
        try:
            warnings = lint_file(Path(path))
        except SpecError as exc:
            print(exc.render(), file=sys.stderr)
            code = ExitCode.BAD_INPUT
            continue
        for warning in warnings:
            print(warning, file=sys.stderr)
    return code
