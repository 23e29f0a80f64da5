"""``ivspec check MODEL SPEC...``: verify a model's properties, locally or in CI.

The command loads the model and the specs, selects the properties, and renders the stream
of results :func:`ivspec.iter_check` yields: progress and each result line go to stderr,
the table and the summary to stdout, machine-readable reports to the files named by
``--json``, ``--junit``, ``--counterexamples``, ``--unsafe-areas`` and ``--vnncomp``. The
exit code is the worst property's (see :func:`exit_code`).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path

from ivspec.cli import ExitCode, argtypes
from ivspec.cli.common import (
    add_engine_flags,
    add_model_and_specs,
    cannot_write,
    check_output_path,
    load_model,
    load_specs,
    options_from_args,
    spec_files,
)
from ivspec.engine.result import PropertyResult, Report, Verdict
from ivspec.errors import Diagnostic, IvspecError
from ivspec.report.sources import SourceFile

STDOUT = "-"
"""A report path meaning standard output (the table then goes to stderr)."""

MAX_ESTIMATE = 1_000_000_000
"""Most points ``--estimate`` accepts (each runs through onnxruntime)."""

REPORT_FLAGS = ("json", "junit", "counterexamples", "unsafe_areas", "vnncomp")
"""The report options, as argparse names them."""


def rendered(results: Iterable[PropertyResult], renderer, total: int) -> Iterator[PropertyResult]:
    """The results, each one's line shown as it passes (a property not run has none)."""
    for i, result in enumerate(results):
        if result.ran:
            renderer.done(result, i, total)
        yield result


def exit_code(report: Report) -> ExitCode:
    """The worst property decides: 1 if any is VIOLATED (and not tolerated), else 2 if any is
    UNKNOWN (not tolerated; a property not run is UNKNOWN), else 0. Above all, 4 if a
    sampled estimate contradicts its proven bracket (:func:`estimate_conflicts`): a bug."""
    if estimate_conflicts(report):
        return ExitCode.INTERNAL
    if any(r.verdict is Verdict.VIOLATED and not r.tolerated for r in report.properties):
        return ExitCode.VIOLATED
    if any(not r.passed for r in report.properties):
        return ExitCode.UNKNOWN
    return ExitCode.OK


def estimate_conflicts(report: Report) -> list[str]:
    """Why each property's sampled estimate contradicts its proven bracket (none: [])."""
    from ivspec.engine.estimate import conflict

    return [why for why in map(conflict, report.properties) if why is not None]


def _colour(stream) -> bool:
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty() and not os.environ.get("CI") and not os.environ.get("NO_COLOR"))


def report_to_stdout(args: argparse.Namespace) -> str | None:
    """The report option given as ``-`` (standard output), if any."""
    return next((flag for flag in REPORT_FLAGS if getattr(args, flag, None) == STDOUT), None)


def check_report_paths(args: argparse.Namespace) -> None:
    """Before the run: at most one text report is ``-``, and every other report path names
    a file (not a folder) in an existing, writable folder. Else E906 (exit 3)."""
    dashes = [f for f in REPORT_FLAGS if getattr(args, f, None) == STDOUT]
    if "unsafe_areas" in dashes:
        raise cannot_write(
            "-", "--unsafe-areas is a binary .npz file, not for stdout", help="give it a file name"
        )
    if len(dashes) > 1:
        raise cannot_write(
            "-",
            "only one report can go to stdout, got "
            + ", ".join("--" + f.replace("_", "-") for f in dashes),
        )
    for flag in REPORT_FLAGS:
        path = getattr(args, flag, None)
        if path is not None and path != STDOUT:
            check_output_path("--" + flag.replace("_", "-"), path)


def _write(path: str, make: Callable[[], str | None]) -> None:
    try:
        content = make()
        if content is None:
            return
        if path == STDOUT:
            sys.stdout.write(content if content.endswith("\n") else content + "\n")
            sys.stdout.flush()
        else:
            Path(path).write_text(content, encoding="utf-8")
    except OSError as exc:
        raise cannot_write(path, exc.strerror or str(exc)) from None


