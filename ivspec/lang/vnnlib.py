"""VNN-LIB 1.0 import and export (the property format of VNN-COMP).

A ``.vnnlib`` file asserts the UNSAFE region: inputs ``X_i`` in some boxes and
outputs ``Y_j`` meeting a condition. The property ivspec verifies is its
negation, so for every (box, unsafe output condition) pair the case formula
is the negation normal form of ``not condition``; VIOLATED means the
asserted region is reachable (``sat``). Numbers are read exactly (as
fractions) and each input box becomes the float64 values that satisfy its
bounds as written, strict ones included. See docs/vnnlib.md.
"""

from __future__ import annotations

import math
import re
import unicodedata
from collections.abc import Iterator
from dataclasses import dataclass
from decimal import Decimal
from fractions import Fraction
from pathlib import Path

import numpy as np

from ivspec.errors import Diagnostic, Span, SpecError
from ivspec.problem import And, AtomRef, Case, Formula, Or, Problem

MAX_TERMS = 100_000
"""Most (box, condition) terms the disjunctive expansion may produce."""
MAX_DEPTH = 100
"""Deepest nesting of parentheses accepted (V010); real files nest a handful deep."""
MAX_NUMBER_CHARS = 800
"""Longest numeral accepted (V009); a float64 needs at most 767 significant digits."""

_NUMBER = re.compile(r"([+-]?)([0-9]*)(?:\.([0-9]*))?(?:[eE]([+-]?[0-9]+))?")
_NUMBERISH = re.compile(r"[+-]?\.?[0-9]")
_NONFINITE = re.compile(r"[+-]?(inf|infinity|nan)", re.IGNORECASE)
_VAR = re.compile(r"([XY])_(0|[1-9][0-9]{0,8})")
_IGNORED = {"check-sat", "get-model", "exit", "set-logic", "set-info", "set-option"}
_COMPARISONS = ("<=", ">=", "<", ">", "=")
_MAX = Fraction(np.finfo(np.float64).max)
_TINY = Fraction(2) ** -1075  # half the smallest subnormal: anything smaller rounds to 0
# a token: blanks, a newline, a comment, a parenthesis, a symbol or numeral (printable ASCII),
# a |quoted symbol| or a "string" ("" inside is a quote), as SMT-LIB writes them
_TOKEN = re.compile(r'(?P<blank>[ \t\r\f\v]+)|(?P<nl>\n)|(?P<comment>;[^\n]*)|(?P<paren>[()])'
                    r"|(?P<atom>[!#-'*-:<-{}~]+)|(?P<quoted>\|[^|\\]*\|)|(?P<string>\"(?:[^\"]|\"\")*\")")


# --- tokens and s-expressions ----------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Atom:
    text: str
    span: Span


@dataclass(frozen=True, slots=True)
class _List:
    items: tuple[_Atom | _List, ...]
    span: Span


def _error(code: str, message: str, span: Span | None, source: str, help: str | None = None):
    sources = {span.file: source} if span is not None else {}
    return SpecError(Diagnostic(code, message, span, help=help), sources)


def _char_name(ch: str) -> str:
    """``U+200B ZERO WIDTH SPACE``: a character by its code point and Unicode name."""
    name = unicodedata.name(ch, "") or ("a control character" if ord(ch) < 0x100 else "")
    return f"U+{ord(ch):04X} {name}".rstrip()


