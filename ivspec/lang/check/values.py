"""Values and constants: what names mean and what expressions are worth while checking.

:class:`Scope` holds the groups, the constants (``let``), the family variables in force
and every diagnostic recorded; :meth:`Scope.value` evaluates an expression to one of the
values below (a number, an interval, elements, a linear form, a quantified list, a
decision). Preconditions (``pre.py``), postconditions (``post.py``) and statements
(``statements.py``) all read expressions through it.
"""

from __future__ import annotations

import difflib
import math
import re
import sys
from dataclasses import dataclass

from ivspec.errors import Diagnostic, Severity, Span
from ivspec.lang import ast
from ivspec.lang.check.model import Group


@dataclass(frozen=True)
class Const:
    value: float


@dataclass(frozen=True)
class Interval:
    lo: float
    hi: float


@dataclass(frozen=True)
class Elems:
    """Elements of one kind: one element, a range, a group or a list."""

    kind: str
    indices: tuple[int, ...]
    single: bool


@dataclass(frozen=True)
class Lin:
    """``sum(c * element[i] for i, c in terms) + const`` over elements of one kind."""

    kind: str
    terms: dict
    const: float


@dataclass(frozen=True)
class Quant:
    kind: str  # "any" | "all"
    indices: tuple[int, ...]
    elem_kind: str = "output"


@dataclass(frozen=True)
class Decision:
    kind: str
    among: tuple[int, ...] | None = None
    """The outputs it chooses from; None for all of them."""


Value = Const | Interval | Elems | Lin | Quant | Decision

FAILED = Const(math.nan)
"""The value of a ``let`` whose definition had an error (already reported)."""


class Bail(Exception):
    """An error was recorded; abandon the current property."""


def num(v: float) -> str:
    """A number as a diagnostic writes it."""
    if isinstance(v, int) and abs(v) >= 1e15:  # written as digits, maybe past the float range
        digits = str(abs(v))
        return f"{'-' if v < 0 else ''}{digits[0]}.{digits[1:6]}e+{len(digits) - 1}"
    if float(v).is_integer() and abs(v) < 1e15:
        return str(int(v))
    return repr(float(v))


def as_lin(v: Const | Lin) -> Lin:
    return Lin("", {}, v.value) if isinstance(v, Const) else v


def sub(a: Lin, b: Lin) -> Lin:
    terms = dict(a.terms)
    for i, c in b.terms.items():
        terms[i] = terms.get(i, 0.0) - c
    return Lin(a.kind or b.kind, terms, a.const - b.const)


def mentions(e: ast.Expr | None, env: dict) -> bool:
    """Whether ``e`` reads a family variable of ``env`` or a templated name."""
    match e:
        case ast.Ref():
            return any(isinstance(p, str) and p in env for p in e.name.parts) or \
                not e.name.is_plain  # fmt: skip
        case ast.Num() | ast.Decision() | None:
            return False
        case ast.Sum():
            return any(mentions(t, env) for t in e.terms)
    return any(
        mentions(getattr(e, f), env)
        for f in ("left", "right", "operand", "expr", "lo", "hi")
        if hasattr(e, f)
    )


