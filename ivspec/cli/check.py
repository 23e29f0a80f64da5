"""``ivspec check MODEL SPEC...``: verify a model's properties, locally or in CI.

Progress goes to stderr, the table and the summary to stdout, machine-readable reports
to the files named by ``--json``, ``--junit``, ``--counterexamples``, ``--unsafe-areas`` and
``--vnncomp``. The exit code is the worst property's (see :func:`exit_code`).
"""

from __future__ import annotations

import argparse
import fnmatch
import os
import stat
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from ivspec.cli import ExitCode, argtypes, specs
from ivspec.engine.options import CheckOptions
from ivspec.engine.result import Progress, PropertyResult, Reason, Report, Verdict, Volume
from ivspec.errors import Diagnostic, IvspecError, ModelError, SpecError
from ivspec.problem import Problem
from ivspec.report.sources import SourceFile

SPEC_SUFFIXES = (".ivs", ".vnnlib")


# --- flags shared with ``ivspec plot`` ---------------------------------------------------


MAX_UNIFORM = 1_000_000_000
"""Most sub-areas ``--uniform`` accepts: each is bounded once, so more would not end in any
useful time (and the sub-area count must stay well inside 64-bit integers)."""

STDOUT = "-"
"""A report path meaning standard output (the table then goes to stderr)."""

REPORT_FLAGS = ("json", "junit", "counterexamples", "unsafe_areas", "vnncomp")
"""The report options, as argparse names them."""
TEXT_REPORTS = ("json", "junit", "counterexamples", "vnncomp")
"""The report options that may be ``-`` (standard output); the .npz of --unsafe-areas not."""


_OPTION_FLAGS = ("method", "mode", "timeout", "max_depth", "max_subareas", "jobs", "seed",
                 "uniform", "split", "max_violation_rate")
"""CheckOptions fields that have a flag of the same name."""


def add_engine_flags(parser: argparse.ArgumentParser, *, mode: bool = True) -> None:
    """The flags that become :class:`CheckOptions` (unset flags keep the defaults)."""
    group = parser.add_argument_group("engine")
    group.add_argument("--method", choices=("symbolic", "interval"),
                       help="bounds per sub-area: linear symbolic (default) or plain intervals")
    if mode:
        group.add_argument("--mode", choices=("decide", "measure"),
                           help="decide (default): stop at the proof or the first confirmed "
                                "counterexample; measure: explore the whole region")
    group.add_argument("--timeout", type=argtypes.seconds, metavar="S",
                       help="seconds of engine time per property (default 60)")
    group.add_argument("--max-depth", type=argtypes.non_negative_int, metavar="D",
                       help="most bisections from the region to a sub-area (default 60)")
    group.add_argument("--max-subareas", type=argtypes.positive_int, metavar="N",
                       help="most sub-areas bounded per property")
    group.add_argument("--jobs", "-j", type=argtypes.positive_int, metavar="N",
                       help="threads for bounding (results do not depend on it)")
    group.add_argument("--seed", type=argtypes.non_negative_int, metavar="N",
                       help="seed of the counterexample search, >= 0 (default 0)")
    group.add_argument("--uniform", type=argtypes.integer(1, MAX_UNIFORM), metavar="N",
                       help="the paper's mode: N equal sub-areas, each bounded once (measure; "
                            f"at most {MAX_UNIFORM:,})")
    group.add_argument("--split", choices=("influence", "width"),
                       help="which input to bisect (default influence)")


def options_from_args(args: argparse.Namespace, **fixed) -> CheckOptions:
    """CheckOptions from the flags that were given; ``fixed`` overrides them."""
    given = {name: getattr(args, name) for name in _OPTION_FLAGS
             if getattr(args, name, None) is not None}
    given.update(fixed)
    known = {f.name for f in fields(CheckOptions)}
    try:
        return CheckOptions(**{k: v for k, v in given.items() if k in known})
    except ValueError as exc:
        raise IvspecError(Diagnostic("E905", f"bad option: {exc}")) from None