def _tokens(text: str, path: str) -> Iterator[tuple[str, Span]]:
    line, start, n = 1, 0, len(text)
    i = start = 1 if text.startswith("\ufeff") else 0  # a byte order mark
    while i < n:
        match = _TOKEN.match(text, i)
        col = i - start + 1
        if match is None:
            ch = text[i]
            if ch in "|\"":
                what = "quoted symbol" if ch == "|" else "string"
                raise _error("V001", f"unterminated {what}", Span.point(path, line, col), text,
                             f"close it with {ch}")
            help = ("VNN-LIB is ASCII: numbers use the digits 0-9, names the letters A-Z, a-z"
                    if ord(ch) > 127 else "remove it")
            raise _error("V008", f"unexpected character {_char_name(ch)}",
                         Span.point(path, line, col), text, help)
        kind, j = match.lastgroup, match.end()
        if kind == "nl":
            line, start = line + 1, j
        elif kind in ("paren", "atom", "quoted", "string"):
            tok = match.group()
            newlines = tok.count("\n")
            end_line = line + newlines
            end_col = (j - 1 - (text.rfind("\n", i, j) + 1) + 1) if newlines else col + j - i - 1
            yield tok, Span(path, line, col, end_line, end_col)
            if newlines:
                line, start = end_line, text.rfind("\n", i, j) + 1
        i = j


def _read(text: str, path: str) -> list[_Atom | _List]:
    stack: list[tuple[list, Span]] = []
    top: list[_Atom | _List] = []
    for tok, span in _tokens(text, path):
        if tok == "(":
            if len(stack) >= MAX_DEPTH:
                raise _error("V010", f"parentheses nest deeper than {MAX_DEPTH}", span, text,
                             "flatten the formula: (and a b c ...) takes any number of operands")
            stack.append(([], span))
        elif tok == ")":
            if not stack:
                raise _error("V001", "unbalanced ')'", span, text, "remove it")
            items, start = stack.pop()
            node = _List(tuple(items), Span(path, start.line, start.column, span.line,
                                            span.column))
            (stack[-1][0] if stack else top).append(node)
        else:
            (stack[-1][0] if stack else top).append(_Atom(tok, span))
    if stack:
        start = stack[-1][1]
        raise _error("V001", "unclosed '('", start, text, "add the missing ')'")
    return top


# --- linear expressions and formulas ----------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Lin:
    """``x . cx + y . cy + const`` with sparse exact (Fraction) coefficients."""

    cx: dict
    cy: dict
    const: Fraction

    def scaled(self, k: Fraction) -> _Lin:
        if not k:
            return _Lin({}, {}, Fraction(0))
        return _Lin({i: k * v for i, v in self.cx.items()}, {j: k * v for j, v in self.cy.items()},
                    k * self.const)

    @staticmethod
    def total(parts: list[_Lin], signs: list[int]) -> _Lin:
        """The signed sum of ``parts``, in one pass (linear in their total size)."""
        cx: dict = {}
        cy: dict = {}
        const = Fraction(0)
        for part, sign in zip(parts, signs, strict=True):
            for table, terms in ((cx, part.cx), (cy, part.cy)):
                for k, v in terms.items():
                    v = v if sign > 0 else -v
                    table[k] = table[k] + v if k in table else v
            if part.const:
                const += part.const if sign > 0 else -part.const
        return _Lin({k: v for k, v in cx.items() if v}, {k: v for k, v in cy.items() if v}, const)

    @property
    def is_const(self) -> bool:
        return not self.cx and not self.cy


_ZERO = _Lin({}, {}, Fraction(0))
_ONE = _Lin({}, {}, Fraction(1))


@dataclass(frozen=True, slots=True)
class _Cmp:
    """Atom ``expr > 0`` (strict) or ``expr >= 0``."""

    expr: _Lin
    strict: bool
    span: Span

    def negated(self) -> _Cmp:
        return _Cmp(self.expr.scaled(Fraction(-1)), not self.strict, self.span)


@dataclass(frozen=True, slots=True)
class _Bool:
    op: str  # "and" | "or"
    kids: tuple
    inputs: bool  # whether some atom below constrains inputs


def _bool(op: str, kids) -> _Cmp | _Bool:
    """``op`` over ``kids`` (a single kid stands for itself). Nesting is kept as written, so
    that export and import give back the same formula; MAX_DEPTH bounds it."""
    kids = tuple(kids)
    if len(kids) == 1:
        return kids[0]
    return _Bool(op, kids, any(_has_inputs(k) for k in kids))


def _has_inputs(f) -> bool:
    return bool(f.expr.cx) if isinstance(f, _Cmp) else f.inputs