class Scope:
    """Names, their values, and the diagnostics of one check."""

    def __init__(self) -> None:
        self.diagnostics: list[Diagnostic] = []
        self.groups: dict[str, Group] = {}
        self.lets: dict[str, ast.Let] = {}
        """Constants by name; evaluated when first used, so their order does not matter."""
        self.let_values: dict[str, Const | Interval | None] = {}
        self.env: dict[str, int] = {}
        """The family variables in force, by name."""
        self.inputs: list[Group] = []
        self.outputs: list[Group] = []
        self.broken: set[str] = set()
        """Groups whose declaration had an error: uses of them report nothing more."""

    # -- diagnostics
    def error(self, code: str, message: str, node=None, help: str | None = None) -> None:
        span = getattr(node, "span", None) if not isinstance(node, Span) else node
        self.diagnostics.append(Diagnostic(code, message, span, Severity.ERROR, help))

    def warn(self, code: str, message: str, node=None, help: str | None = None) -> None:
        span = getattr(node, "span", None) if not isinstance(node, Span) else node
        self.diagnostics.append(Diagnostic(code, message, span, Severity.WARNING, help))

    def fail(self, code: str, message: str, node=None, help: str | None = None):
        self.error(code, message, node, help)
        raise Bail

    def where(self) -> str:
        return "".join(f" when {k} = {v}" for k, v in self.env.items())

    @property
    def n_inputs(self) -> int:
        return sum(g.length for g in self.inputs)

    @property
    def n_outputs(self) -> int:
        return sum(g.length for g in self.outputs)

    # -- constants
    def let_value(self, name: str) -> Const | Interval:
        if name in self.let_values:
            value = self.let_values[name]
            if value is None:
                self.fail("E318", f"'{name}' is defined in terms of itself", self.lets[name])
            if value is FAILED:  # its error is already reported: no follow-on
                raise Bail
            return value
        stmt = self.lets[name]
        self.let_values[name] = None  # in progress: meeting it again is a cycle
        saved, self.env = self.env, {}  # a constant never sees family variables
        try:
            value = self.value(stmt.value)
            if not isinstance(value, Const | Interval):
                self.fail(
                    "E318",
                    f"'{name}' is not a constant",
                    stmt.value,
                    help="a let names a number or an interval [a, b]",
                )
        except Bail:
            self.let_values[name] = FAILED
            raise
        finally:
            self.env = saved
        self.let_values[name] = value
        return value

    def integer(self, expr: ast.Expr, what: str, minimum: int = 0) -> int:
        v = self.value(expr)
        if not isinstance(v, Const):
            self.fail("E318", f"{what} must be a constant integer", expr)
        if not float(v.value).is_integer() or v.value < minimum:
            bound = "positive" if minimum == 1 else "non-negative"
            self.fail("E312", f"{what} must be a {bound} integer, not {num(v.value)}", expr)
        return int(v.value)

    def const(self, e: ast.Expr) -> float:
        v = self.value(e)
        if not isinstance(v, Const):
            self.fail("E318", "a docstring template must be a number", e)
        return v.value

    def intervals(self, expr: ast.Expr, n: int) -> list[Interval]:
        """One interval for every element, or a list [[a, b], ...] of n intervals."""
        if isinstance(expr, ast.ListExpr) and expr.items and all(
            isinstance(i, ast.ListExpr) or isinstance(self.value(i), Interval)
            for i in expr.items
        ) and not expr.excepts:  # fmt: skip
            out = [self.interval(i) for i in expr.items]
            if len(out) != n:
                self.fail("E303", f"expected {n} intervals, one per element, found {len(out)}",
                          expr)  # fmt: skip
            return out
        return [self.interval(expr)] * n

    def interval(self, expr: ast.Expr) -> Interval:
        v = self.value(expr)
        if isinstance(v, Interval):
            return v
        found = {Const: "a number"}.get(type(v), "elements")
        self.fail("E303", f"expected an interval [a, b], found {found}", expr)

    # -- names
    def name_text(self, name: ast.Name) -> str:
        out = []
        for part in name.parts:
            if isinstance(part, str):
                out.append(part)
            else:
                v = self.value(part)
                if not isinstance(v, Const) or not float(v.value).is_integer():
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
            raise Bail  # a failed declaration, already reported
        close = difflib.get_close_matches(text, self.known_names(), n=1)
        hint = f"did you mean '{close[0]}'?" if close else None
        if hint is None and self.groups:
            hint = "declared: " + ", ".join(g.describe() for g in self.groups.values())
        self.fail("E201", f"unknown name '{text}'", node, help=hint)

    def element(self, group: Group, index: float, node, templated: bool) -> int:
        where = self.where() if templated else ""
        if not isinstance(index, int) and not float(index).is_integer():
            self.fail("E312", f"an index must be an integer, not {num(index)}{where}", node)
        if index < 0 or index >= group.length:
            code = "E205" if templated and self.env else "E203"
            family = self.inputs if group.kind == "input" else self.outputs
            listed = ", ".join(g.describe() for g in family)
            if group.size is None:
                what = f"{group.kind} '{group.name}'"
            elif abs(index) < 1e15:  # an index a person could have meant: name the element
                what = f"{group.kind} '{group.name}{int(index)}'"
            else:
                what = f"{group.kind} index {num(index)} of '{group.name}'"
            self.fail(code, f"unknown {what}{where} ({group.kind}s are {listed})", node)
        return group.offset + int(index)

    def ref(self, ref: ast.Ref) -> Value:
        templated = not ref.name.is_plain or (
            ref.index is not None and mentions(ref.index, self.env)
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
                if not (isinstance(lo, Const) and isinstance(hi, Const)):
                    self.fail("E318", "an index range is two constant integers", ref.index)
                a = self.element(group, lo.value, ref, templated)
                b = self.element(group, hi.value, ref, templated)
                if b < a:
                    self.fail("E317", f"the range {text}[{num(lo.value)}..{num(hi.value)}] "
                              "runs backwards", ref.index)  # fmt: skip
                return Elems(group.kind, tuple(range(a, b + 1)), False)
            idx = self.value(ref.index)
            if not isinstance(idx, Const):
                self.fail("E318", "an index must be a constant integer", ref.index)
            return Elems(group.kind, (self.element(group, idx.value, ref, templated),), True)
        if text in self.env:
            return Const(float(self.env[text]))
        if text in self.lets:
            return self.let_value(text)
        if text in self.groups:
            g = self.groups[text]
            return Elems(g.kind, tuple(range(g.offset, g.offset + g.length)), g.size is None)
        m = re.fullmatch(r"(.*?)(-?\d+)", text)
        if m and m.group(1) in self.groups and self.groups[m.group(1)].size is not None:
            g = self.groups[m.group(1)]
            return Elems(g.kind, (self.element(g, int(m.group(2)), ref, templated),), True)
        self.unknown(text, ref)

    # -- expressions
    def value(self, e: ast.Expr) -> Value:
        match e:
            case ast.Num():
                try:
                    number = float(e.value)
                except OverflowError:  # an integer written with more than 308 digits
                    number = math.inf
                if not math.isfinite(number):
                    self.fail(
                        "E322",
                        "the number is too large (it is not finite)",
                        e,
                        help=f"numbers go up to about {sys.float_info.max:.3g}",
                    )
                return Const(number)
            case ast.Ref():
                return self.ref(e)
            case ast.Brace():
                return self.value(e.expr)
            case ast.Neg():
                v = self.linear(e.operand)
                if isinstance(v, Const):
                    return Const(-v.value)
                return Lin(v.kind, {i: -c for i, c in v.terms.items()}, -v.const)
            case ast.Sum():
                return self.sum(e)
            case ast.BinOp():
                return self.finite(self.binop(e), e)
            case ast.ListExpr():
                return self.list_value(e)
            case ast.Quant():
                indices, kind = self.elements(e.items, e.excepts, e)
                return Quant(e.kind, indices, kind)
            case ast.Decision():
                if not e.items:
                    return Decision(e.kind)
                among, kind = self.elements(e.items, e.excepts, e)
                if kind != "output":
                    self.fail("E313", f"{e.kind}(...) chooses among outputs", e)
                return Decision(e.kind, among)
            case ast.Range():
                self.fail(
                    "E302",
                    "a range is not a number",
                    e,
                    help="ranges go in lists [...], any(...), all(...) or before 'in'",
                )
        self.fail("E302", "a condition is not a number", e)

    def linear(self, e: ast.Expr) -> Const | Lin:
        """A number or a linear form over elements (one element counts)."""
        v = self.value(e)
        match v:
            case Const() | Lin():
                return v
            case Elems() if len(v.indices) == 1:
                return Lin(v.kind, {v.indices[0]: 1.0}, 0.0)
            case Interval():
                self.fail(
                    "E302",
                    "an interval where a number belongs",
                    e,
                    help="compare with each end, or use 'in [a, b]'",
                )
            case Elems():
                self.fail(
                    "E302",
                    "several elements where one number belongs",
                    e,
                    help="use any(...) or all(...) to compare a list",
                )
            case Quant():
                self.fail("E302", f"{v.kind}(...) must stand alone on one side of a comparison",
                          e)  # fmt: skip
        self.fail("E313", f"{v.kind} is compared with '==', '!=', 'in' or 'not in' only", e)

    def finite(self, v: Const | Lin, e: ast.Expr) -> Const | Lin:
        numbers = [v.value] if isinstance(v, Const) else [v.const, *v.terms.values()]
        if not all(map(math.isfinite, numbers)):
            self.fail(
                "E322",
                "the arithmetic overflows (the result is not finite)",
                e,
                help=f"numbers go up to about {sys.float_info.max:.3g}",
            )
        return v

    def sum(self, e: ast.Sum) -> Const | Lin:
        """The terms added left to right, in one pass (a chain is one node)."""
        first = self.linear(e.terms[0])
        kind = "" if isinstance(first, Const) else first.kind
        terms = {} if isinstance(first, Const) else dict(first.terms)
        const = first.value if isinstance(first, Const) else first.const
        for op, node in zip(e.ops, e.terms[1:], strict=True):
            b = as_lin(self.linear(node))
            if kind and b.kind and b.kind != kind:
                self.fail("E305", "inputs and outputs cannot be mixed in one expression", e)
            kind = kind or b.kind
            sign = 1.0 if op == "+" else -1.0
            for i, c in b.terms.items():
                terms[i] = terms.get(i, 0.0) + sign * c
            const += sign * b.const
        return self.finite(Lin(kind, terms, const) if kind else Const(const), e)

    def binop(self, e: ast.BinOp) -> Const | Lin:
        a, b = self.linear(e.left), self.linear(e.right)
        if isinstance(a, Const) and isinstance(b, Const):
            if e.op == "/" and b.value == 0:
                self.fail("E308", "division by zero", e.right)
            x, y = a.value, b.value
            return Const(x * y if e.op == "*" else x / y)
        if e.op == "*":
            if isinstance(a, Lin) and isinstance(b, Lin):
                self.fail("E308", "a product of two elements is not linear", e)
            k, lin = (a.value, b) if isinstance(a, Const) else (b.value, a)
            return Lin(lin.kind, {i: k * c for i, c in lin.terms.items()}, k * lin.const)
        if isinstance(b, Lin):
            self.fail("E308", "division by an element is not linear", e.right)
        if b.value == 0:
            self.fail("E308", "division by zero", e.right)
        return Lin(a.kind, {i: c / b.value for i, c in a.terms.items()}, a.const / b.value)

    def list_value(self, e: ast.ListExpr) -> Interval | Elems:
        if not e.excepts and not any(isinstance(item, ast.Range) for item in e.items):
            values = [self.value(item) for item in e.items]
            if all(isinstance(v, Const) for v in values):
                if len(values) != 2:
                    self.fail("E303", f"an interval has two ends, found {len(values)}", e)
                lo, hi = values[0].value, values[1].value
                if lo > hi:
                    self.fail(
                        "E301",
                        f"the interval [{num(lo)}, {num(hi)}] is empty",
                        e,
                        help="write [low, high]",
                    )
                return Interval(lo, hi)
        indices, kind = self.elements(e.items, e.excepts, e)
        return Elems(kind, indices, False)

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
            self.fail("E320", "the list is empty", node, help="'except' removed every element")
        return tuple(out), kinds.pop()

    def list_item(self, item: ast.Expr) -> list[tuple[int, str]]:
        if isinstance(item, ast.Range):
            a, b = self.value(item.lo), self.value(item.hi)
            if not (isinstance(a, Elems) and a.single and isinstance(b, Elems) and b.single):
                self.fail("E317", "a range in a list runs between two elements, like y1..y11",
                          item)  # fmt: skip
            (i,), (j,) = a.indices, b.indices
            if a.kind != b.kind or not self.same_group(i, j, a.kind):
                self.fail("E317", "a range runs within one group", item)
            if j < i:
                self.fail("E317", "the range runs backwards", item)
            return [(k, a.kind) for k in range(i, j + 1)]
        v = self.value(item)
        if isinstance(v, Elems):
            return [(i, v.kind) for i in v.indices]
        self.fail(
            "E302",
            "a list holds elements, not numbers",
            item,
            help="name elements only, like [y1, y2]; to compare with a number, "
            "write it beside the list: 'y0 < [y1, y2] or y0 < 3'",
        )

    def same_group(self, i: int, j: int, kind: str) -> bool:
        family = self.inputs if kind == "input" else self.outputs
        return any(g.offset <= i < g.offset + g.length and g.offset <= j < g.offset + g.length
                   for g in family)  # fmt: skip

    def one_way(self, e: ast.Compare) -> None:
        """E316 unless a chained comparison runs one way."""
        up = {"<", "<="}
        down = {">", ">="}
        if not (set(e.ops) <= up or set(e.ops) <= down):
            self.fail("E316", "a chained comparison must run one way, like 'a <= x <= b'", e)
