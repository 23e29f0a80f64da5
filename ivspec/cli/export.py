"""``ivspec export SPEC --vnnlib OUTDIR``: one .vnnlib file (the unsafe region) per property."""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from ivspec.cli import ExitCode, specs
from ivspec.errors import Diagnostic, IvspecError


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "export",
        help="write properties as VNN-LIB files",
        description="Write one VNN-LIB file per property of SPEC into OUTDIR: its unsafe "
        "region, for cross-checking with other verifiers.",
    )
    parser.add_argument(
        "spec", metavar="SPEC", help="an .ivs or .vnnlib file, or '-' (standard input)"
    )
    parser.add_argument(
        "--vnnlib",
        metavar="OUTDIR",
        required=True,
        help="folder for the .vnnlib files (created if missing)",
    )
    parser.add_argument(
        "--model",
        metavar="MODEL",
        help="an .onnx file whose sizes the spec is lowered for (optional)",
    )
    specs.add_flags(parser)
    parser.set_defaults(run=run)


def file_name(name: str) -> str:
    """A safe file stem for a property name."""
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._")
    return stem or "property"


def run(args: argparse.Namespace) -> ExitCode:
    from ivspec.cli.common import load_model
    from ivspec.lang.vnnlib import export_vnnlib

    if args.vnnlib == "":
        raise IvspecError(
            Diagnostic(
                "E906",
                "cannot write '': --vnnlib was given an empty path",
                help="give --vnnlib the folder to write into",
            )
        )
    n_inputs = n_outputs = None
    if args.model:
        network = load_model(args.model)
        n_inputs, n_outputs = network.n_inputs, network.n_outputs
    problems = specs.problems(specs.read(args.spec, args), n_inputs, n_outputs)
    outdir = Path(args.vnnlib)
    try:
        outdir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise IvspecError(Diagnostic("E906", f"cannot create {outdir}: {exc.strerror}")) from None
    used: set[str] = set()
    for problem in problems:
        stem = file_name(problem.name)
        while stem in used:
            stem += "_"
        used.add(stem)
        path = outdir / f"{stem}.vnnlib"
        try:
            path.write_text(export_vnnlib(problem))
        except OSError as exc:
            raise IvspecError(Diagnostic("E906", f"cannot write {path}: {exc.strerror}")) from None
        print(path)
    print(
        f"{len(problems)} propert{'y' if len(problems) == 1 else 'ies'} written to {outdir}",
        file=sys.stderr,
    )
    return ExitCode.OK
