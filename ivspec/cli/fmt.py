"""``ivspec fmt SPEC [--check]``: print the canonical form (comments kept).

With ``--check`` nothing is printed on success; exit 1 if the file is not canonical.
``-`` reads the spec from standard input. fmt formats ``.ivs`` only: a ``.vnnlib`` file
is refused (E902, exit 3).
"""

from __future__ import annotations

import argparse
import sys

from ivspec.cli import ExitCode, specs
from ivspec.errors import Diagnostic, IvspecError


def register(subparsers) -> None:
    parser = subparsers.add_parser("fmt", help="print a .ivs file in canonical form")
    parser.add_argument("spec", metavar="SPEC", help="the .ivs file ('-': standard input)")
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if the file is not already canonical")  # fmt: skip
    specs.add_flags(parser, stdin_format=False)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> ExitCode:
    from ivspec.lang.format import format_spec
    from ivspec.lang.parser import parse_ast

    if specs.is_vnnlib(args.spec):
        raise IvspecError(
            Diagnostic(
                "E902",
                f"fmt formats .ivs files only, and {args.spec} is VNN-LIB",
                help=f"'ivspec lint {args.spec}' checks it; 'ivspec export' writes VNN-LIB",
            )
        )
    spec = specs.read(args.spec, args)
    canonical = format_spec(parse_ast(spec.text, spec.name), spec.text)
    if args.check:
        if canonical != spec.text:
            print(
                f"{spec.name}: not in canonical form (run 'ivspec fmt {args.spec}')",
                file=sys.stderr,
            )
            return ExitCode.VIOLATED
        return ExitCode.OK
    sys.stdout.write(canonical)
    return ExitCode.OK
