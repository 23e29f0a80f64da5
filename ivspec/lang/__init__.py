"""The ``.ivs`` property language: text -> AST -> checked Spec -> Problem.

``parse_spec`` parses and checks, ``lower`` makes one Problem per property,
``load_problems`` does both for any source (``.ivs``, ``.vnnlib``, text,
a Spec, builder properties).
"""

from __future__ import annotations

import os
import stat
from collections.abc import Sequence
from typing import BinaryIO

from ivspec.errors import Diagnostic, Span, SpecError
from ivspec.lang.check import Spec, check
from ivspec.lang.lower import lower
from ivspec.lang.parser import parse_ast

__all__ = ["Spec", "parse_spec", "lower", "load_problems", "read_source", "parse_ast",
           "MAX_SPEC_BYTES"]

_SUFFIXES = (".ivs", ".vnnlib")


def _looks_like_path(text: str) -> bool:
    return "\n" not in text and text.strip().endswith(_SUFFIXES) and ":" not in text.strip()[:-7]


MAX_SPEC_BYTES = 64 * 1024 * 1024
"""The default cap on a spec's size, 64 MiB: a larger file is refused (E101), unread."""

_CHUNK = 1 << 20


def _unreadable(file: str, why: str, help: str | None = None) -> SpecError:
    return SpecError(Diagnostic("E101", f"cannot read {file}: {why}", Span.point(file, 1, 1),
                                help=help))


def _size(n: int) -> str:
    return f"{n / 2**20:g} MiB" if n >= 2**20 and n % 2**10 == 0 else f"{n:,} bytes"


def _too_large(file: str, max_bytes: int) -> SpecError:
    return _unreadable(file, f"larger than {_size(max_bytes)}, the limit on a spec",
                       help="raise the limit with --max-spec-size BYTES (max_bytes= in Python)")


def read_stream(stream: BinaryIO, file: str, *, max_bytes: int = MAX_SPEC_BYTES) -> bytes:
    """At most ``max_bytes`` bytes of a binary stream, to its end; E101 past the cap (the
    cap holds while reading: an endless stream stops there)."""
    chunks, total = [], 0
    while True:
        chunk = stream.read(min(_CHUNK, max_bytes + 1 - total))
        if not chunk:
            return b"".join(chunks)
        chunks.append(chunk)
        total += len(chunk)
        if total > max_bytes:
            raise _too_large(file, max_bytes)


def read_file(path: str | os.PathLike, *, max_bytes: int = MAX_SPEC_BYTES) -> bytes:
    """A spec file's bytes. Only a regular file is read (a pipe, a device, a socket or a
    folder is E101, without waiting on it), and at most ``max_bytes`` of it."""
    file = os.fspath(path)
    try:  # O_NONBLOCK: a FIFO opens at once instead of waiting for a writer
        fd = os.open(file, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise SpecError(Diagnostic("E101", f"no such file: {file}", Span.point(file, 1, 1),
                                   help="check the path")) from None  # fmt: skip
    except OSError as exc:
        raise _unreadable(file, exc.strerror or str(exc)) from None
    try:
        mode = os.fstat(fd)
        if stat.S_ISDIR(mode.st_mode):
            raise _unreadable(file, "it is a folder", help="give the path of a spec file")
        if not stat.S_ISREG(mode.st_mode):
            raise _unreadable(file, "not a regular file (a pipe, a device or a socket)",
                              help="give a regular file (on the command line, '-' reads "
                                   "standard input)")
        if mode.st_size > max_bytes:
            raise _too_large(file, max_bytes)
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        handle = open(fd, "rb", buffering=0)  # noqa: SIM115 - closed below
    except BaseException:
        os.close(fd)
        raise
    with handle:
        try:
            return read_stream(handle, file, max_bytes=max_bytes)
        except OSError as exc:
            raise _unreadable(file, exc.strerror or str(exc)) from None


def decode(data: bytes, file: str) -> str:
    """A spec's bytes as text (UTF-8, a BOM dropped); E102 at the first bad byte."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise SpecError(Diagnostic(
            "E102", f"{file} is not UTF-8 text (byte 0x{data[exc.start]:02x})",
            Span.point(file, line, column), help="save the file as UTF-8",
        )) from None  # fmt: skip


def read_source(source: str | os.PathLike, *,
                max_bytes: int = MAX_SPEC_BYTES) -> tuple[str, str]:
    """(text, file name): a path (or a str naming something that exists: a pipe or a folder
    is then refused, not parsed as text) is read, see :func:`read_file`; other text is text."""
    if isinstance(source, str) and not os.path.exists(source) and not _looks_like_path(source):
        return source, "<string>"
    file = str(source)
    return decode(read_file(source, max_bytes=max_bytes), file), file


def parse_spec(source: str | os.PathLike, *, max_bytes: int = MAX_SPEC_BYTES) -> Spec:
    """Parse and check a spec: a path, a str naming an existing file, or spec text."""
    text, file = read_source(source, max_bytes=max_bytes)
    return check(parse_ast(text, file), text, file)


def load_problems(source, n_inputs: int | None = None, n_outputs: int | None = None, *,
                  max_bytes: int = MAX_SPEC_BYTES) -> list:
    """Problems from a path (.ivs or .vnnlib), spec text, a Spec, or builder properties;
    a file over ``max_bytes`` is E101."""
    from ivspec.lang.build import Property, build_spec

    if isinstance(source, Spec):
        return lower(source, n_inputs, n_outputs)
    if isinstance(source, Property):
        return lower(build_spec(source), n_inputs, n_outputs)
    if isinstance(source, Sequence) and not isinstance(source, str):
        return lower(build_spec(*source), n_inputs, n_outputs)
    text, file = read_source(source, max_bytes=max_bytes)
    if file.endswith(".vnnlib"):
        from ivspec.lang.vnnlib import parse_vnnlib

        return parse_vnnlib(text, file, n_inputs, n_outputs)
    return lower(check(parse_ast(text, file), text, file), n_inputs, n_outputs)
