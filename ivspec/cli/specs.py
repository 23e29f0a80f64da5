"""Reading a SPEC argument for every command: a file, or ``-`` for standard input.

A file is read only if it is a regular file (a pipe or a device is refused before it is
read, so ``/dev/zero`` or a FIFO cannot hang a run), and at most ``--max-spec-size``
bytes of it or of standard input (64 MiB by default). Its kind follows its suffix
(``.vnnlib``, any case: VNN-LIB; anything else: ``.ivs``); standard input is ``.ivs``
unless ``--stdin-format vnnlib`` says otherwise. Diagnostics name standard input
``<stdin>``.
"""

from __future__ import annotations

import argparse
import hashlib
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ivspec.errors import Diagnostic, IvspecError
from ivspec.problem import Problem

STDIN = "-"
"""A SPEC argument meaning standard input."""
STDIN_NAME = "<stdin>"
"""How diagnostics and reports name standard input."""

_UNITS = {"": 1, "k": 2**10, "m": 2**20, "g": 2**30}


def byte_count(text: str) -> int:
    """``--max-spec-size``: a whole number of bytes >= 1, optionally with K, M or G (KiB,
    MiB, GiB): ``65536``, ``64M``."""
    match = re.fullmatch(r"\s*(\d+)\s*([kmg]?)(i?b)?\s*", text, re.IGNORECASE)
    if not match or int(match.group(1)) < 1:
        raise argparse.ArgumentTypeError(
            f"expected a size in bytes >= 1 (e.g. 1000000 or 64M), got {text!r}"
        )
    return int(match.group(1)) * _UNITS[match.group(2).lower()]


def add_flags(parser: argparse.ArgumentParser, *, stdin_format: bool = True) -> None:
    """``--max-spec-size`` and (for commands that read VNN-LIB) ``--stdin-format``."""
    from ivspec.lang import MAX_SPEC_BYTES

    parser.add_argument(
        "--max-spec-size",
        type=byte_count,
        default=MAX_SPEC_BYTES,
        metavar="BYTES",
        help="refuse a spec larger than this, unread (default 64M; K, M, G "
        "suffixes are powers of 1024)",
    )
    if stdin_format:
        parser.add_argument(
            "--stdin-format",
            choices=("ivs", "vnnlib"),
            default="ivs",
            help="how SPEC '-' (standard input) is read (default ivs)",
        )


@dataclass(frozen=True)
class SpecText:
    """One spec as read: its text, and what reports say of it."""

    name: str
    """The path as given, or ``<stdin>``: the file name of its diagnostics."""
    text: str
    sha256: str
    """Hex SHA-256 of the bytes read."""
    vnnlib: bool
    """Read as VNN-LIB (else as ``.ivs``)."""


def is_vnnlib(path: str | Path) -> bool:
    return Path(path).suffix.lower() == ".vnnlib"


def read(arg: str | Path, args: argparse.Namespace, *, stdin=None) -> SpecText:
    """The spec named by ``arg`` (a path, or ``-``), with ``args``' --max-spec-size and
    --stdin-format. E101 for a missing, unreadable, non-regular or too large file."""
    from ivspec.lang import MAX_SPEC_BYTES, decode, read_file, read_stream

    max_bytes = getattr(args, "max_spec_size", MAX_SPEC_BYTES)
    if str(arg) == STDIN:
        stream = stdin if stdin is not None else sys.stdin.buffer
        data = read_stream(stream, STDIN_NAME, max_bytes=max_bytes)
        name, vnnlib = STDIN_NAME, getattr(args, "stdin_format", "ivs") == "vnnlib"
    else:
        data = read_file(arg, max_bytes=max_bytes)
        name, vnnlib = str(arg), is_vnnlib(arg)
    return SpecText(name, decode(data, name), hashlib.sha256(data).hexdigest(), vnnlib)


def parse(spec: SpecText):
    """The checked :class:`~ivspec.lang.Spec` of a ``.ivs`` text (SpecError on errors)."""
    from ivspec.lang import parse_spec

    return parse_spec(spec.text, spec.name)


def problems(
    spec: SpecText,
    n_inputs: int | None,
    n_outputs: int | None,
    warn: Callable[[str], None] | None = None,
    head: str | None = None,
) -> list[Problem]:
    """Its problems for these sizes (and the network's head: M008 at the atom); ``warn``
    gets each rendered warning of a .ivs spec."""
    from ivspec.lang import lower

    if spec.vnnlib:
        from ivspec.lang.vnnlib import parse_vnnlib

        try:
            return list(parse_vnnlib(spec.text, spec.name, n_inputs, n_outputs, head=head))
        except IvspecError as exc:
            exc.sources.setdefault(spec.name, spec.text)  # for the caret under the culprit
            raise
    checked = parse(spec)
    for warning in checked.warnings if warn is not None else ():
        warn(warning.render(checked.source))
    return list(lower(checked, n_inputs, n_outputs, head))


def once_stdin(args_list) -> None:
    """Standard input can be read once: ``-`` given twice is E902."""
    if sum(str(a) == STDIN for a in args_list) > 1:
        raise IvspecError(
            Diagnostic(
                "E902",
                "standard input ('-') is given more than once",
                help="give '-' once; it can be read only once",
            )
        )