# --- inputs ------------------------------------------------------------------------------


def _missing(path: str, what: str) -> IvspecError:
    return IvspecError(Diagnostic("E901", f"{what} not found: {path}"))


def spec_files(args: Sequence[str]) -> list[Path | str]:
    """Each SPEC argument: a .ivs / .vnnlib file, ``-`` (standard input, kept as ``-``), or
    a folder searched for them (sorted). A file named twice (or also found in a folder) is
    kept once. A pipe or a device with a spec suffix is kept here and refused unread by
    :func:`ivspec.cli.specs.read` (E101)."""
    specs.once_stdin(args)
    out: list[Path | str] = []
    for arg in args:
        if arg == specs.STDIN:
            out.append(specs.STDIN)
            continue
        path = Path(arg)
        if path.is_dir():
            found = sorted(p for p in path.rglob("*")
                           if p.suffix.lower() in SPEC_SUFFIXES and p.is_file())
            if not found:
                raise IvspecError(Diagnostic(
                    "E902", f"no .ivs or .vnnlib file in folder {arg}",
                    help="pass property files, or a folder that holds some"))
            out.extend(found)
        elif path.exists():
            if path.suffix.lower() not in SPEC_SUFFIXES:
                raise IvspecError(Diagnostic(
                    "E902", f"not a property file: {arg}", help="expected a .ivs or .vnnlib file"))
            out.append(path)
        else:
            raise _missing(arg, "spec file")
    seen: set[str] = set()
    unique = []
    for item in out:
        key = item if item == specs.STDIN else os.path.realpath(item)
        if key not in seen:
            seen.add(key)
            unique.append(item)
    return unique


def folder_as_model(path: str) -> ModelError:
    """The loader's M001 for a folder given where an ONNX file belongs."""
    return ModelError(Diagnostic("M001", f"cannot read model {path}: it is a folder",
                                 help="give the path of an .onnx file"))


def check_model_path(path: str, *, missing: bool = True) -> None:
    """A model path must name a regular file; checked by ``stat``, which never blocks (a FIFO
    or a device is never opened): E901 when nothing is there (unless ``missing`` is False:
    the loader's M001 then says so), M001 otherwise."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        if not missing:
            return
        raise _missing(path, "model file") from None
    except OSError as exc:
        raise ModelError(Diagnostic("M001", f"cannot read model {path}: "
                                            f"{exc.strerror or exc}")) from None
    if stat.S_ISDIR(mode):
        raise folder_as_model(path)
    if not stat.S_ISREG(mode):
        raise ModelError(Diagnostic(
            "M001", f"cannot read model {path}: not a regular file (a pipe, a device or a "
                    "socket)", help="give the path of an .onnx file"))


def load_model(path: str):
    """The model as a Network; a missing or unreadable file is bad input (exit 3): E901 when
    nothing is there, the loader's ModelError (M001...) otherwise, a folder included."""
    check_model_path(path)
    from ivspec.network import load_network

    return load_network(path)


@dataclass(frozen=True)
class Selection:
    """The problems a run checks, and the spec file each came from."""

    problems: tuple[Problem, ...]
    specs: tuple[SourceFile, ...]


QUALIFIER = "::"
"""Joins a spec file and a property name (``a.ivs::p``) when two files define ``p``."""


def load_file(path: Path | str, network, warn: Callable[[str], None] | None = None,
              args: argparse.Namespace | None = None) -> tuple[specs.SpecText, list[Problem]]:
    """One spec (a file or ``-``) read with ``args``' --max-spec-size / --stdin-format, and
    its problems for ``network``'s sizes; ``warn`` gets each rendered warning of a .ivs
    spec (clipped constraints, dropped boxes)."""
    spec = specs.read(path, args or argparse.Namespace())
    loaded = specs.problems(spec, network.n_inputs, network.n_outputs, warn)
    for problem in loaded:
        check_fits(problem, network, spec.name)
    return spec, loaded