class _Parser:
    def __init__(self, text: str, path: str) -> None:
        self.text = text
        self.path = path
        self.inputs: dict[int, Span] = {}
        self.outputs: dict[int, Span] = {}
        self.numbers: dict[str, Fraction | None] = {}

    def fail(self, code: str, message: str, span: Span | None, help: str | None = None):
        return _error(code, message, span, self.text, help)

    def head(self, node: _List) -> str:
        if not node.items or not isinstance(node.items[0], _Atom):
            raise self.fail("V001", "expected a command or an operator after '('", node.span)
        return node.items[0].text

    def command(self, node, asserts: list) -> None:
        if not isinstance(node, _List):
            raise self.fail("V001", f"unexpected '{node.text}' at top level", node.span,
                            "top-level forms are (declare-const ...) and (assert ...)")
        head = self.head(node)
        if head == "declare-const":
            self.declare(node)
        elif head == "assert":
            if len(node.items) != 2:
                raise self.fail("V001", "assert takes one formula", node.span)
            asserts.append(self.formula(node.items[1], False))
        elif head in _IGNORED:
            return
        else:
            raise self.fail("V002", f"unknown command '{head}'", node.items[0].span,
                            "VNN-LIB files hold declare-const and assert")

    def declare(self, node: _List) -> None:
        items = node.items
        if len(items) != 3 or not all(isinstance(i, _Atom) for i in items[1:]):
            raise self.fail("V001", "expected (declare-const NAME Real)", node.span)
        name, sort = items[1], items[2]
        match = _VAR.fullmatch(name.text)
        if not match:
            raise self.fail("V003", f"cannot declare '{name.text}': names are X_i and Y_j",
                            name.span, "i and j are 0, 1, 2, ... (no leading zeros, at most "
                            "9 digits)")
        if sort.text != "Real":
            raise self.fail("V004", f"'{name.text}' is declared {sort.text}; only Real is "
                            "supported", sort.span)
        table = self.inputs if match.group(1) == "X" else self.outputs
        index = int(match.group(2))
        if index in table:
            raise self.fail("V003", f"'{name.text}' is declared twice", name.span)
        table[index] = name.span

    def formula(self, node, negate: bool):
        """NNF of ``node`` (negated when ``negate``): _Bool over _Cmp."""
        if isinstance(node, _Atom):
            if node.text in ("true", "false"):
                value = (node.text == "true") != negate
                return _Cmp(_ONE if value else _ZERO, not value, node.span)  # 1 >= 0, 0 > 0
            raise self.fail("V001", f"expected a formula, found '{node.text}'", node.span)
        head = self.head(node)
        args = node.items[1:]
        if head in ("and", "or"):
            if not args:
                raise self.fail("V001", f"'{head}' needs operands", node.span)
            op = head if not negate else ("or" if head == "and" else "and")
            return _bool(op, [self.formula(a, negate) for a in args])
        if head == "not":
            if len(args) != 1:
                raise self.fail("V001", "'not' takes one formula", node.span)
            return self.formula(args[0], not negate)
        if head in _COMPARISONS:
            return self.comparison(node, head, args, negate)
        raise self.fail("V004", f"unsupported operator '{head}' in a formula", node.items[0].span,
                        "formulas use and, or, not, <=, >=, <, >, =")

    def comparison(self, node: _List, op: str, args, negate: bool):
        if len(args) < 2:
            raise self.fail("V001", f"'{op}' needs two operands", node.span)
        terms = [self.term(a) for a in args]
        atoms = []
        for left, right in zip(terms, terms[1:], strict=False):
            if op in ("<=", "<"):
                atoms.append(_Cmp(_Lin.total([right, left], [1, -1]), op == "<", node.span))
            elif op in (">=", ">"):
                atoms.append(_Cmp(_Lin.total([left, right], [1, -1]), op == ">", node.span))
            else:
                atoms.append(_Cmp(_Lin.total([right, left], [1, -1]), False, node.span))
                atoms.append(_Cmp(_Lin.total([left, right], [1, -1]), False, node.span))
        if negate:
            return _bool("or", [a.negated() for a in atoms])
        return _bool("and", atoms)

    def number(self, node: _Atom) -> Fraction | None:
        """The exact value of a numeral, None when ``node`` is no numeral; V009 when it is
        malformed, not finite, or beyond float64."""
        if node.text not in self.numbers:
            self.numbers[node.text] = self._number(node)
        return self.numbers[node.text]

    def _number(self, node: _Atom) -> Fraction | None:
        text = node.text
        match = _NUMBER.fullmatch(text)
        if match is None or not (match.group(2) or match.group(3)):
            if _NONFINITE.fullmatch(text):
                raise self.fail("V009", f"'{text}' is not a finite number", node.span,
                                "bounds and coefficients are finite decimal numbers")
            if _NUMBERISH.match(text) and not _VAR.fullmatch(text):
                raise self.fail("V009", f"malformed number '{text}'", node.span,
                                "numbers look like 3, -0.5, 1.25e-3")
            return None
        if len(text) > MAX_NUMBER_CHARS:
            raise self.fail("V009", f"a number of {len(text)} characters (at most "
                            f"{MAX_NUMBER_CHARS})", node.span)
        sign, whole, frac, exp = match.groups()
        digits = ((whole or "") + (frac or "")).lstrip("0")
        if not digits:
            return Fraction(0)
        if exp is not None and len(exp.lstrip("+-").lstrip("0")) > 6:
            big = not exp.startswith("-")
        else:
            # the value is m * 10**e; its magnitude lies in [10**(order), 10**(order + 1))
            e = int(exp or 0) - len(frac or "")
            order = len(digits) + e - 1
            big = order > 308
            if not big and order >= -330:
                value = Fraction(int(digits)) * Fraction(10) ** e
                if value <= _MAX and value > _TINY:
                    return -value if sign == "-" else value
                big = value > _MAX
        what = "above the largest" if big else "below the smallest nonzero"
        raise self.fail("V009", f"the number '{text}' is out of range ({what} float64)",
                        node.span, "numbers are read as float64: at most about 1.8e308 in size")

    def term(self, node) -> _Lin:
        if isinstance(node, _Atom):
            value = self.number(node)
            if value is not None:
                return _Lin({}, {}, value)
            match = _VAR.fullmatch(node.text)
            if not match:
                raise self.fail("V003", f"unknown name '{node.text}'", node.span,
                                "variables are X_i (inputs) and Y_j (outputs)")
            index = int(match.group(2))
            table = self.inputs if match.group(1) == "X" else self.outputs
            if index not in table:
                raise self.fail("V003", f"'{node.text}' is used but not declared", node.span,
                                f"add (declare-const {node.text} Real)")
            one = {index: Fraction(1)}
            return _Lin(one, {}, Fraction(0)) if match.group(1) == "X" else \
                _Lin({}, one, Fraction(0))
        head = self.head(node)
        args = [self.term(a) for a in node.items[1:]]
        if not args:
            raise self.fail("V001", f"'{head}' needs operands", node.span)
        if head == "+":
            return _Lin.total(args, [1] * len(args))
        if head == "-":
            if len(args) == 1:
                return args[0].scaled(Fraction(-1))
            return _Lin.total(args, [1] + [-1] * (len(args) - 1))
        if head == "*":
            factor, linear = Fraction(1), None
            for a in args:
                if a.is_const:
                    factor *= a.const
                elif linear is None:
                    linear = a
                else:
                    raise self.fail("V004", "a product of variables is not linear", node.span)
            return _Lin({}, {}, factor) if linear is None else linear.scaled(factor)
        if head == "/" and len(args) == 2 and args[1].is_const and args[1].const != 0:
            return args[0].scaled(1 / args[1].const)
        raise self.fail("V004", f"unsupported term '{head}'", node.items[0].span,
                        "terms are numbers, X_i, Y_j, (+ ...), (- ...), (* c t), (/ t c)")


