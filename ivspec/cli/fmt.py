"""``ivspec fmt SPEC [--check]``: print the canonical form (comments kept).

With ``--check`` nothing is printed on success; exit 1 if the file is not canonical.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ivspec.cli import ExitCode


def register(subparsers) -> None:
    parser = subparsers.add_parser("fmt", help="print a .ivs file in canonical form")
    parser.add_argument("spec", metavar="SPEC", help="the .ivs file")
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if the file is not already canonical")  # fmt: skip
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> ExitCode:
    from ivspec.spec import read_source
    from ivspec.spec.format import format_spec
    from ivspec.spec.parser import parse_ast

    text, file = read_source(Path(args.spec))
    canonical = format_spec(parse_ast(text, file), text)
    if args.check:
        if canonical != text:
            print(f"{file}: not in canonical form (run 'ivspec fmt {file}')", file=sys.stderr)
            return ExitCode.VIOLATED
        return ExitCode.OK
    sys.stdout.write(canonical)
    return ExitCode.OK
