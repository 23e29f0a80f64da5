"""The semantic check: a :class:`SpecFile` -> a checked :class:`Spec`.

Resolves names, evaluates constants, expands families, types PRE (a union of
boxes over inputs, raw units) and POST (a formula in negation normal form over
linear atoms on outputs, raw units), and judges each box against the domains.
Every diagnostic is collected; errors raise one :class:`SpecError` at the end,
warnings stay on ``Spec.warnings``. Codes are listed in docs/language.md.
"""

from __future__ import annotations

import difflib
import itertools
import math
import re
import sys
from dataclasses import dataclass, field
from typing import Union

from ivspec.errors import Diagnostic, Severity, Span, SpecError, in_source_order
from ivspec.lang import ast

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

# ---- the checked model ----------------------------------------------------------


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
class LinAtom:
    """``sum(c * y[i]) + const > 0`` (``>= 0`` when not strict), raw output units."""

    terms: tuple[tuple[int, float], ...]
    const: float
    strict: bool

    def negate(self) -> LinAtom:
        return LinAtom(tuple((i, -c) for i, c in self.terms), -self.const, not self.strict)

    @property
    def constant(self) -> bool | None:
        """The atom's truth when it involves no output (``terms`` empty), else None."""
        if self.terms:
            return None
        return self.const > 0 if self.strict else self.const >= 0


TRUE = LinAtom((), 1.0, True)
"""The constant-true atom (``1 > 0``): what a formula folds to when it always holds."""
FALSE = LinAtom((), 0.0, True)
"""The constant-false atom (``0 > 0``)."""


@dataclass(frozen=True, slots=True)
class FAnd:
    children: tuple[Formula, ...]


@dataclass(frozen=True, slots=True)
class FOr:
    children: tuple[Formula, ...]


Formula = Union[LinAtom, FAnd, FOr]  # noqa: UP007 - FAnd refers to it by name


def negate(f: Formula) -> Formula:
    """The negation, kept in negation normal form."""
    if isinstance(f, LinAtom):
        return f.negate()
    kids = tuple(negate(c) for c in f.children)
    return FOr(kids) if isinstance(f, FAnd) else FAnd(kids)


def conj(parts: list[Formula]) -> Formula:
    return parts[0] if len(parts) == 1 else FAnd(tuple(parts))


def disj(parts: list[Formula]) -> Formula:
    return parts[0] if len(parts) == 1 else FOr(tuple(parts))


def fold(f: Formula) -> Formula:
    """``f`` with its constant atoms folded away: either :data:`TRUE`, :data:`FALSE`, or a
    formula in which no atom is constant. The meaning is unchanged."""
    if isinstance(f, LinAtom):
        truth = f.constant
        return f if truth is None else (TRUE if truth else FALSE)
    is_and = isinstance(f, FAnd)
    absorbing, neutral = (FALSE, TRUE) if is_and else (TRUE, FALSE)
    kids = []
    for child in f.children:
        c = fold(child)
        if c == absorbing:
            return absorbing
        if c != neutral:
            kids.append(c)
    if not kids:
        return neutral
    return conj(kids) if is_and else disj(kids)


@dataclass(frozen=True, slots=True)
class CheckedProperty:
    """One property after family expansion, typed and judged; raw units."""

    name: str
    doc: str
    boxes: tuple[tuple[tuple[float, ...], tuple[float, ...]], ...]
    """Each box (lo, hi) over all input elements in flat order."""
    post: Formula
    action: int | None = None
    """k when POST says "action k is never chosen"."""
    span: Span | None = field(default=None, compare=False)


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


# ---- values during evaluation --------------------------------------------------


@dataclass(frozen=True)
class _Const:
    value: float


@dataclass(frozen=True)
class _Interval:
    lo: float
    hi: float


@dataclass(frozen=True)
class _Elems:
    """Elements of one kind: one element, a range, a group or a list."""

    kind: str
    indices: tuple[int, ...]
    single: bool


@dataclass(frozen=True)
class _Lin:
    kind: str
    terms: dict
    const: float


@dataclass(frozen=True)
class _Quant:
    kind: str  # "any" | "all"
    indices: tuple[int, ...]
    elem_kind: str = "output"


@dataclass(frozen=True)
class _Decision:
    kind: str
    among: tuple[int, ...] | None = None
    """The outputs it chooses from; None for all of them."""


_Value = _Const | _Interval | _Elems | _Lin | _Quant | _Decision


def _num(v: float) -> str:
    if isinstance(v, int) and abs(v) >= 1e15:  # written as digits, maybe past the float range
        digits = str(abs(v))
        return f"{'-' if v < 0 else ''}{digits[0]}.{digits[1:6]}e+{len(digits) - 1}"
    if float(v).is_integer() and abs(v) < 1e15:
        return str(int(v))
    return repr(float(v))


class _Bail(Exception):
    """An error was recorded; abandon the current property."""


_FAILED = _Const(math.nan)
"""The value of a ``let`` whose definition had an error (already reported)."""