# --- lowering to Problem ---------------------------------------------------------------------


def _split(f, parser: _Parser) -> list[tuple[list[_Cmp], list]]:
    """``f`` as a disjunction of (input atoms, conjunction of output formulas) terms."""
    if isinstance(f, _Cmp):
        if f.expr.cx and f.expr.cy:
            raise parser.fail("V004", "a constraint mixes inputs and outputs", f.span,
                              "constrain inputs and outputs separately")
        return [([f], [])] if f.expr.cx else [([], [f])]
    if not f.inputs:
        return [([], [f])]
    parts = [_split(k, parser) for k in f.kids]
    if f.op == "or":
        return [t for p in parts for t in p]
    # operands with one term are gathered once; only the others multiply out
    fixed_x: list[_Cmp] = []
    fixed_o: list = []
    terms = [(fixed_x, fixed_o)]
    for part in parts:
        if len(part) == 1:
            fixed_x.extend(part[0][0])
            fixed_o.extend(part[0][1])
    for part in parts:
        if len(part) == 1:
            continue
        if len(terms) * len(part) > MAX_TERMS:
            raise parser.fail("V004", f"the formula expands to more than {MAX_TERMS} boxes", None)
        terms = [(xa + xb, oa + ob) for xa, oa in terms for xb, ob in part]
    return terms