def write_outputs(
    args: argparse.Namespace,
    report: Report,
    model: SourceFile,
    specs: Sequence[SourceFile],
    not_run: Sequence[str],
) -> None:
    from ivspec import report as out

    if args.json:
        _write(
            args.json, lambda: out.report_json(report, model=model, specs=specs, not_run=not_run)
        )
    if args.junit:
        classnames = {name: Path(s.path).stem for s in specs for name in s.properties}
        _write(args.junit, lambda: out.junit_xml(report, classnames=classnames))
    if args.counterexamples:
        _write(args.counterexamples, lambda: out.counterexamples_csv(report))
    if args.unsafe_areas:
        _write(args.unsafe_areas, lambda: out.write_unsafe_areas(report, args.unsafe_areas))
    if args.vnncomp:
        _write(args.vnncomp, lambda: out.vnncomp_result(report))


def run(args: argparse.Namespace) -> ExitCode:
    from ivspec import api
    from ivspec.cli.progress import Interrupt, ProgressRenderer, choose_style
    from ivspec.report import summary_line, table

    options = options_from_args(args)
    check_report_paths(args)
    network = load_model(args.model)
    model = SourceFile(args.model, network.sha256)  # the bytes loaded, not a second read
    warn = None if args.quiet else (lambda text: print(text, file=sys.stderr))
    selection = load_specs(network, spec_files(args.specs), args.properties, warn, args)
    if not selection.problems:
        raise IvspecError(Diagnostic("E903", "the given specs define no property"))
    stderr = sys.stderr
    style = choose_style(stderr, args.quiet)
    total = len(selection.problems)
    with Interrupt(stderr) as interrupt:
        renderer = ProgressRenderer(stderr, style, interrupt)
        try:
            results = api.iter_check(
                network,
                list(selection.problems),
                options=options,
                progress=renderer,
                stop=lambda: interrupt.is_set,
            )
            if not args.unsafe_areas:  # the only output that lists them: keep none
                results = (result.without_areas() for result in results)
            report = api.collect(
                rendered(results, renderer, total), network, options, model_path=args.model
            )
        finally:
            renderer.finish()
    not_run = [r.name for r in report.properties if not r.ran]
    # a report on stdout keeps it clean: the table and the summary go to stderr instead
    human = sys.stderr if report_to_stdout(args) else sys.stdout
    if not args.quiet:
        print(table(report, colour=_colour(human)), file=human)
        print(file=human)
    print(summary_line(report, not_run=len(not_run)), file=human)
    if interrupt.is_set:
        print(
            f"interrupted: the verdicts above are what was decided before {interrupt.cause}",
            file=stderr,
        )
    write_outputs(args, report, model, selection.specs, not_run)
    for why in estimate_conflicts(report):
        print(f"internal error in ivspec (please report it): {why}", file=stderr)
    return exit_code(report)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "check",
        help="verify a model's properties (exit 0 verified, 1 violated, 2 unknown)",
        description="Verify the properties of SPEC files (or folders of them) on an ONNX model.",
    )
    add_model_and_specs(parser, ".ivs or .vnnlib files, folders of them, or '-' (standard input)")
    parser.add_argument(
        "--property",
        "-p",
        dest="properties",
        action="append",
        metavar="NAME",
        help="check only properties matching this glob (repeatable); a name "
        "two specs share is 'a.ivs::p', matched as that or as 'p'",
    )
    add_engine_flags(parser)
    parser.add_argument(
        "--max-violation-rate",
        type=argtypes.fraction,
        metavar="R",
        help="implies measure: a property failing on at most this fraction of "
        "its region is tolerated (passes the exit code)",
    )
    parser.add_argument(
        "--estimate",
        type=argtypes.integer(0, MAX_ESTIMATE),
        metavar="N",
        help="uniform points run through onnxruntime for a sampled failure-rate ESTIMATE "
        "beside the proven bracket (default 100,000 in measure mode, none in decide "
        "mode; 0: none)",
    )
    parser.add_argument(
        "--quiet", "-q", action="store_true", help="print only the summary and errors"
    )
    outputs = parser.add_argument_group(
        "reports",
        "PATH '-' is standard output (one report at most, not --unsafe-areas); "
        "the table then goes to stderr",
    )
    outputs.add_argument("--json", metavar="PATH", help="the versioned JSON report")
    outputs.add_argument("--junit", metavar="PATH", help="JUnit XML, one test case per property")
    outputs.add_argument(
        "--counterexamples", metavar="PATH", help="CSV of every confirmed counterexample"
    )
    outputs.add_argument(
        "--unsafe-areas", metavar="PATH", help=".npz of the sub-areas not proven safe"
    )
    outputs.add_argument("--vnncomp", metavar="PATH", help="the VNN-COMP result file")
    parser.set_defaults(run=run)