class _Checker:
    def __init__(self, spec_file: ast.SpecFile, file: str, size: int = 0) -> None:
        """``size``: the length of the file's text, which raises the box budget."""
        self.file = file
        self.max_boxes = MAX_FILE_BOXES + size // BYTES_PER_BOX
        self.max_bounds = MAX_BOUNDS + size * BYTES_PER_BOX
        self.ast = spec_file
        self.diagnostics: list[Diagnostic] = []
        self.groups: dict[str, Group] = {}
        self.lets: dict[str, ast.Let] = {}
        """Constants by name; evaluated when first used, so their order does not matter."""
        self.let_values: dict[str, _Const | _Interval | None] = {}
        self.env: dict[str, int] = {}
        self.inputs: list[Group] = []
        self.outputs: list[Group] = []
        self.properties: list[CheckedProperty] = []
        self.property_names: dict[str, Span | None] = {}
        self.broken: set[str] = set()
        """Groups whose declaration had an error: uses of them report nothing more."""
        self.instances = 0
        """Properties the families made so far; -1 once past MAX_INSTANCES or MAX_BOUNDS
        (reported): no more properties are made or checked."""
        self.boxes = 0
        """Boxes of the properties checked so far (at most ``max_boxes``)."""

    # -- diagnostics
    def error(self, code: str, message: str, node=None, help: str | None = None) -> None:
        span = getattr(node, "span", None) if not isinstance(node, Span) else node
        self.diagnostics.append(Diagnostic(code, message, span, Severity.ERROR, help))

    def warn(self, code: str, message: str, node=None, help: str | None = None) -> None:
        span = getattr(node, "span", None) if not isinstance(node, Span) else node
        self.diagnostics.append(Diagnostic(code, message, span, Severity.WARNING, help))

    def fail(self, code: str, message: str, node=None, help: str | None = None):
        self.error(code, message, node, help)
        raise _Bail

    def _where(self) -> str:
        return "".join(f" when {k} = {v}" for k, v in self.env.items())

    # -- top level
    def run(self) -> None:
        for stmt in self.ast.statements:  # constants are named first, evaluated on use
            if isinstance(stmt, ast.Let):
                self.define_let(stmt)
        for stmt in self.ast.statements:
            if isinstance(stmt, (ast.Inputs, ast.Outputs)):
                for decl in stmt.groups:
                    self.declare(decl, "input" if isinstance(stmt, ast.Inputs) else "output")
        self.check_ambiguity()
        for name in self.lets:
            try:
                self.let_value(name)
            except _Bail:
                pass
        for stmt in self.ast.statements:
            if isinstance(stmt, (ast.Property, ast.Family)):
                self.statement(stmt)

    def declare(self, decl: ast.GroupDecl, kind: str) -> None:
        if decl.name in self.groups:
            self.error("E202", f"'{decl.name}' is declared twice", decl,
                       help="each group is declared once")  # fmt: skip
            return
        if decl.name in self.lets:
            spans = [s for s in (decl.span, self.lets[decl.name].span) if s is not None]
            later = max(spans, key=lambda s: (s.line, s.column)) if spans else None
            self.error("E202", f"'{decl.name}' is already defined", later,
                       help="groups, constants and family variables share one namespace")
            self.broken.add(decl.name)
            return
        family = self.inputs if kind == "input" else self.outputs
        offset = sum(g.length for g in family)
        size = None
        try:
            if decl.size is not None:
                size = self.integer(decl.size, "a group size", minimum=1)
        except _Bail:
            self.broken.add(decl.name)  # uses of it would only repeat the error
            return
        n = 1 if size is None else size
        if offset + n > MAX_ELEMENTS:
            self.error("E321", f"the {kind}s would have {offset + n:,} elements, more than the "
                       f"{MAX_ELEMENTS:,} allowed", decl.size or decl,
                       help="no network this tool checks has that many; is the size a typo?")
            self.broken.add(decl.name)
            return
        try:
            domains = scales = None
            if decl.domain is not None:
                domains = tuple((iv.lo, iv.hi) for iv in self.intervals(decl.domain, n))
            if decl.scale is not None:
                targets = self.intervals(decl.scale, n)
                if domains is None:
                    self.fail("E315", f"'{decl.name}' is scaled but has no domain", decl.scale,
                              help="write the raw domain first: name[n] in [lo, hi] -> [a, b]")
                scales = []
                for (lo, hi), target in zip(domains, targets, strict=True):
                    if hi == lo or target.hi == target.lo:
                        self.fail("E315", f"the scaling of '{decl.name}' is degenerate",
                                  decl.scale, help="both intervals need two different ends")
                    factor = (target.hi - target.lo) / (hi - lo)
                    shift = target.lo - factor * lo
                    if not (math.isfinite(factor) and factor != 0 and math.isfinite(shift)):
                        self.fail("E315", f"the scaling of '{decl.name}' overflows (its factor "
                                  f"is {factor:g})", decl.scale,
                                  help="the two intervals' widths must have a finite, non-zero "
                                  "ratio")  # fmt: skip
                    scales.append((factor, shift))
                scales = tuple(scales)
        except _Bail:
            domains = scales = None
            self.broken.add(decl.name)
        group = Group(decl.name, size, kind, offset, domains, scales, span=decl.span)
        self.groups[decl.name] = group
        family.append(group)

    def check_ambiguity(self) -> None:
        for a, b in itertools.permutations(self.groups.values(), 2):
            if b.name.startswith(a.name) and b.name[len(a.name):].isdigit() and a.size is not None:
                self.error("E204", f"groups '{a.name}' and '{b.name}' make '{b.name}' ambiguous",
                           b, help=f"'{b.name}' could be element {b.name[len(a.name):]} of "
                           f"'{a.name}'; rename one of the groups")  # fmt: skip

    def define_let(self, stmt: ast.Let) -> None:
        if stmt.name in self.lets:
            self.error("E202", f"'{stmt.name}' is already defined", stmt,
                       help="groups, constants and family variables share one namespace")
            return
        self.lets[stmt.name] = stmt

    def let_value(self, name: str) -> _Const | _Interval:
        if name in self.let_values:
            value = self.let_values[name]
            if value is None:
                self.fail("E318", f"'{name}' is defined in terms of itself", self.lets[name])
            if value is _FAILED:  # its error is already reported: no follow-on
                raise _Bail
            return value
        stmt = self.lets[name]
        self.let_values[name] = None  # in progress: meeting it again is a cycle
        saved, self.env = self.env, {}  # a constant never sees family variables
        try:
            value = self.value(stmt.value)
            if not isinstance(value, (_Const, _Interval)):
                self.fail("E318", f"'{name}' is not a constant", stmt.value,
                          help="a let names a number or an interval [a, b]")
        except _Bail:
            self.let_values[name] = _FAILED
            raise
        finally:
            self.env = saved
        self.let_values[name] = value
        return value

    def statement(self, stmt: ast.Property | ast.Family) -> None:
        if isinstance(stmt, ast.Property):
            try:
                self.property(stmt)
            except _Bail:
                pass
            return
        if stmt.var in self.groups or stmt.var in self.lets or stmt.var in self.env:
            self.error("E202", f"family variable '{stmt.var}' is already defined", stmt,
                       help="groups, constants and family variables share one namespace")
            return
        dom = stmt.domain
        if not isinstance(dom, ast.Range):
            self.error("E318", "a family runs over a range of integers, like 0..5", dom)
            return
        try:
            lo = self.integer(dom.lo, "a family bound")
            hi = self.integer(dom.hi, "a family bound")
        except _Bail:
            return
        if self.instances < 0:  # the limit was hit and reported: make nothing more
            return
        self.instances += max(0, hi - lo + 1)
        if self.instances > MAX_INSTANCES:
            self.instances = -1
            self.error("E321", f"the families make more than {MAX_INSTANCES:,} properties", dom,
                       help="split the file, or use shorter ranges")
            return
        if hi < lo:
            self.warn("W303", f"the family over {stmt.var} in {lo}..{hi} makes no property", dom,
                      help="the range is inclusive and runs upwards")  # fmt: skip
        for v in range(lo, hi + 1):
            if self.instances < 0:
                return
            self.env[stmt.var] = v
            try:
                self.statement(stmt.body)
            finally:
                del self.env[stmt.var]

    # -- constants
    def integer(self, expr: ast.Expr, what: str, minimum: int = 0) -> int:
        v = self.value(expr)
        if not isinstance(v, _Const):
            self.fail("E318", f"{what} must be a constant integer", expr)
        if not float(v.value).is_integer() or v.value < minimum:
            bound = "positive" if minimum == 1 else "non-negative"
            self.fail("E312", f"{what} must be a {bound} integer, not {_num(v.value)}", expr)
        return int(v.value)

    def intervals(self, expr: ast.Expr, n: int) -> list[_Interval]:
        """One interval for every element, or a list [[a, b], ...] of n intervals."""
        if isinstance(expr, ast.ListExpr) and expr.items and all(
            isinstance(i, ast.ListExpr) or isinstance(self.value(i), _Interval)
            for i in expr.items
        ) and not expr.excepts:  # fmt: skip
            out = [self.interval(i) for i in expr.items]
            if len(out) != n:
                self.fail("E303", f"expected {n} intervals, one per element, found {len(out)}",
                          expr)  # fmt: skip
            return out
        return [self.interval(expr)] * n

    def interval(self, expr: ast.Expr) -> _Interval:
        v = self.value(expr)
        if isinstance(v, _Interval):
            return v
        found = {_Const: "a number"}.get(type(v), "elements")
        self.fail("E303", f"expected an interval [a, b], found {found}", expr)

    # -- names
    def name_text(self, name: ast.Name) -> str:
        out = []
        for part in name.parts:
            if isinstance(part, str):
                out.append(part)
            else:
                v = self.value(part)
                if not isinstance(v, _Const) or not float(v.value).is_integer():
                    self.fail("E318", "a template {...} must be an integer", part)
                out.append(str(int(v.value)))
        return "".join(out)

    def known_names(self) -> list[str]:
        names = [*self.groups, *self.lets, *self.env]
        for g in self.groups.values():
            names += [g.element(i) for i in range(min(g.length, 64))]
        return names

    def unknown(self, text: str, node) -> None:
        m = re.fullmatch(r"(.*?)\d*", text)
        if text in self.broken or (m and m.group(1) in self.broken):
            raise _Bail  # a failed declaration, already reported
        close = difflib.get_close_matches(text, self.known_names(), n=1)
        hint = f"did you mean '{close[0]}'?" if close else None
        if hint is None and self.groups:
            hint = "declared: " + ", ".join(g.describe() for g in self.groups.values())
        self.fail("E201", f"unknown name '{text}'", node, help=hint)

    def element(self, group: Group, index: float, node, templated: bool) -> int:
        where = self._where() if templated else ""
        if not isinstance(index, int) and not float(index).is_integer():
            self.fail("E312", f"an index must be an integer, not {_num(index)}{where}", node)
        if index < 0 or index >= group.length:
            code = "E205" if templated and self.env else "E203"
            family = self.inputs if group.kind == "input" else self.outputs
            listed = ", ".join(g.describe() for g in family)
            if group.size is None:
                what = f"{group.kind} '{group.name}'"
            elif abs(index) < 1e15:  # an index a person could have meant: name the element
                what = f"{group.kind} '{group.name}{int(index)}'"
            else:
                what = f"{group.kind} index {_num(index)} of '{group.name}'"
            self.fail(code, f"unknown {what}{where} ({group.kind}s are {listed})", node)
        return group.offset + int(index)

    def ref(self, ref: ast.Ref) -> _Value:
        templated = not ref.name.is_plain or (
            ref.index is not None and _mentions(ref.index, self.env)
        )
        text = self.name_text(ref.name)
        if ref.index is not None:
            group = self.groups.get(text)
            if group is None:
                self.unknown(text, ref.name)
            if group.size is None:
                self.fail("E203", f"'{text}' is a single element and takes no index", ref.index)
            if isinstance(ref.index, ast.Range):
                lo = self.value(ref.index.lo)
                hi = self.value(ref.index.hi)
                if not (isinstance(lo, _Const) and isinstance(hi, _Const)):
                    self.fail("E318", "an index range is two constant integers", ref.index)
                a = self.element(group, lo.value, ref, templated)
                b = self.element(group, hi.value, ref, templated)
                if b < a:
                    self.fail("E317", f"the range {text}[{_num(lo.value)}..{_num(hi.value)}] "
                              "runs backwards", ref.index)  # fmt: skip
                return _Elems(group.kind, tuple(range(a, b + 1)), False)
            idx = self.value(ref.index)
            if not isinstance(idx, _Const):
                self.fail("E318", "an index must be a constant integer", ref.index)
            return _Elems(group.kind, (self.element(group, idx.value, ref, templated),), True)
        if text in self.env:
            return _Const(float(self.env[text]))
        if text in self.lets:
            return self.let_value(text)
        if text in self.groups:
            g = self.groups[text]
            return _Elems(g.kind, tuple(range(g.offset, g.offset + g.length)), g.size is None)
        m = re.fullmatch(r"(.*?)(-?\d+)", text)
        if m and m.group(1) in self.groups and self.groups[m.group(1)].size is not None:
            g = self.groups[m.group(1)]
            return _Elems(g.kind, (self.element(g, int(m.group(2)), ref, templated),), True)
        self.unknown(text, ref)

    # -- expressions
    def value(self, e: ast.Expr) -> _Value:
        if isinstance(e, ast.Num):
            try:
                number = float(e.value)
            except OverflowError:  # an integer written with more than 308 digits
                number = math.inf
            if not math.isfinite(number):
                self.fail("E322", "the number is too large (it is not finite)", e,
                          help=f"numbers go up to about {sys.float_info.max:.3g}")
            return _Const(number)
        if isinstance(e, ast.Ref):
            return self.ref(e)
        if isinstance(e, ast.Brace):
            return self.value(e.expr)
        if isinstance(e, ast.Neg):
            v = self.linear(e.operand)
            if isinstance(v, _Const):
                return _Const(-v.value)
            return _Lin(v.kind, {i: -c for i, c in v.terms.items()}, -v.const)
        if isinstance(e, ast.Sum):
            return self.sum(e)
        if isinstance(e, ast.BinOp):
            return self.binop(e)
        if isinstance(e, ast.ListExpr):
            return self.list_value(e)
        if isinstance(e, ast.Quant):
            indices, kind = self.elements(e.items, e.excepts, e)
            return _Quant(e.kind, indices, kind)
        if isinstance(e, ast.Decision):
            if not e.items:
                return _Decision(e.kind)
            among, kind = self.elements(e.items, e.excepts, e)
            if kind != "output":
                self.fail("E313", f"{e.kind}(...) chooses among outputs", e)
            return _Decision(e.kind, among)
        if isinstance(e, ast.Range):
            self.fail("E302", "a range is not a number", e,
                      help="ranges go in lists [...], any(...), all(...) or before 'in'")
        self.fail("E302", "a condition is not a number", e)

    def linear(self, e: ast.Expr) -> _Const | _Lin:
        """A number or a linear form over elements (one element counts)."""
        v = self.value(e)
        if isinstance(v, _Const | _Lin):
            return v
        if isinstance(v, _Elems) and len(v.indices) == 1:
            return _Lin(v.kind, {v.indices[0]: 1.0}, 0.0)
        if isinstance(v, _Interval):
            self.fail("E302", "an interval where a number belongs", e,
                      help="compare with each end, or use 'in [a, b]'")
        if isinstance(v, _Elems):
            self.fail("E302", "several elements where one number belongs", e,
                      help="use any(...) or all(...) to compare a list")
        if isinstance(v, _Quant):
            self.fail("E302", f"{v.kind}(...) must stand alone on one side of a comparison", e)
        self.fail("E313", f"{v.kind} is compared with '==', '!=', 'in' or 'not in' only", e)

    def finite(self, v: _Const | _Lin, e: ast.Expr) -> _Const | _Lin:
        numbers = [v.value] if isinstance(v, _Const) else [v.const, *v.terms.values()]
        if not all(map(math.isfinite, numbers)):
            self.fail("E322", "the arithmetic overflows (the result is not finite)", e,
                      help=f"numbers go up to about {sys.float_info.max:.3g}")
        return v

    def sum(self, e: ast.Sum) -> _Const | _Lin:
        """The terms added left to right, in one pass (a chain is one node)."""
        first = self.linear(e.terms[0])
        kind = "" if isinstance(first, _Const) else first.kind
        terms = {} if isinstance(first, _Const) else dict(first.terms)
        const = first.value if isinstance(first, _Const) else first.const
        for op, node in zip(e.ops, e.terms[1:], strict=True):
            b = _as_lin(self.linear(node))
            if kind and b.kind and b.kind != kind:
                self.fail("E305", "inputs and outputs cannot be mixed in one expression", e)
            kind = kind or b.kind
            sign = 1.0 if op == "+" else -1.0
            for i, c in b.terms.items():
                terms[i] = terms.get(i, 0.0) + sign * c
            const += sign * b.const
        return self.finite(_Lin(kind, terms, const) if kind else _Const(const), e)

    def binop(self, e: ast.BinOp) -> _Const | _Lin:
        return self.finite(self._binop(e), e)

    def _binop(self, e: ast.BinOp) -> _Const | _Lin:
        a, b = self.linear(e.left), self.linear(e.right)
        if isinstance(a, _Const) and isinstance(b, _Const):
            if e.op == "/" and b.value == 0:
                self.fail("E308", "division by zero", e.right)
            x, y = a.value, b.value
            return _Const(x * y if e.op == "*" else x / y)
        if e.op == "*":
            if isinstance(a, _Lin) and isinstance(b, _Lin):
                self.fail("E308", "a product of two elements is not linear", e)
            k, lin = (a.value, b) if isinstance(a, _Const) else (b.value, a)
            return _Lin(lin.kind, {i: k * c for i, c in lin.terms.items()}, k * lin.const)
        if isinstance(b, _Lin):
            self.fail("E308", "division by an element is not linear", e.right)
        if b.value == 0:
            self.fail("E308", "division by zero", e.right)
        return _Lin(a.kind, {i: c / b.value for i, c in a.terms.items()}, a.const / b.value)

    def list_value(self, e: ast.ListExpr) -> _Interval | _Elems:
        if not e.excepts and not any(isinstance(item, ast.Range) for item in e.items):
            values = [self.value(item) for item in e.items]
            if all(isinstance(v, _Const) for v in values):
                if len(values) != 2:
                    self.fail("E303", f"an interval has two ends, found {len(values)}", e)
                lo, hi = values[0].value, values[1].value
                if lo > hi:
                    self.fail("E301", f"the interval [{_num(lo)}, {_num(hi)}] is empty", e,
                              help="write [low, high]")
                return _Interval(lo, hi)
        indices, kind = self.elements(e.items, e.excepts, e)
        return _Elems(kind, indices, False)

    def elements(self, items, excepts, node) -> tuple[tuple[int, ...], str]:
        """The flat indices a list names, in order, without repeats, less its ``except``s."""
        out: list[int] = []
        kinds: set[str] = set()
        for item in items:
            for i, kind in self.list_item(item):
                kinds.add(kind)
                if i not in out:
                    out.append(i)
        removed: set[int] = set()
        for item in excepts:
            for i, kind in self.list_item(item):
                kinds.add(kind)
                if i not in out:
                    self.warn("W304", "an excepted element is not in the list", item)
                removed.add(i)
        if len(kinds) > 1:
            self.fail("E305", "a list mixes inputs and outputs", node)
        out = [i for i in out if i not in removed]
        if not out:
            self.fail("E320", "the list is empty", node,
                      help="'except' removed every element")
        return tuple(out), kinds.pop()

    def list_item(self, item: ast.Expr) -> list[tuple[int, str]]:
        if isinstance(item, ast.Range):
            a, b = self.value(item.lo), self.value(item.hi)
            if not (isinstance(a, _Elems) and a.single and isinstance(b, _Elems) and b.single):
                self.fail("E317", "a range in a list runs between two elements, like y1..y11",
                          item)  # fmt: skip
            (i,), (j,) = a.indices, b.indices
            if a.kind != b.kind or not self.same_group(i, j, a.kind):
                self.fail("E317", "a range runs within one group", item)
            if j < i:
                self.fail("E317", "the range runs backwards", item)
            return [(k, a.kind) for k in range(i, j + 1)]
        v = self.value(item)
        if isinstance(v, _Elems):
            return [(i, v.kind) for i in v.indices]
        self.fail("E302", "a list holds elements, not numbers", item,
                  help="name elements only, like [y1, y2]; to compare with a number, "
                  "write it beside the list: 'y0 < [y1, y2] or y0 < 3'")

    def same_group(self, i: int, j: int, kind: str) -> bool:
        family = self.inputs if kind == "input" else self.outputs
        return any(g.offset <= i < g.offset + g.length and g.offset <= j < g.offset + g.length
                   for g in family)  # fmt: skip

    # -- properties
    def property(self, prop: ast.Property) -> None:
        name = self.name_text(prop.name)
        doc = ""
        if prop.doc is not None:
            doc = "".join(p if isinstance(p, str) else _num(self.const(p)) for p in prop.doc.parts)
        if name in self.property_names:
            self.error("E206", f"property '{name}' is defined twice", prop.name,
                       help="property names must be unique (after family expansion)")
            return
        self.property_names[name] = prop.name.span
        if self.instances < 0:  # a limit was hit and reported: check nothing more
            raise _Bail
        boxes = post = None
        try:  # PRE and POST are checked apart, so both report their errors
            boxes = self.pre(prop.pre)
        except _Bail:
            pass
        if boxes is not None:
            self.boxes += len(boxes)
            n = sum(g.length for g in self.inputs)
            over = f"{self.max_boxes:,} boxes" if self.boxes > self.max_boxes else \
                f"{self.max_bounds:,} box bounds (boxes times inputs)" \
                if self.boxes * n > self.max_bounds else None  # fmt: skip
            if over:
                self.instances = -1
                self.fail("E321", f"the properties of the file make more than {over}",
                          prop.pre, help="families times the boxes of their preconditions "
                          "multiply: split the file, or write fewer 'or's")  # fmt: skip
        post = fold(self.post(prop.post))
        if boxes is None:
            raise _Bail
        action = self.action(prop.post)
        judged = self.judge(name, boxes, prop)
        self.properties.append(CheckedProperty(name, doc, judged, post, action, span=prop.span))

    def const(self, e: ast.Expr) -> float:
        v = self.value(e)
        if not isinstance(v, _Const):
            self.fail("E318", "a docstring template must be a number", e)
        return v.value

    # PRE: a list of boxes, each {index: [lo, hi, span]}
    def pre(self, e: ast.Expr) -> list[dict]:
        if isinstance(e, ast.Or):
            boxes = [box for part in e.parts for box in self.pre(part)]
            if len(boxes) > MAX_BOXES:
                self.fail("E314", f"the precondition makes more than {MAX_BOXES} boxes", e,
                          help="split the property, or write fewer 'or's")
        elif isinstance(e, ast.And):
            boxes = self.product([self.pre(part) for part in e.parts], e)
        elif isinstance(e, ast.Not):
            boxes = self.product([self.complement(b, e) for b in self.pre(e.operand)], e)
        elif isinstance(e, ast.Member):
            iv = self.interval(e.target)
            singles = [{i: (iv.lo, iv.hi, e.span)} for i in self.pre_elements(e.items)]
            if e.negated:
                boxes = self.product([self.complement(b, e) for b in singles], e)
            else:
                boxes = self.product([[b] for b in singles], e)
        elif isinstance(e, ast.Compare):
            boxes = [self.pre_compare(e)]
        else:
            self.fail("E319", "expected a condition on inputs, like 'x0 in [0, 1]'", e)
        return boxes

    def product(self, unions: list[list[dict]], e) -> list[dict]:
        """The intersection of unions of boxes, as one union."""
        boxes: list[dict] = [{}]
        for union in unions:
            if len(boxes) * len(union) > MAX_BOXES:
                self.fail("E314", f"the precondition makes more than {MAX_BOXES} boxes", e,
                          help="split the property, or write fewer 'or's")
            boxes = [_meet(a, b) for a in boxes for b in union]
        return boxes

    def complement(self, box: dict, e) -> list[dict]:
        """The closure of the complement of one box: a union of half-spaces."""
        out = []
        for i, (lo, hi, span) in box.items():
            if lo == hi:
                self.fail("E306", "a negated equality is not a box", e,
                          help="bound the element from both sides instead")
            if math.isfinite(lo):
                out.append({i: (-math.inf, lo, span)})
            if math.isfinite(hi):
                out.append({i: (hi, math.inf, span)})
        return out

    def pre_elements(self, items) -> list[int]:
        out: list[int] = []
        for item in items:
            if isinstance(item, ast.Range):
                pairs = self.list_item(item)
            else:
                v = self.value(item)
                if isinstance(v, _Decision):
                    self.fail("E305", f"{v.kind} belongs in the postcondition", item)
                if not isinstance(v, _Elems):
                    self.fail("E306", "a precondition bounds elements one at a time", item,
                              help="write 'x0 in [a, b]', 'x0 <= c' or 'a <= x0 <= b'")
                pairs = [(i, v.kind) for i in v.indices]
            for i, kind in pairs:
                if kind != "input":
                    self.fail("E305", "outputs cannot appear in the precondition", item,
                              help="PRE bounds inputs; conditions on outputs go after '=>'")
                out.append(i)
        return out

    def pre_compare(self, e: ast.Compare) -> dict:
        values = []
        for operand in e.operands:
            v = self.value(operand)
            if isinstance(v, _Lin) and len(v.terms) == 1 and v.const == 0 and \
                    next(iter(v.terms.values())) == 1.0:  # fmt: skip
                v = _Elems(v.kind, tuple(v.terms), True)
            if isinstance(v, _Interval):
                self.fail("E302", "an interval where a number belongs", operand,
                          help="write 'x in [a, b]' for an interval")
            if isinstance(v, (_Lin, _Quant, _Decision)) or (
                isinstance(v, _Elems) and v.kind == "output"
            ):
                if isinstance(v, (_Elems, _Lin)) and v.kind == "output":
                    self.fail("E305", "outputs cannot appear in the precondition", operand,
                              help="PRE bounds inputs; conditions on outputs go after '=>'")
                self.fail("E306", "a precondition bounds elements one at a time", operand,
                          help="write 'x0 in [a, b]', 'x0 <= c' or 'a <= x0 <= b'")
            values.append(v)
        ops = e.ops
        if "!=" in ops:
            self.fail("E306", "'!=' is not allowed in a precondition", e,
                      help="a precondition is a union of boxes")
        if len(ops) == 2:
            self.chain_direction(e)
            if not (isinstance(values[1], _Elems) and isinstance(values[0], _Const)
                    and isinstance(values[2], _Const)):  # fmt: skip
                self.fail("E306", "a two-sided bound is 'a <= x <= b' with constants a and b", e)
            if ops[0] in (">", ">="):
                lo, hi = values[2].value, values[0].value
            else:
                lo, hi = values[0].value, values[2].value
            if lo > hi:
                self.fail("E301", f"the bound {_num(lo)} .. {_num(hi)} is empty", e)
            return _bound_box(values[1].indices, lo, hi, e.span)
        a, b = values
        op = ops[0]
        if isinstance(a, _Const) and isinstance(b, _Elems):
            a, b = b, a
            op = {"<": ">", "<=": ">=", ">": "<", ">=": "<=", "==": "=="}[op]
        if not (isinstance(a, _Elems) and isinstance(b, _Const)):
            self.fail("E306", "a precondition compares an input with a constant", e)
        c = b.value
        lo, hi = {"==": (c, c), "<": (-math.inf, c), "<=": (-math.inf, c),
                  ">": (c, math.inf), ">=": (c, math.inf)}[op]  # fmt: skip
        return _bound_box(a.indices, lo, hi, e.span)

    def chain_direction(self, e: ast.Compare) -> None:
        up = {"<", "<="}
        down = {">", ">="}
        if not (set(e.ops) <= up or set(e.ops) <= down):
            self.fail("E316", "a chained comparison must run one way, like 'a <= x <= b'", e)

    def judge(self, name: str, boxes: list[dict], prop: ast.Property) -> tuple:
        n = sum(g.length for g in self.inputs)
        where = prop.name
        out = []
        unbounded: list[str] = []
        dropped = 0
        for box in boxes:
            lo, hi = [0.0] * n, [0.0] * n
            empty = False
            for g in self.inputs:
                for k in range(g.length):
                    i = g.offset + k
                    a, b, span = box.get(i, (-math.inf, math.inf, None))
                    if a > b:
                        empty = True
                    if g.domains is not None:
                        da, db = g.domains[k]
                        reaches = (math.isfinite(a) and a < da) or (math.isfinite(b) and b > db)
                        if span is not None and reaches and not (b < da or a > db):
                            self.warn("W301", f"the bound on {g.element(k)} reaches outside its "
                                      f"domain [{_num(da)}, {_num(db)}] and is clipped", span)
                        a, b = max(a, da), min(b, db)
                        if a > b:
                            empty = True
                    if not (math.isfinite(a) and math.isfinite(b)) and g.element(k) not in \
                            unbounded and g.name not in self.broken:  # fmt: skip
                        unbounded.append(g.element(k))
                    lo[i], hi[i] = a, b
            if empty:
                dropped += 1
                continue
            out.append((tuple(lo), tuple(hi)))
        if dropped:  # one warning for the property, however many boxes
            what = "a box" if dropped == 1 else f"{dropped:,} boxes"
            verb = "is" if dropped == 1 else "are"
            self.warn("W302", f"{what} of property '{name}' {verb} empty and {verb} dropped",
                      prop.pre, help="its bounds contradict each other or the domain")
        if unbounded:
            listed = ", ".join(unbounded[:4]) + (", ..." if len(unbounded) > 4 else "")
            verb = "is" if len(unbounded) == 1 else "are"
            self.fail("E309", f"{listed} {verb} unbounded in property '{name}'", where,
                      help="give the group a domain (inputs x[9] in [0, 1]) or bound it in PRE")
        if not out:
            self.fail("E310", f"property '{name}' has no box left", where,
                      help="every box of its precondition is empty")
        return tuple(out)

    # POST: a formula in NNF
    def post(self, e: ast.Expr) -> Formula:
        if isinstance(e, ast.And):
            return FAnd(tuple(self.post(part) for part in e.parts))
        if isinstance(e, ast.Or):
            return FOr(tuple(self.post(part) for part in e.parts))
        if isinstance(e, ast.Not):
            return negate(self.post(e.operand))
        if isinstance(e, ast.Member):
            return self.post_member(e)
        if isinstance(e, ast.Compare):
            return self.post_compare(e)
        self.fail("E319", "expected a condition on outputs, like 'y0 < y1'", e)

    def post_member(self, e: ast.Member) -> Formula:
        parts: list[Formula] = []
        for item in e.items:
            v = self.value(item) if not isinstance(item, ast.Range) else None
            if isinstance(v, _Decision):
                target = self.value(e.target)
                if not isinstance(target, _Elems) or target.kind != "output":
                    self.fail("E313", f"{v.kind} is 'in' a list of outputs, like [y1, y2]",
                              e.target)  # fmt: skip
                # `argmax in L` is lowered as `argmax != k` for every k outside L: the same
                # set (argmax is exactly one output), but a conjunction of disjunctions of
                # single comparisons, which bounds decide on boxes that a boundary between
                # two members of L crosses; the disjunction of `argmax == k` is undecidable
                # on every such box.
                among = v.among if v.among is not None else range(self.n_outputs_declared())
                for k in target.indices:
                    self.decision(v, k, e.target)  # reports an output outside the choice
                outside = [k for k in among if k not in target.indices]
                f = conj([negate(self.decision(v, k, e.target)) for k in outside]) \
                    if outside else TRUE  # fmt: skip
                parts.append(negate(f) if e.negated else f)
                continue
            indices = [i for i, _ in self.list_item(item)] if v is None else None
            if v is not None:
                if not isinstance(v, _Elems):
                    self.fail("E302", "expected outputs before 'in'", item)
                indices = list(v.indices)
                if v.kind != "output":
                    self.fail("E305", "inputs cannot appear in the postcondition", item,
                              help="conditions on inputs go before '=>'")
            iv = self.interval(e.target)
            for i in indices:
                f = FAnd((LinAtom(((i, 1.0),), -iv.lo, False), LinAtom(((i, -1.0),), iv.hi, False)))
                parts.append(negate(f) if e.negated else f)
        return conj(parts)

    def n_outputs_declared(self) -> int:
        return sum(g.length for g in self.outputs)

    def decision(self, d: _Decision, k: int, node) -> Formula:
        """``argmax == y_k`` with ties to the lowest index (``argmin`` mirrored)."""
        sign = 1.0 if d.kind == "argmax" else -1.0
        among = d.among if d.among is not None else range(self.n_outputs_declared())
        if k not in among:
            self.fail("E313", f"{d.kind} never chooses an output outside its list", node)
        atoms = [LinAtom(((k, sign), (j, -sign)), 0.0, j < k) for j in among if j != k]
        if not atoms:
            self.fail("E313", f"{d.kind} needs at least two outputs to choose from", node)
        return conj(atoms)

    def post_compare(self, e: ast.Compare) -> Formula:
        if len(e.ops) == 2:
            self.chain_direction(e)
            first = ast.Compare(e.operands[:2], e.ops[:1], span=e.span)
            second = ast.Compare(e.operands[1:], e.ops[1:], span=e.span)
            return FAnd((self.post_compare(first), self.post_compare(second)))
        (left, right), op = e.operands, e.ops[0]
        lv = None if isinstance(left, ast.ListExpr) else self.value(left)
        rv = None if isinstance(right, ast.ListExpr) else self.value(right)
        if isinstance(lv, _Decision) or isinstance(rv, _Decision):
            dec, other, node = (lv, right, right) if isinstance(lv, _Decision) else (rv, left, left)
            ov = self.value(other)
            if op not in ("==", "!=") or not (isinstance(ov, _Elems) and ov.single
                                              and ov.kind == "output"):  # fmt: skip
                self.fail("E313", f"{dec.kind} is compared with one output: "
                          f"'{dec.kind} == y3', '{dec.kind} != y3'", e)  # fmt: skip
            f = self.decision(dec, ov.indices[0], node)
            return negate(f) if op == "!=" else f
        if op in ("==", "!="):
            self.fail("E307", f"'{op}' between outputs has measure zero", e,
                      help="use two inequalities, or a bound 'y0 in [a, b]'")
        # the list forms
        if isinstance(left, ast.ListExpr) or isinstance(right, ast.ListExpr):
            list_form_ok = op in ("<", "<=") and not (
                isinstance(left, ast.ListExpr) and isinstance(right, ast.ListExpr)
            )
            if not list_form_ok:
                self.fail("E304", "a bare list is only allowed as 'y0 < [L]' or '[L] < y0'", e,
                          help="write any(...) or all(...) for other comparisons with a list")
            if isinstance(left, ast.ListExpr):
                lv = self.quant_list(left, "all")
            else:
                rv = self.quant_list(right, "any")
        lhs, rhs = self.sides(lv, left), self.sides(rv, right)
        outer, inner = lhs, rhs
        expanded = isinstance(lv, _Quant) or isinstance(rv, _Quant)

        def atom(a: _Lin, b: _Lin) -> LinAtom:
            diff = _sub(a, b) if op in (">", ">=") else _sub(b, a)
            if not diff.terms:
                self.fail("E305", "the comparison involves no output", e)
            terms = tuple(sorted((i, c) for i, c in diff.terms.items() if c != 0))
            out = LinAtom(terms, diff.const, op in ("<", ">"))
            # an atom whose outputs cancel is a constant: a list naming the compared output
            # (y1 < [y0..y2]) or a family member (y{j} < y1 at j = 1) folds it silently
            if not terms and not expanded and not self.env:
                truth = "true" if out.constant else "false"
                self.warn("W305", f"the comparison is always {truth} (its outputs cancel)", e,
                          help="compare different outputs, or drop the comparison")
            return out

        rows = []
        for a in outer[1]:
            cols = [atom(a, b) for b in inner[1]]
            rows.append(conj(cols) if inner[0] == "all" else disj(cols))
        return fold(conj(rows) if outer[0] == "all" else disj(rows))

    def quant_list(self, node: ast.ListExpr, kind: str) -> _Quant:
        v = self.list_value(node)
        if isinstance(v, _Interval):
            self.fail("E302", "an interval where a number belongs", node,
                      help="compare with each end, or use 'in [a, b]'")
        return _Quant(kind, v.indices, v.kind)

    def sides(self, v: _Value, node: ast.Expr) -> tuple[str, list[_Lin]]:
        if isinstance(v, _Quant):
            lins = [_Lin(v.elem_kind, {i: 1.0}, 0.0) for i in v.indices]
        else:
            lins = [_as_lin(self.linear(node) if v is None else self._lin_of(v, node))]
        for lin in lins:
            if lin.kind == "input":
                self.fail("E305", "inputs cannot appear in the postcondition", node,
                          help="conditions on inputs go before '=>'")
        return ("any" if not isinstance(v, _Quant) else v.kind, lins)

    def _lin_of(self, v: _Value, node) -> _Const | _Lin:
        if isinstance(v, _Const | _Lin):
            return v
        return self.linear(node)

    def action(self, post: ast.Expr) -> int | None:
        """k when POST is "action k is never chosen" in one of its usual spellings."""
        try:
            n = sum(g.length for g in self.outputs)
            if isinstance(post, ast.Compare) and len(post.ops) == 1:
                (left, right), op = post.operands, post.ops[0]
                lv = self.value(left)
                if op == "<" and isinstance(lv, _Elems) and lv.single and \
                        lv.kind == "output":  # fmt: skip
                    k = lv.indices[0]
                    if isinstance(right, ast.ListExpr) or (
                        isinstance(right, ast.Quant) and right.kind == "any"
                    ):
                        items, excepts = right.items, right.excepts
                        others = set(self.elements(items, excepts, right)[0]) - {k}
                        if others == set(range(n)) - {k}:  # y_k < y_k is false: k may be listed
                            return k
            if isinstance(post, ast.Compare) and post.ops == ("!=",):
                (left, right) = post.operands
                lv = self.value(left)
                dec, other = (lv, right) if isinstance(lv, _Decision) else (self.value(right), left)
                if isinstance(dec, _Decision) and dec.kind == "argmax" and dec.among is None:
                    ov = self.value(other)
                    if isinstance(ov, _Elems) and ov.single:
                        return ov.indices[0]
            if isinstance(post, ast.Member) and post.negated and len(post.items) == 1:
                d = self.value(post.items[0])
                t = self.value(post.target)
                if isinstance(d, _Decision) and d.kind == "argmax" and d.among is None and \
                        isinstance(t, _Elems) \
                        and len(t.indices) == 1:  # fmt: skip
                    return t.indices[0]
        except _Bail:
            pass
        return None