def _up(q: Fraction, strict: bool) -> float:
    """The smallest float64 above ``q`` (``strict``) or at least ``q``."""
    f = float(q)
    return math.nextafter(f, math.inf) if f < q or (strict and f == q) else f


def _down(q: Fraction, strict: bool) -> float:
    """The largest float64 below ``q`` (``strict``) or at most ``q``."""
    f = float(q)
    return math.nextafter(f, -math.inf) if f > q or (strict and f == q) else f


def _box(atoms: list[_Cmp], n_in: int, parser: _Parser, stmt_span: Span):
    """The float64 box of one term: (lo, hi), or (None, hull) when no float64 input satisfies
    the bounds as written (hull: the real box's closure, rounded outward, or None)."""
    lo: list = [None] * n_in  # (bound, strict), the tightest so far
    hi: list = [None] * n_in
    for atom in atoms:
        if len(atom.expr.cx) != 1:
            raise parser.fail("V004", "only bounds on single inputs are supported (a box)",
                              atom.span, "write each bound as (<= X_i c) or (>= X_i c)")
        ((i, a),) = atom.expr.cx.items()
        bound = -atom.expr.const / a  # a x + const > 0 (>= 0)
        if abs(bound) > _MAX:
            raise parser.fail("V009", f"a bound of X_{i} is out of range (beyond float64)",
                              atom.span)
        if a > 0:  # x > bound
            if lo[i] is None or bound > lo[i][0] or (bound == lo[i][0] and atom.strict):
                lo[i] = (bound, atom.strict)
        elif hi[i] is None or bound < hi[i][0] or (bound == hi[i][0] and atom.strict):
            hi[i] = (bound, atom.strict)
    for i in range(n_in):
        for side, arr in (("lower", lo), ("upper", hi)):
            if arr[i] is None:
                span = atoms[0].span if atoms else stmt_span
                raise parser.fail("V006", f"X_{i} has no {side} bound in one of the input boxes",
                                  span, f"assert (>= X_{i} c) and (<= X_{i} c)")
    flo, fhi = np.empty(n_in), np.empty(n_in)
    empty = False
    for i in range(n_in):
        (a, sa), (b, sb) = lo[i], hi[i]
        if a > b or (a == b and (sa or sb)):
            empty = True  # empty in the reals
        elif a == b:
            flo[i] = fhi[i] = float(a)  # a pin: the nearest float64 (docs/vnnlib.md)
        else:
            flo[i], fhi[i] = _up(a, sa), _down(b, sb)
            empty |= flo[i] > fhi[i]  # narrower than a float64 step: no input satisfies it
    if not empty:
        return flo + 0.0, fhi + 0.0
    hull = (np.array([_down(min(lo[i][0], hi[i][0]), False) for i in range(n_in)]),
            np.array([_up(max(lo[i][0], hi[i][0]), False) for i in range(n_in)]))
    return None, hull


