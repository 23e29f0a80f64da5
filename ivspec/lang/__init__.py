"""The ``.ivs`` property language: text -> AST -> checked Spec -> Problem.

A spec comes as text or as a file, and each has its own function (as lark's ``Lark(text)``
and ``Lark.open(path)``): ``parse_spec(text)`` / ``open_spec(path)`` parse and check,
``load_problems(source)`` / ``open_problems(path)`` also lower, one Problem per property.
``load_problems`` takes spec text, a Spec or builder properties; ``open_problems`` a
``.ivs`` or ``.vnnlib`` file.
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

__all__ = [
    "Spec",
    "parse_spec",
    "open_spec",
    "lower",
    "load_problems",
    "open_problems",
    "parse_ast",
    "MAX_SPEC_BYTES",
]

TEXT_NAME = "<string>"
"""The file name of diagnostics in spec text given as a string."""

MAX_SPEC_BYTES = 64 * 1024 * 1024
"""The default cap on a spec's size, 64 MiB: a larger file is refused (E101), unread."""

_CHUNK = 1 << 20


def _unreadable(file: str, why: str, help: str | None = None) -> SpecError:
    return SpecError(
        Diagnostic("E101", f"cannot read {file}: {why}", Span.point(file, 1, 1), help=help)
    )


def _size(n: int) -> str:
    return f"{n / 2**20:g} MiB" if n >= 2**20 and n % 2**10 == 0 else f"{n:,} bytes"


def _too_large(file: str, max_bytes: int) -> SpecError:
    return _unreadable(
        file,
        f"larger than {_size(max_bytes)}, the limit on a spec",
        help="raise the limit with --max-spec-size BYTES (max_bytes= in Python)",
    )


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
            raise _unreadable(
                file,
                "not a regular file (a pipe, a device or a socket)",
                help="give a regular file (on the command line, '-' reads standard input)",
            )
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


def _read_text(path: str | os.PathLike, max_bytes: int) -> tuple[str, str]:
    """(text, file name) of a spec file, see :func:`read_file`."""
    file = os.fspath(path)
    return decode(read_file(file, max_bytes=max_bytes), file), file


def parse_spec(text: str, file: str = TEXT_NAME) -> Spec:
    """Parse and check spec text; ``file`` names it in diagnostics."""
    if not isinstance(text, str):
        raise TypeError(
            f"parse_spec takes spec text, not {type(text).__name__}; open_spec(path) reads a file"
        )
    return check(parse_ast(text, file), text, file)


def open_spec(path: str | os.PathLike, *, max_bytes: int = MAX_SPEC_BYTES) -> Spec:
    """Parse and check a ``.ivs`` file (at most ``max_bytes`` of it, see :func:`read_file`)."""
    return parse_spec(*_read_text(path, max_bytes))


def load_problems(
    source,
    n_inputs: int | None = None,
    n_outputs: int | None = None,
    *,
    head: str | None = None,
) -> list:
    """Problems for these sizes from ``.ivs`` text, a Spec, or builder properties (one, or
    a sequence of them). ``head``: the network's final Softmax or LogSoftmax, if any
    (``Network.head``): an atom it does not decide is M008 at the atom."""
    from ivspec.lang.build import Property, build_spec

    match source:
        case Spec():
            spec = source
        case Property():
            spec = build_spec(source)
        case str():
            spec = parse_spec(source)
        case Sequence():
            spec = build_spec(*source)
        case _:
            raise TypeError(
                f"load_problems takes spec text, a Spec or builder properties, "
                f"not {type(source).__name__}; open_problems(path) reads a file"
            )
    return lower(spec, n_inputs, n_outputs, head)


def open_problems(
    path: str | os.PathLike,
    n_inputs: int | None = None,
    n_outputs: int | None = None,
    *,
    max_bytes: int = MAX_SPEC_BYTES,
    head: str | None = None,
) -> list:
    """Problems for these sizes from a spec file: VNN-LIB if its name ends in ``.vnnlib``,
    else ``.ivs``; a file over ``max_bytes`` is E101; ``head`` as in :func:`load_problems`."""
    text, file = _read_text(path, max_bytes)
    if file.endswith(".vnnlib"):
        from ivspec.lang.vnnlib import parse_vnnlib

        return parse_vnnlib(text, file, n_inputs, n_outputs, head=head)
    return lower(parse_spec(text, file), n_inputs, n_outputs, head)