def _mentions(e, env: dict) -> bool:
    if isinstance(e, ast.Ref):
        return any(isinstance(p, str) and p in env for p in e.name.parts) or not e.name.is_plain
    if isinstance(e, (ast.Num, ast.Decision)) or e is None:
        return False
    if isinstance(e, ast.Sum):
        return any(_mentions(t, env) for t in e.terms)
    return any(
        _mentions(getattr(e, f), env)
        for f in ("left", "right", "operand", "expr", "lo", "hi")
        if hasattr(e, f)
    )


def _as_lin(v: _Const | _Lin) -> _Lin:
    return _Lin("", {}, v.value) if isinstance(v, _Const) else v


def _sub(a: _Lin, b: _Lin) -> _Lin:
    terms = dict(a.terms)
    for i, c in b.terms.items():
        terms[i] = terms.get(i, 0.0) - c
    return _Lin(a.kind or b.kind, terms, a.const - b.const)


def _meet(a: dict, b: dict) -> dict:
    out = dict(a)
    for i, (lo, hi, span) in b.items():
        if i in out:
            lo0, hi0, span0 = out[i]
            out[i] = (max(lo, lo0), min(hi, hi0), span)
        else:
            out[i] = (lo, hi, span)
    return out


def _bound_box(indices, lo: float, hi: float, span) -> dict:
    return {i: (lo, hi, span) for i in indices}


def check(spec_file: ast.SpecFile, source: str | None = None, file: str = "<string>") -> Spec:
    """Check a parsed file; raise :class:`SpecError` with every error, or return the Spec."""
    checker = _Checker(spec_file, file, len(source or ""))
    checker.run()
    diagnostics = in_source_order(checker.diagnostics)
    errors = [d for d in diagnostics if d.severity is Severity.ERROR]
    sources = {file: source} if source is not None else {}
    if errors:
        raise SpecError(errors + [d for d in diagnostics if d not in errors], sources)
    return Spec(
        spec_file,
        tuple(checker.inputs),
        tuple(checker.outputs),
        tuple(checker.properties),
        tuple(diagnostics),
        source,
        file,
    )
