"""Errors and diagnostics shared by every part of ivspec.

A user mistake (a malformed spec, an unsupported model, a spec that does not
fit its model) is an :class:`IvspecError` carrying one or more
:class:`Diagnostic`. The CLI renders them like ruff does::

    props.ivs:12:5: error[E203]: unknown output 'y12'
      12 |     x0 in [1, 1] => y12 < y0
         |                     ^^^
      help: outputs are y0..y11

and exits with code 3. Library code raises; only ``ivspec.cli`` prints.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Mapping
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Span:
    """A region of a source file; lines and columns count from 1, ends are inclusive."""

    file: str
    line: int
    column: int
    end_line: int
    end_column: int

    @classmethod
    def point(cls, file: str, line: int, column: int) -> Span:
        return cls(file, line, column, line, column)


class Severity(enum.Enum):
    ERROR = "error"
    WARNING = "warning"


@dataclass(frozen=True, slots=True)
class Diagnostic:
    """One finding about an input file: a stable code, a message, where, and a hint."""

    code: str
    """Stable identifier, e.g. ``E203``; documented in docs/language.md."""
    message: str
    span: Span | None = None
    severity: Severity = Severity.ERROR
    help: str | None = None

    def render(self, source: str | None = None) -> str:
        """Text for a terminal: ``file:line:col: error[CODE]: message``, the line, a caret."""
        where = ""
        if self.span is not None:
            where = f"{self.span.file}:{self.span.line}:{self.span.column}: "
        lines = [f"{where}{self.severity.value}[{self.code}]: {self.message}"]
        if self.span is not None and source is not None:
            src_lines = source.splitlines()
            if 1 <= self.span.line <= len(src_lines):
                text = src_lines[self.span.line - 1].replace("\t", " ")
                number = str(self.span.line)
                pad = " " * len(number)
                if self.span.end_line == self.span.line:
                    width = max(1, self.span.end_column - self.span.column + 1)
                else:
                    width = max(1, len(text) - self.span.column + 1)
                caret = " " * (self.span.column - 1) + "^" * width
                lines.append(f"  {number} | {text}")
                lines.append(f"  {pad} | {caret}")
        if self.help:
            lines.append(f"  help: {self.help}")
        return "\n".join(lines)


def in_source_order(diagnostics: Iterable[Diagnostic]) -> list[Diagnostic]:
    """The diagnostics without repeats, sorted by where they point (unplaced ones first)."""
    unique = list(dict.fromkeys(diagnostics))  # Diagnostic is frozen, so hashable
    return sorted(unique, key=lambda d: (d.span.line, d.span.column) if d.span else (0, 0))


class IvspecError(Exception):
    """A user-facing error: bad input, never a bug. Carries every diagnostic found."""

    def __init__(
        self,
        diagnostics: Iterable[Diagnostic] | Diagnostic | str,
        sources: Mapping[str, str] | None = None,
        *,
        code: str = "E000",
    ) -> None:
        """``diagnostics`` may be a plain message, which becomes one with ``code``."""
        if isinstance(diagnostics, str):
            diagnostics = [Diagnostic(code, diagnostics)]
        elif isinstance(diagnostics, Diagnostic):
            diagnostics = [diagnostics]
        self.diagnostics: tuple[Diagnostic, ...] = tuple(diagnostics)
        self.sources: dict[str, str] = dict(sources or {})
        super().__init__("\n".join(d.message for d in self.diagnostics))

    def render(self) -> str:
        return "\n".join(
            d.render(self.sources.get(d.span.file) if d.span else None) for d in self.diagnostics
        )


class SpecError(IvspecError):
    """A property file (.ivs or .vnnlib) is malformed, or does not fit the model."""


class ModelError(IvspecError):
    """An ONNX model cannot be read, uses something unsupported, or disagrees with onnxruntime."""
