"""What several commands share: the engine's flags, loading the model and the specs, and
checking an output path before anything runs.

``check`` and ``plot`` take the engine flags and load a model and specs with them;
``info``, ``export`` and ``evaluate`` load or stat a model; ``plot`` and ``evaluate``
check their output paths.
"""

from __future__ import annotations

import argparse
import os
import stat
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

from ivspec.cli import argtypes, specs
from ivspec.engine.options import CheckOptions
from ivspec.errors import Diagnostic, IvspecError, ModelError
from ivspec.problem import Problem
from ivspec.report.sources import SourceFile

# --- the engine's flags ------------------------------------------------------------------


MAX_UNIFORM = 1_000_000_000
"""Most sub-areas ``--uniform`` accepts: each is bounded once, so more would not end in any
useful time (and the sub-area count must stay well inside 64-bit integers)."""

_OPTION_FLAGS = (
    "method",
    "mode",
    "timeout",
    "max_depth",
    "max_subareas",
    "jobs",
    "seed",
    "uniform",
    "split",
    "max_violation_rate",
    "estimate",
)
"""CheckOptions fields that have a flag of the same name (``estimate``: ``check`` only)."""


def add_model_and_specs(parser: argparse.ArgumentParser, specs_help: str) -> None:
    """The MODEL and SPEC... arguments, with the flags that say how specs are read."""
    parser.add_argument("model", metavar="MODEL", help="the ONNX model")
    parser.add_argument("specs", metavar="SPEC", nargs="+", help=specs_help)
    specs.add_flags(parser)


def add_engine_flags(parser: argparse.ArgumentParser, *, mode: bool = True) -> None:
    """The flags that become :class:`CheckOptions` (unset flags keep the defaults)."""
    group = parser.add_argument_group("engine")
    group.add_argument(
        "--method",
        choices=("symbolic", "interval"),
        help="bounds per sub-area: linear symbolic (default) or plain intervals",
    )
    if mode:
        group.add_argument(
            "--mode",
            choices=("decide", "measure"),
            help="decide (default): stop at the proof or the first confirmed "
            "counterexample; measure: explore the whole region",
        )
    group.add_argument(
        "--timeout",
        type=argtypes.seconds,
        metavar="S",
        help="seconds of engine time per property (default 60)",
    )
    group.add_argument(
        "--max-depth",
        type=argtypes.non_negative_int,
        metavar="D",
        help="most bisections from the region to a sub-area (default 60)",
    )
    group.add_argument(
        "--max-subareas",
        type=argtypes.positive_int,
        metavar="N",
        help="most sub-areas bounded per property",
    )
    group.add_argument(
        "--jobs",
        "-j",
        type=argtypes.positive_int,
        metavar="N",
        help="threads for bounding (results do not depend on it)",
    )
    group.add_argument(
        "--seed",
        type=argtypes.non_negative_int,
        metavar="N",
        help="seed of the counterexample search, >= 0 (default 0)",
    )
    group.add_argument(
        "--uniform",
        type=argtypes.integer(1, MAX_UNIFORM),
        metavar="N",
        help="the paper's mode: N equal sub-areas, each bounded once (measure; "
        f"at most {MAX_UNIFORM:,})",
    )
    group.add_argument(
        "--split", choices=("influence", "width"), help="which input to bisect (default influence)"
    )


def options_from_args(args: argparse.Namespace, **fixed) -> CheckOptions:
    """CheckOptions from the flags that were given; ``fixed`` overrides them."""
    given = {
        name: getattr(args, name) for name in _OPTION_FLAGS if getattr(args, name, None) is not None
    }
    given.update(fixed)
    known = {f.name for f in fields(CheckOptions)}
    try:
        return CheckOptions(**{k: v for k, v in given.items() if k in known})
    except ValueError as exc:
        raise IvspecError(Diagnostic("E905", f"bad option: {exc}")) from None


# --- the model ---------------------------------------------------------------------------