def short_names(paths: Sequence[str]) -> list[str]:
    """The shortest tails of the paths that tell them apart: ``a.ivs`` and ``b.ivs`` for
    ``/ci/specs/a.ivs`` and ``/ci/specs/b.ivs``, ``x/p.ivs`` and ``y/p.ivs`` for two
    ``p.ivs`` in folders ``x`` and ``y``."""
    parts = [Path(p).parts or (p,) for p in paths]
    for k in range(1, max((len(p) for p in parts), default=0) + 1):
        tails = [str(Path(*p[-k:])) for p in parts]
        if len(set(tails)) == len(tails):
            return tails
    return list(paths)


def qualify(loaded: Sequence[tuple[str, Sequence[Problem]]]) -> list[list[Problem]]:
    """The problems of each (spec name, problems), a name two specs share qualified with
    its spec's short name (:func:`short_names`) as ``a.ivs::p`` in every one of them;
    other names stay as they are."""
    labels = short_names([spec for spec, _ in loaded])
    loaded = [(label, problems) for label, (_, problems) in zip(labels, loaded, strict=True)]
    count: dict[str, int] = {}
    for _, problems in loaded:
        for name in {p.name for p in problems}:
            count[name] = count.get(name, 0) + 1
    return [[replace(p, name=f"{spec}{QUALIFIER}{p.name}") if count[p.name] > 1 else p
             for p in problems] for spec, problems in loaded]


def _matches(problem: Problem, bare: str, pattern: str) -> bool:
    return fnmatch.fnmatchcase(problem.name, pattern) or fnmatch.fnmatchcase(bare, pattern)


def select(network, files: Sequence[Path | str], patterns: Sequence[str] | None,
           warn: Callable[[str], None] | None = None,
           args: argparse.Namespace | None = None) -> Selection:
    """Load every spec for ``network``'s sizes and keep the properties ``patterns`` match
    (a pattern matches a qualified name ``a.ivs::p`` as a whole or by its bare ``p``)."""
    read = [load_file(path, network, warn, args) for path in files]
    qualified = qualify([(spec.name, loaded) for spec, loaded in read])
    problems: list[Problem] = []
    sources: list[SourceFile] = []
    names: list[str] = []
    used = {pattern: False for pattern in patterns or ()}
    for (spec, loaded), renamed in zip(read, qualified, strict=True):
        kept = []
        for problem, bare in zip(renamed, loaded, strict=True):
            names.append(problem.name)
            hits = [p for p in used if _matches(problem, bare.name, p)]
            for p in hits:
                used[p] = True
            if patterns is None or hits:
                kept.append(problem)
        problems.extend(kept)
        sources.append(SourceFile(spec.name, spec.sha256, tuple(p.name for p in kept)))
    unmatched = [p for p, hit in used.items() if not hit]
    if unmatched:
        shown = ", ".join(names[:20]) + (", ..." if len(names) > 20 else "")
        raise IvspecError(Diagnostic(
            "E903", f"no property matches {', '.join(repr(p) for p in unmatched)}",
            help=f"properties in the given specs: {shown or 'none'}"))
    return Selection(tuple(problems), tuple(sources))


def check_fits(problem: Problem, network, path: Path | str) -> None:
    """A spec whose sizes differ from the model's is bad input (exit 3), named clearly."""
    for what, spec_n, model_n in (("inputs", problem.n_inputs, network.n_inputs),
                                  ("outputs", problem.n_outputs, network.n_outputs)):
        if spec_n != model_n:
            raise SpecError(Diagnostic(
                "E904",
                f"{path}: property {problem.name!r} has {spec_n} {what}, "
                f"the model has {model_n}",
                span=problem.source,
                help=f"declare {model_n} {what} in the spec, or check another model"))


# --- the run -----------------------------------------------------------------------------


def run_engine(network, problems: Sequence[Problem], options: CheckOptions, progress) -> Report:
    """The engine's entry point (a seam for tests)."""
    from ivspec import api

    return api.check(network, list(problems), options=options, progress=progress)