def _float(q: Fraction, parser: _Parser, span: Span) -> float:
    if abs(q) > _MAX:
        raise parser.fail("V009", "a coefficient of an output constraint is out of range "
                          "(beyond float64)", span)
    return float(q) + 0.0


class _Atoms:
    """Atoms of one case, deduplicated, in ``coeffs . y + const > 0 / >= 0`` form.

    Coefficients and constants that are float64 values are kept as written (the atom is
    then exact). Otherwise an atom on one output becomes ``y >= t`` or ``-y >= -t`` with
    ``t`` rounded so that it holds of exactly the same float64 outputs; an atom on
    several outputs takes the nearest float64 of each number.
    """

    def __init__(self, n_out: int, parser: _Parser) -> None:
        self.n_out = n_out
        self.parser = parser
        self.rows: dict[tuple[tuple[float, ...], float, bool], int] = {}

    def row(self, cmp: _Cmp) -> tuple[dict, float, bool]:
        cy, const, strict = cmp.expr.cy, cmp.expr.const, cmp.strict
        exact = all(Fraction(float(v)) == v for v in cy.values() if abs(v) <= _MAX) and \
            abs(const) <= _MAX and Fraction(float(const)) == const
        if exact:
            return ({j: _float(v, self.parser, cmp.span) for j, v in cy.items()},
                    float(const) + 0.0, strict)
        if not cy:  # a constant: decided exactly, as 1 >= 0 (true) or 0 > 0 (false)
            return ({}, 1.0, False) if (const > 0 if strict else const >= 0) else ({}, 0.0, True)
        if len(cy) == 1:
            ((j, a),) = cy.items()
            t = -const / a  # a y + const > 0 (>= 0): y above t when a > 0, below when a < 0
            if abs(t) > _MAX:  # no finite float64 output reaches t: true (1 >= 0) or false
                return ({}, 1.0, False) if (t < 0) == (a > 0) else ({}, 0.0, True)
            bound = _up(t, strict) if a > 0 else _down(t, strict)
            if not math.isfinite(bound):  # beyond the largest float64: no output gets there
                return {}, 0.0, True  # 0 > 0
            return ({j: 1.0}, -bound + 0.0, False) if a > 0 else ({j: -1.0}, bound + 0.0, False)
        return ({j: _float(v, self.parser, cmp.span) for j, v in cy.items()},
                _float(const, self.parser, cmp.span), strict)

    def ref(self, cmp: _Cmp) -> AtomRef:
        cy, const, strict = self.row(cmp)
        coeffs = [0.0] * self.n_out
        for j, v in cy.items():
            coeffs[j] = v
        key = (tuple(coeffs), const, strict)
        return AtomRef(self.rows.setdefault(key, len(self.rows)))


def _negate(f):
    if isinstance(f, _Cmp):
        return f.negated()
    return _Bool("or" if f.op == "and" else "and", tuple(_negate(k) for k in f.kids), f.inputs)


def _to_formula(f, atoms: _Atoms) -> Formula:
    if isinstance(f, _Cmp):
        return atoms.ref(f)
    kids = tuple(_to_formula(k, atoms) for k in f.kids)
    return And(kids) if f.op == "and" else Or(kids)


