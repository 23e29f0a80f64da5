"""The checked model: :class:`Spec`, its :class:`Group` declarations and its
:class:`CheckedProperty` properties; and the limits on what one file may make."""

from __future__ import annotations

from dataclasses import dataclass, field

from ivspec.errors import Diagnostic, Span
from ivspec.lang import ast
from ivspec.problem import Atom, Formula, leaves

MAX_BOXES = 4096
"""A precondition whose ``or``s distribute into more boxes than this is an error (E314)."""
MAX_ELEMENTS = 1_000_000
"""The most input (or output) elements a file may declare, all groups together (E321)."""
MAX_INSTANCES = 100_000
"""The most properties the families of a file may make, all together (E321)."""
MAX_FILE_BOXES = 250_000
"""The boxes all the properties of a file may make together (E321), beyond one per
``BYTES_PER_BOX`` bytes of its text: families times the boxes of their preconditions
multiply, and checking costs time in proportion, so a short file could otherwise take hours
while a long one of plain properties (a box takes at least that many bytes to write) is
always within it. Checking stays linear in the size of the text."""
BYTES_PER_BOX = 4
MAX_BOUNDS = 20_000_000
"""Box bounds (boxes times inputs) a file may make beyond ``BYTES_PER_BOX`` per byte."""


@dataclass(frozen=True, slots=True)
class Group:
    """A declared input or output group."""

    name: str
    size: int | None
    """None for a scalar (a bare name)."""
    kind: str
    """"input" or "output"."""
    offset: int
    """Flat index of its first element."""
    domains: tuple[tuple[float, float], ...] | None = None
    """Per element (lo, hi) in raw units; None when the group has no domain."""
    scales: tuple[tuple[float, float], ...] | None = None
    """Per element (factor, offset): network = factor * raw + offset; None when not scaled."""
    span: Span | None = field(default=None, compare=False)

    @property
    def length(self) -> int:
        return 1 if self.size is None else self.size

    def element(self, i: int) -> str:
        return self.name if self.size is None else f"{self.name}{i}"

    def describe(self) -> str:
        if self.size is None:
            return self.name
        return f"{self.name}0..{self.name}{self.size - 1}"


@dataclass(frozen=True, slots=True)
class CheckedProperty:
    """One property after family expansion, typed and judged; raw units."""

    name: str
    doc: str
    boxes: tuple[tuple[tuple[float, ...], tuple[float, ...]], ...]
    """Each box (lo, hi) over all input elements in flat order."""
    post: Formula
    """The postcondition in negation normal form over :class:`~ivspec.problem.Atom` (raw
    output units), constant atoms folded away."""
    span: Span | None = field(default=None, compare=False)
    written: tuple[tuple[Formula, Span], ...] = field(default=(), compare=False)
    """Each comparison of the postcondition, in order: its formula (before ``not`` flips
    it) and where it is written."""

    def atom_spans(self) -> dict[Atom, Span]:
        """Where each atom of ``post`` is written: the first comparison that makes it, or
        else the first whose negation (a ``not`` around it) does."""
        spans: dict[Atom, Span] = {}
        for f, span in self.written:
            for atom in leaves(f):
                spans.setdefault(atom, span)
        for f, span in self.written:
            for atom in leaves(f):
                spans.setdefault(atom.negate(), span)
        return spans


@dataclass(frozen=True)
class Spec:
    """A parsed and checked ``.ivs`` file. Equality compares the syntax tree only."""

    ast: ast.SpecFile
    inputs: tuple[Group, ...] = field(default=(), compare=False)
    outputs: tuple[Group, ...] = field(default=(), compare=False)
    properties: tuple[CheckedProperty, ...] = field(default=(), compare=False)
    warnings: tuple[Diagnostic, ...] = field(default=(), compare=False)
    source: str | None = field(default=None, compare=False)
    """The text the spec was parsed from (None when built in code)."""
    file: str = field(default="<string>", compare=False)

    @property
    def n_inputs(self) -> int:
        return sum(g.length for g in self.inputs)

    @property
    def n_outputs(self) -> int:
        return sum(g.length for g in self.outputs)

    def input_names(self) -> tuple[str, ...]:
        return tuple(g.element(i) for g in self.inputs for i in range(g.length))

    def output_names(self) -> tuple[str, ...]:
        return tuple(g.element(i) for g in self.outputs for i in range(g.length))

    def __str__(self) -> str:
        from ivspec.lang.format import format_spec

        return format_spec(self.ast, self.source)