def not_run_result(problem: Problem) -> PropertyResult:
    """A property an interrupted run never reached: UNKNOWN (interrupted), nothing decided."""
    n = problem.n_inputs
    return PropertyResult(
        name=problem.name, verdict=Verdict.UNKNOWN, reason=Reason.INTERRUPTED,
        counterexamples=(), volume=Volume(0.0, 0.0, 1.0), failure_rate=1.0, subareas=0,
        time_s=0.0, unsafe_lo=np.zeros((0, n)), unsafe_hi=np.zeros((0, n)),
        unsafe_proven=np.zeros(0, bool), unsafe_case=np.zeros(0, np.int64), problem=problem)


def check_each(network, problems: Sequence[Problem], options: CheckOptions, renderer,
               interrupt) -> tuple[Report, list[str]]:
    """One engine call per property, so each result is shown as it ends; after Ctrl-C the
    rest are not run. Returns the report and the names of the properties not run."""
    results: list[PropertyResult] = []
    not_run: list[str] = []
    first: Report | None = None
    total = len(problems)
    for i, problem in enumerate(problems):
        if interrupt.is_set:
            results.append(not_run_result(problem))
            not_run.append(problem.name)
            continue

        def progress(p: Progress, i: int = i) -> bool:
            return renderer(replace(p, index=i, total=total))

        report = run_engine(network, [problem], options, progress)
        first = first or report
        results.extend(report.properties)
        for result in report.properties:
            renderer.done(result, i, total)
    renderer.finish()
    base = first or Report((), network.sha256, load_seconds=network.load_seconds)
    return replace(base, properties=tuple(results)), not_run


def exit_code(report: Report, not_run: Sequence[str] = ()) -> ExitCode:
    """The worst property decides: 1 if any is VIOLATED (and not tolerated), else 2 if any is
    UNKNOWN (not tolerated) or never ran, else 0."""
    if any(r.verdict is Verdict.VIOLATED and not r.tolerated for r in report.properties):
        return ExitCode.VIOLATED
    if not_run or any(not r.passed for r in report.properties):
        return ExitCode.UNKNOWN
    return ExitCode.OK


def _colour(stream) -> bool:
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty() and not os.environ.get("CI")
                and not os.environ.get("NO_COLOR"))


def _cannot_write(path: str, why: str, help: str | None = None) -> IvspecError:
    return IvspecError(Diagnostic("E906", f"cannot write {path}: {why}", help=help))


def report_to_stdout(args: argparse.Namespace) -> str | None:
    """The report option given as ``-`` (standard output), if any."""
    return next((flag for flag in REPORT_FLAGS if getattr(args, flag, None) == STDOUT), None)


def check_report_paths(args: argparse.Namespace) -> None:
    """Before the run: at most one text report is ``-``, and every other report path names
    a file (not a folder) in an existing, writable folder. Else E906 (exit 3)."""
    dashes = [f for f in REPORT_FLAGS if getattr(args, f, None) == STDOUT]
    if "unsafe_areas" in dashes:
        raise _cannot_write("-", "--unsafe-areas is a binary .npz file, not for stdout",
                            help="give it a file name")
    if len(dashes) > 1:
        raise _cannot_write("-", "only one report can go to stdout, got "
                            + ", ".join("--" + f.replace("_", "-") for f in dashes))
    for flag in REPORT_FLAGS:
        path = getattr(args, flag, None)
        if path is not None and path != STDOUT:
            check_output_path("--" + flag.replace("_", "-"), path)