def parse_vnnlib(text: str, path: str, n_inputs: int | None = None,
                 n_outputs: int | None = None) -> list[Problem]:
    """The property of a ``.vnnlib`` file: one :class:`Problem` named after the file stem.

    ``n_inputs``/``n_outputs``, when given, must equal the declared sizes.
    Raises :class:`~ivspec.errors.SpecError` with ``file:line:col`` diagnostics.
    """
    parser = _Parser(text, path)
    asserts: list = []
    for node in _read(text, path):
        parser.command(node, asserts)
    n_in, n_out = _sizes(parser, n_inputs, n_outputs)
    if not asserts:
        raise parser.fail("V007", "the file asserts nothing", Span.point(path, 1, 1),
                          "a VNN-LIB file asserts the unsafe region")
    whole = _bool("and", asserts)
    first = Span.point(path, 1, 1)
    by_box: dict[tuple, list] = {}
    hull = None
    for xatoms, outs in _split(whole, parser):
        out = None if not outs else outs[0] if len(outs) == 1 else _bool("and", outs)
        lo, hi = _box(xatoms, n_in, parser, first)
        if lo is None:
            hull = hull or hi  # an empty part of the unsafe region: dropped
            continue
        key = (tuple(lo.tolist()), tuple(hi.tolist()))
        by_box.setdefault(key, []).append(out)
    if not by_box:  # the unsafe region is empty: proven, on the closure of a dropped box
        atoms = _Atoms(n_out, parser)
        true = atoms.ref(_Cmp(_ONE, False, first))  # 1 >= 0
        cases = [_case([hull[0]], [hull[1]], atoms, true, n_out)]
    else:
        cases = _cases(by_box, n_out, parser, first)
    return [Problem(
        name=Path(path).stem,
        cases=tuple(cases),
        input_names=tuple(f"X_{i}" for i in range(n_in)),
        output_names=tuple(f"Y_{j}" for j in range(n_out)),
        input_scale=np.ones(n_in), input_offset=np.zeros(n_in),
        output_scale=np.ones(n_out), output_offset=np.zeros(n_out),
        doc=_doc(text),
        source=first,
        inputs_as_written=True,
    )]


def _cases(by_box: dict, n_out: int, parser: _Parser, first: Span) -> list[Case]:
    cases: list[Case] = []
    index: dict[tuple, int] = {}
    boxes: list[tuple[list, list]] = []
    for (lo, hi), outs in by_box.items():
        atoms = _Atoms(n_out, parser)
        safe = [_to_formula(_negate(o), atoms) if o is not None
                else atoms.ref(_Cmp(_ZERO, True, first)) for o in outs]
        formula = safe[0] if len(safe) == 1 else And(tuple(safe))
        case = _case([lo], [hi], atoms, formula, n_out)
        key = case.key()[1]
        if key in index:  # same condition: one case, several boxes
            boxes[index[key]][0].append(lo)
            boxes[index[key]][1].append(hi)
        else:
            index[key] = len(cases)
            cases.append(case)
            boxes.append(([lo], [hi]))
    return [Case(np.array(los), np.array(his), c.coeffs, c.consts, c.strict, c.formula)
            if len(los) > 1 else c for c, (los, his) in zip(cases, boxes, strict=True)]


def _case(lo, hi, atoms: _Atoms, formula: Formula, n_out: int) -> Case:
    rows = list(atoms.rows)
    m = len(rows)
    coeffs = np.array([r[0] for r in rows], dtype=np.float64).reshape(m, n_out)
    return Case(np.array(lo, dtype=np.float64), np.array(hi, dtype=np.float64), coeffs,
                np.array([r[1] for r in rows]), np.array([r[2] for r in rows]), formula)


def _sizes(parser: _Parser, n_inputs: int | None, n_outputs: int | None) -> tuple[int, int]:
    sizes = []
    for table, letter, given, what in ((parser.inputs, "X", n_inputs, "inputs"),
                                       (parser.outputs, "Y", n_outputs, "outputs")):
        declared = len(table)
        missing = [i for i in range(declared) if i not in table]
        if missing:
            extra = max(table)
            raise parser.fail("V003", f"{letter}_{extra} is declared but {letter}_{missing[0]} "
                              "is not", table[extra], f"declare {letter}_0..{letter}_{extra}")
        if declared == 0:
            raise parser.fail("V005", f"the file declares no {what}", Span.point(parser.path, 1, 1),
                              f"add (declare-const {letter}_0 Real) ...")
        if given is not None and given != declared:
            span = table[declared - 1]
            raise parser.fail("V005", f"the file declares {declared} {what} but the model has "
                              f"{given}", span)
        sizes.append(declared)
    return sizes[0], sizes[1]