def _missing(path: str, what: str) -> IvspecError:
    return IvspecError(Diagnostic("E901", f"{what} not found: {path}"))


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
        raise ModelError(
            Diagnostic("M001", f"cannot read model {path}: {exc.strerror or exc}")
        ) from None
    if stat.S_ISDIR(mode):
        raise ModelError(
            Diagnostic(
                "M001",
                f"cannot read model {path}: it is a folder",
                help="give the path of an .onnx file",
            )
        )
    if not stat.S_ISREG(mode):
        raise ModelError(
            Diagnostic(
                "M001",
                f"cannot read model {path}: not a regular file (a pipe, a device or a socket)",
                help="give the path of an .onnx file",
            )
        )


def load_model(path: str):
    """The model as a Network; a missing or unreadable file is bad input (exit 3): E901 when
    nothing is there, the loader's ModelError (M001...) otherwise, a folder included."""
    check_model_path(path)
    from ivspec.network import load_network

    return load_network(path)


# --- the specs ---------------------------------------------------------------------------


SPEC_SUFFIXES = (".ivs", ".vnnlib")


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
            found = sorted(
                p for p in path.rglob("*") if p.suffix.lower() in SPEC_SUFFIXES and p.is_file()
            )
            if not found:
                raise IvspecError(
                    Diagnostic(
                        "E902",
                        f"no .ivs or .vnnlib file in folder {arg}",
                        help="pass property files, or a folder that holds some",
                    )
                )
            out.extend(found)
        elif path.exists():
            if path.suffix.lower() not in SPEC_SUFFIXES:
                raise IvspecError(
                    Diagnostic(
                        "E902",
                        f"not a property file: {arg}",
                        help="expected a .ivs or .vnnlib file",
                    )
                )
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


def load_file(
    path: Path | str,
    network,
    warn: Callable[[str], None] | None = None,
    args: argparse.Namespace | None = None,
) -> tuple[specs.SpecText, list[Problem]]:
    """One spec (a file or ``-``) read with ``args``' --max-spec-size / --stdin-format, and
    its problems for ``network``'s sizes (E311 when the spec declares others) and head
    (M008); ``warn`` gets each rendered warning of a .ivs spec (clipped constraints,
    dropped boxes)."""
    spec = specs.read(path, args or argparse.Namespace())
    loaded = specs.problems(spec, network.n_inputs, network.n_outputs, warn, network.head)
    return spec, loaded


@dataclass(frozen=True)
class Selection:
    """The problems a run checks, and the spec file each came from."""

    problems: tuple[Problem, ...]
    specs: tuple[SourceFile, ...]


def load_specs(
    network,
    files: Sequence[Path | str],
    patterns: Sequence[str] | None,
    warn: Callable[[str], None] | None = None,
    args: argparse.Namespace | None = None,
) -> Selection:
    """Load every spec for ``network``'s sizes and keep the properties ``patterns`` match
    (:func:`ivspec.selection.select`: names two specs share are qualified, ``a.ivs::p``)."""
    from ivspec.selection import select

    read = [load_file(path, network, warn, args) for path in files]
    kept = select([(spec.name, loaded) for spec, loaded in read], patterns)
    return Selection(
        tuple(p for problems in kept for p in problems),
        tuple(
            SourceFile(spec.name, spec.sha256, tuple(p.name for p in problems))
            for (spec, _), problems in zip(read, kept, strict=True)
        ),
    )


# --- outputs -----------------------------------------------------------------------------


def cannot_write(path: str, why: str, help: str | None = None) -> IvspecError:
    return IvspecError(Diagnostic("E906", f"cannot write {path}: {why}", help=help))


def check_output_path(flag: str, path: str) -> None:
    """An output file's path, before anything runs: not empty, not a folder, in an existing
    writable folder, not a read-only file. Else E906 (exit 3)."""
    if path == "":
        raise cannot_write(
            repr(path), f"{flag} was given an empty path", help=f"give {flag} a file name"
        )
    target = Path(path)
    parent = target.parent
    if target.is_dir():
        raise cannot_write(path, "it is a folder", help="give the file's name, not a folder")
    if not parent.is_dir():
        raise cannot_write(path, f"no folder {parent}", help="create the folder first")
    if not os.access(parent, os.W_OK | os.X_OK) or (
        target.exists() and not os.access(target, os.W_OK)
    ):
        raise cannot_write(path, "permission denied")