def check_output_path(flag: str, path: str) -> None:
    """An output file's path, before anything runs: not empty, not a folder, in an existing
    writable folder, not a read-only file. Else E906 (exit 3)."""
    if path == "":
        raise _cannot_write(repr(path), f"{flag} was given an empty path",
                            help=f"give {flag} a file name")
    target = Path(path)
    parent = target.parent
    if target.is_dir():
        raise _cannot_write(path, "it is a folder", help="give the file's name, not a folder")
    if not parent.is_dir():
        raise _cannot_write(path, f"no folder {parent}", help="create the folder first")
    if not os.access(parent, os.W_OK | os.X_OK) or (target.exists()
                                                    and not os.access(target, os.W_OK)):
        raise _cannot_write(path, "permission denied")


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
        raise _cannot_write(path, exc.strerror or str(exc)) from None


def write_outputs(args: argparse.Namespace, report: Report, model: SourceFile,
                  specs: Sequence[SourceFile], not_run: Sequence[str]) -> None:
    from ivspec import report as out

    if args.json:
        _write(args.json, lambda: out.report_json(report, model=model, specs=specs,
                                                  not_run=not_run))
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
    from ivspec.cli.progress import Interrupt, ProgressRenderer, choose_style
    from ivspec.report import summary_line, table

    options = options_from_args(args)
    check_report_paths(args)
    network = load_model(args.model)
    model = SourceFile(args.model, network.sha256)  # the bytes loaded, not a second read
    warn = None if args.quiet else (lambda text: print(text, file=sys.stderr))
    selection = select(network, spec_files(args.specs), args.properties, warn, args)
    if not selection.problems:
        raise IvspecError(Diagnostic("E903", "the given specs define no property"))
    stderr = sys.stderr
    style = choose_style(stderr, args.quiet)
    with Interrupt(stderr) as interrupt:
        renderer = ProgressRenderer(stderr, style, interrupt)
        try:
            report, not_run = check_each(network, selection.problems, options, renderer,
                                         interrupt)
        finally:
            renderer.finish()
    report = replace(report, model_path=args.model, options=report.options or options.as_dict())
    # a report on stdout keeps it clean: the table and the summary go to stderr instead
    human = sys.stderr if report_to_stdout(args) else sys.stdout
    if not args.quiet:
        print(table(report, colour=_colour(human)), file=human)
        print(file=human)
    print(summary_line(report, not_run=len(not_run)), file=human)
    if interrupt.is_set:
        print(f"interrupted: the verdicts above are what was decided before {interrupt.cause}",
              file=stderr)
    write_outputs(args, report, model, selection.specs, not_run)
    return exit_code(report, not_run)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "check", help="verify a model's properties (exit 0 verified, 1 violated, 2 unknown)",
        description="Verify the properties of SPEC files (or folders of them) on an ONNX model.",
    )
    parser.add_argument("model", metavar="MODEL", help="the ONNX model")
    parser.add_argument("specs", metavar="SPEC", nargs="+",
                        help=".ivs or .vnnlib files, folders of them, or '-' (standard input)")
    specs.add_flags(parser)
    parser.add_argument("--property", "-p", dest="properties", action="append", metavar="NAME",
                        help="check only properties matching this glob (repeatable); a name "
                             "two specs share is 'a.ivs::p', matched as that or as 'p'")
    add_engine_flags(parser)
    parser.add_argument("--max-violation-rate", type=argtypes.fraction, metavar="R",
                        help="implies measure: a property failing on at most this fraction of "
                             "its region is tolerated (passes the exit code)")
    parser.add_argument("--quiet", "-q", action="store_true",
                        help="print only the summary and errors")
    outputs = parser.add_argument_group(
        "reports", "PATH '-' is standard output (one report at most, not --unsafe-areas); "
                   "the table then goes to stderr")
    outputs.add_argument("--json", metavar="PATH", help="the versioned JSON report")
    outputs.add_argument("--junit", metavar="PATH", help="JUnit XML, one test case per property")
    outputs.add_argument("--counterexamples", metavar="PATH",
                         help="CSV of every confirmed counterexample")
    outputs.add_argument("--unsafe-areas", metavar="PATH",
                         help=".npz of the sub-areas not proven safe")
    outputs.add_argument("--vnncomp", metavar="PATH", help="the VNN-COMP result file")
    parser.set_defaults(run=run)