def _doc(text: str) -> str:
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith(";"):
            doc = stripped.lstrip(";").strip()
            if doc:
                return doc
        elif stripped:
            break
    return ""


# --- export ----------------------------------------------------------------------------------


def export_vnnlib(problem: Problem) -> str:
    """VNN-LIB text asserting the unsafe region of ``problem``: its boxes and the negation
    of each case's formula. Floats are printed exactly, so that they round-trip."""
    n_in, n_out = problem.n_inputs, problem.n_outputs
    lines = [f"; ivspec property {problem.name}"]
    if problem.doc:
        lines += [f"; {line}" for line in problem.doc.splitlines()]
    lines.append("; the unsafe region: the property holds when it is unreachable (unsat)")
    lines.append("")
    lines += [f"(declare-const X_{i} Real)" for i in range(n_in)]
    lines.append("")
    lines += [f"(declare-const Y_{j} Real)" for j in range(n_out)]
    lines.append("")
    terms = []
    for case in problem.cases:
        unsafe = _write_unsafe(case, case.formula)
        for lo, hi in zip(case.lo, case.hi, strict=False):
            terms.append((_bounds(lo, hi), unsafe))
    if len(terms) == 1:
        bounds, unsafe = terms[0]
        lines += [f"(assert {b})" for b in bounds]
        lines.append(f"(assert {unsafe})")
    else:
        lines.append("(assert (or")
        for bounds, unsafe in terms:
            lines.append(f"  (and {' '.join(bounds)}")
            lines.append(f"       {unsafe})")
        lines.append("))")
    return "\n".join(lines) + "\n"


def _num(v: float) -> str:
    """``v`` exactly: its repr where that is exact, else its full decimal expansion (import
    reads numbers exactly, so a shortest repr such as 0.1 would name another number)."""
    v = float(v) + 0.0
    text = repr(v)
    return text if Fraction(text) == Fraction(v) else str(Decimal(v))


def _bounds(lo: np.ndarray, hi: np.ndarray) -> list[str]:
    out = []
    for i, (a, b) in enumerate(zip(lo.tolist(), hi.tolist(), strict=False)):
        out += [f"(>= X_{i} {_num(a)})", f"(<= X_{i} {_num(b)})"]
    return out


def _write_unsafe(case: Case, f: Formula) -> str:
    """``not f`` in VNN-LIB syntax (NNF: And and Or swap, atoms flip)."""
    if isinstance(f, AtomRef):
        return _unsafe_atom(case.coeffs[f.index], float(case.consts[f.index]),
                            bool(case.strict[f.index]))
    op = "or" if isinstance(f, And) else "and"
    return f"({op} {' '.join(_write_unsafe(case, k) for k in f.children)})"


def _unsafe_atom(coeffs: np.ndarray, const: float, strict: bool) -> str:
    # safe: c.y + d > 0 (strict) / >= 0; unsafe: c.y + d <= 0 / < 0, written as (op E -d)
    op = "<=" if strict else "<"
    nz = [(j, float(c)) for j, c in enumerate(coeffs.tolist()) if c != 0]
    if len(nz) == 2 and const == 0 and sorted(c for _, c in nz) == [-1.0, 1.0]:
        pos = next(j for j, c in nz if c == 1.0)
        neg = next(j for j, c in nz if c == -1.0)
        return f"({op} Y_{pos} Y_{neg})"
    if len(nz) == 1 and nz[0][1] == 1.0:
        return f"({op} Y_{nz[0][0]} {_num(-const)})"
    if not nz:
        return f"({op} 0.0 {_num(-const)})"
    parts = " ".join(f"(* {_num(c)} Y_{j})" for j, c in nz)
    expr = f"(+ {parts})" if len(nz) > 1 else parts
    return f"({op} {expr} {_num(-const)})"
