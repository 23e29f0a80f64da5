"""The ``.ivs`` property language: text -> AST -> checked Spec -> Problem.

``parse_spec`` parses and checks, ``lower`` makes one Problem per property,
``load_problems`` does both for any source (``.ivs``, ``.vnnlib``, text,
a Spec, builder properties).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from ivspec.errors import Diagnostic, Span, SpecError
from ivspec.spec.check import Spec, check
from ivspec.spec.lower import lower
from ivspec.spec.parser import parse_ast

__all__ = ["Spec", "parse_spec", "lower", "load_problems", "read_source", "parse_ast"]

_SUFFIXES = (".ivs", ".vnnlib")


def _looks_like_path(text: str) -> bool:
    return "\n" not in text and text.strip().endswith(_SUFFIXES) and ":" not in text.strip()[:-7]


def read_source(source: str | os.PathLike) -> tuple[str, str]:
    """(text, file name): a path (or a str naming an existing file) is read; other text is text."""
    if isinstance(source, str) and not os.path.isfile(source) and not _looks_like_path(source):
        return source, "<string>"
    path = Path(source)
    file = str(source)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise SpecError(Diagnostic("E101", f"no such file: {file}", Span.point(file, 1, 1),
                                   help="check the path")) from None  # fmt: skip
    except OSError as exc:
        raise SpecError(Diagnostic("E101", f"cannot read {file}: {exc.strerror}",
                                   Span.point(file, 1, 1))) from None  # fmt: skip
    try:
        return data.decode("utf-8-sig"), file
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise SpecError(Diagnostic(
            "E102", f"{file} is not UTF-8 text (byte 0x{data[exc.start]:02x})",
            Span.point(file, line, column), help="save the file as UTF-8",
        )) from None  # fmt: skip


def parse_spec(source: str | os.PathLike) -> Spec:
    """Parse and check a spec: a path, a str naming an existing file, or spec text."""
    text, file = read_source(source)
    return check(parse_ast(text, file), text, file)


def load_problems(source, n_inputs: int | None = None, n_outputs: int | None = None) -> list:
    """Problems from a path (.ivs or .vnnlib), spec text, a Spec, or builder properties."""
    from ivspec.spec.build import Property, build_spec

    if isinstance(source, Spec):
        return lower(source, n_inputs, n_outputs)
    if isinstance(source, Property):
        return lower(build_spec(source), n_inputs, n_outputs)
    if isinstance(source, Sequence) and not isinstance(source, str):
        return lower(build_spec(*source), n_inputs, n_outputs)
    text, file = read_source(source)
    if file.endswith(".vnnlib"):
        from ivspec.spec.vnnlib import parse_vnnlib

        return parse_vnnlib(text, file, n_inputs, n_outputs)
    return lower(check(parse_ast(text, file), text, file), n_inputs, n_outputs)
