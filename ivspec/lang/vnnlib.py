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
from ivspec.lang.lower import Interface, Stated, lower_stated
from ivspec.problem import (
    FALSE,
    TRUE,
    Atom,
    AtomRef,
    Case,
    Formula,
    Logic,
    Or,
    Problem,
    conj,
    describe_names,
    disj,
    evaluate,
    map_leaves,
    negate,
)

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
_TOKEN = re.compile(
    r"(?P<blank>[ \t\r\f\v]+)|(?P<nl>\n)|(?P<comment>;[^\n]*)|(?P<paren>[()])"
    r"|(?P<atom>[!#-'*-:<-{}~]+)|(?P<quoted>\|[^|\\]*\|)|(?P<string>\"(?:[^\"]|\"\")*\")"
)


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
            if ch in '|"':
                what = "quoted symbol" if ch == "|" else "string"
                raise _error(
                    "V001",
                    f"unterminated {what}",
                    Span.point(path, line, col),
                    text,
                    f"close it with {ch}",
                )
            help = (
                "VNN-LIB is ASCII: numbers use the digits 0-9, names the letters A-Z, a-z"
                if ord(ch) > 127
                else "remove it"
            )
            raise _error(
                "V008",
                f"unexpected character {_char_name(ch)}",
                Span.point(path, line, col),
                text,
                help,
            )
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
                raise _error(
                    "V010",
                    f"parentheses nest deeper than {MAX_DEPTH}",
                    span,
                    text,
                    "flatten the formula: (and a b c ...) takes any number of operands",
                )
            stack.append(([], span))
        elif tok == ")":
            if not stack:
                raise _error("V001", "unbalanced ')'", span, text, "remove it")
            items, start = stack.pop()
            node = _List(tuple(items), Span(path, start.line, start.column, span.line, span.column))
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
        return _Lin(
            {i: k * v for i, v in self.cx.items()},
            {j: k * v for j, v in self.cy.items()},
            k * self.const,
        )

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


def _atom_of(expr: _Lin, strict: bool) -> Atom:
    """``expr > 0`` (``>= 0`` when not strict) as an exact :class:`Atom` over all the
    variables: ``Y_j`` is term ``j``, ``X_i`` is term ``~i`` (that is ``-1 - i``)."""
    terms = [(j, v) for j, v in expr.cy.items()] + [(~i, v) for i, v in expr.cx.items()]
    return Atom(tuple(sorted(terms)), expr.const, strict)


def _inputs_of(atom: Atom) -> dict[int, Fraction]:
    """The input coefficients of an exact atom: ``{i: c}`` for the term ``c * X_i``."""
    return {~t: c for t, c in atom.terms if t < 0}


def _constrains_outputs(atom: Atom) -> bool:
    return any(t >= 0 for t, _ in atom.terms)


class _Parser:
    def __init__(self, text: str, path: str) -> None:
        self.text = text
        self.path = path
        self.inputs: dict[int, Span] = {}
        self.outputs: dict[int, Span] = {}
        self.numbers: dict[str, Fraction | None] = {}
        self.spans: dict[Atom, Span] = {}
        """Where each atom (and its negation) is first written, for diagnostics."""
        self.output_spans: dict[Atom, Span] = {}
        """Where each float64 atom of the safe conditions comes from (``_safe``)."""

    def fail(self, code: str, message: str, span: Span | None, help: str | None = None):
        return _error(code, message, span, self.text, help)

    def atom(self, expr: _Lin, strict: bool, span: Span) -> Atom:
        atom = _atom_of(expr, strict)
        self.spans.setdefault(atom, span)
        self.spans.setdefault(atom.negate(), span)
        return atom

    def head(self, node: _List) -> str:
        if not node.items or not isinstance(node.items[0], _Atom):
            raise self.fail("V001", "expected a command or an operator after '('", node.span)
        return node.items[0].text

    def command(self, node, asserts: list) -> None:
        if not isinstance(node, _List):
            raise self.fail(
                "V001",
                f"unexpected '{node.text}' at top level",
                node.span,
                "top-level forms are (declare-const ...) and (assert ...)",
            )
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
            raise self.fail(
                "V002",
                f"unknown command '{head}'",
                node.items[0].span,
                "VNN-LIB files hold declare-const and assert",
            )

    def declare(self, node: _List) -> None:
        items = node.items
        if len(items) != 3 or not all(isinstance(i, _Atom) for i in items[1:]):
            raise self.fail("V001", "expected (declare-const NAME Real)", node.span)
        name, sort = items[1], items[2]
        match = _VAR.fullmatch(name.text)
        if not match:
            raise self.fail(
                "V003",
                f"cannot declare '{name.text}': names are X_i and Y_j",
                name.span,
                "i and j are 0, 1, 2, ... (no leading zeros, at most 9 digits)",
            )
        if sort.text != "Real":
            raise self.fail(
                "V004", f"'{name.text}' is declared {sort.text}; only Real is supported", sort.span
            )
        table = self.inputs if match.group(1) == "X" else self.outputs
        index = int(match.group(2))
        if index in table:
            raise self.fail("V003", f"'{name.text}' is declared twice", name.span)
        table[index] = name.span

    def formula(self, node, negate: bool) -> Formula:
        """The negation normal form of ``node`` (of ``not node`` when ``negate``), over exact
        atoms on inputs and outputs. Nesting is kept as written; MAX_DEPTH bounds it."""
        if isinstance(node, _Atom):
            if node.text in ("true", "false"):
                value = (node.text == "true") != negate
                one = _Lin({}, {}, Fraction(1 if value else 0))
                return self.atom(one, not value, node.span)  # 1 >= 0, 0 > 0
            raise self.fail("V001", f"expected a formula, found '{node.text}'", node.span)
        head = self.head(node)
        args = node.items[1:]
        if head in ("and", "or"):
            if not args:
                raise self.fail("V001", f"'{head}' needs operands", node.span)
            parts = [self.formula(a, negate) for a in args]
            return conj(parts) if (head == "and") != negate else disj(parts)
        if head == "not":
            if len(args) != 1:
                raise self.fail("V001", "'not' takes one formula", node.span)
            return self.formula(args[0], not negate)
        if head in _COMPARISONS:
            return self.comparison(node, head, args, negate)
        raise self.fail(
            "V004",
            f"unsupported operator '{head}' in a formula",
            node.items[0].span,
            "formulas use and, or, not, <=, >=, <, >, =",
        )

    def comparison(self, node: _List, op: str, args, negate: bool) -> Formula:
        if len(args) < 2:
            raise self.fail("V001", f"'{op}' needs two operands", node.span)
        terms = [self.term(a) for a in args]
        atoms = []
        for left, right in zip(terms, terms[1:], strict=False):
            if op in ("<=", "<"):
                atoms.append(self.atom(_Lin.total([right, left], [1, -1]), op == "<", node.span))
            elif op in (">=", ">"):
                atoms.append(self.atom(_Lin.total([left, right], [1, -1]), op == ">", node.span))
            else:
                atoms.append(self.atom(_Lin.total([right, left], [1, -1]), False, node.span))
                atoms.append(self.atom(_Lin.total([left, right], [1, -1]), False, node.span))
        if negate:
            return disj([a.negate() for a in atoms])
        return conj(atoms)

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
                raise self.fail(
                    "V009",
                    f"'{text}' is not a finite number",
                    node.span,
                    "bounds and coefficients are finite decimal numbers",
                )
            if _NUMBERISH.match(text) and not _VAR.fullmatch(text):
                raise self.fail(
                    "V009",
                    f"malformed number '{text}'",
                    node.span,
                    "numbers look like 3, -0.5, 1.25e-3",
                )
            return None
        if len(text) > MAX_NUMBER_CHARS:
            raise self.fail(
                "V009",
                f"a number of {len(text)} characters (at most {MAX_NUMBER_CHARS})",
                node.span,
            )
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
        raise self.fail(
            "V009",
            f"the number '{text}' is out of range ({what} float64)",
            node.span,
            "numbers are read as float64: at most about 1.8e308 in size",
        )

    def term(self, node) -> _Lin:
        if isinstance(node, _Atom):
            value = self.number(node)
            if value is not None:
                return _Lin({}, {}, value)
            match = _VAR.fullmatch(node.text)
            if not match:
                raise self.fail(
                    "V003",
                    f"unknown name '{node.text}'",
                    node.span,
                    "variables are X_i (inputs) and Y_j (outputs)",
                )
            index = int(match.group(2))
            table = self.inputs if match.group(1) == "X" else self.outputs
            if index not in table:
                raise self.fail(
                    "V003",
                    f"'{node.text}' is used but not declared",
                    node.span,
                    f"add (declare-const {node.text} Real)",
                )
            one = {index: Fraction(1)}
            return (
                _Lin(one, {}, Fraction(0)) if match.group(1) == "X" else _Lin({}, one, Fraction(0))
            )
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
        raise self.fail(
            "V004",
            f"unsupported term '{head}'",
            node.items[0].span,
            "terms are numbers, X_i, Y_j, (+ ...), (- ...), (* c t), (/ t c)",
        )


# --- lowering to Problem ---------------------------------------------------------------------


def _split(f: Formula, parser: _Parser) -> list[tuple[list[Atom], list[Formula]]]:
    """``f`` as a disjunction of (input atoms, conjunction of output formulas) terms; a part
    of ``f`` that constrains no input is one term ``([], [part])``."""
    if isinstance(f, Atom):
        inputs = _inputs_of(f)
        if inputs and _constrains_outputs(f):
            raise parser.fail(
                "V004",
                "a constraint mixes inputs and outputs",
                parser.spans[f],
                "constrain inputs and outputs separately",
            )
        return [([f], [])] if inputs else [([], [f])]
    parts = [_split(k, parser) for k in f.children]
    if all(len(p) == 1 and not p[0][0] for p in parts):  # no input below
        return [([], [f])]
    if isinstance(f, Or):
        return [t for p in parts for t in p]
    # operands with one term are gathered once; only the others multiply out
    fixed_x: list[Atom] = []
    fixed_o: list[Formula] = []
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


def _box(atoms: list[Atom], n_in: int, parser: _Parser, stmt_span: Span):
    """The float64 box of one term: (lo, hi), or (None, hull) when no float64 input satisfies
    the bounds as written (hull: the real box's closure, rounded outward, or None)."""
    lo: list = [None] * n_in  # (bound, strict), the tightest so far
    hi: list = [None] * n_in
    for atom in atoms:
        inputs = _inputs_of(atom)
        if len(inputs) != 1:
            raise parser.fail(
                "V004",
                "only bounds on single inputs are supported (a box)",
                parser.spans[atom],
                "write each bound as (<= X_i c) or (>= X_i c)",
            )
        ((i, a),) = inputs.items()
        bound = -atom.const / a  # a x + const > 0 (>= 0)
        if abs(bound) > _MAX:
            raise parser.fail(
                "V009", f"a bound of X_{i} is out of range (beyond float64)", parser.spans[atom]
            )
        if a > 0:  # x > bound
            if lo[i] is None or bound > lo[i][0] or (bound == lo[i][0] and atom.strict):
                lo[i] = (bound, atom.strict)
        elif hi[i] is None or bound < hi[i][0] or (bound == hi[i][0] and atom.strict):
            hi[i] = (bound, atom.strict)
    for i in range(n_in):
        for side, arr in (("lower", lo), ("upper", hi)):
            if arr[i] is None:
                span = parser.spans[atoms[0]] if atoms else stmt_span
                raise parser.fail(
                    "V006",
                    f"X_{i} has no {side} bound in one of the input boxes",
                    span,
                    f"assert (>= X_{i} c) and (<= X_{i} c)",
                )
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
    hull = (
        np.array([_down(min(lo[i][0], hi[i][0]), False) for i in range(n_in)]),
        np.array([_up(max(lo[i][0], hi[i][0]), False) for i in range(n_in)]),
    )
    return None, hull


def _float(q: Fraction, parser: _Parser, span: Span | None) -> float:
    if abs(q) > _MAX:
        raise parser.fail(
            "V009", "a coefficient of an output constraint is out of range (beyond float64)", span
        )
    return float(q) + 0.0


def _output_atom(atom: Atom, parser: _Parser) -> Atom:
    """An exact atom on outputs as a float64 :class:`Atom`.

    Coefficients and constants that are float64 values are kept as written (the atom is
    then exact). Otherwise an atom on one output becomes ``y >= t`` or ``-y >= -t`` with
    ``t`` rounded so that it holds of exactly the same float64 outputs; an atom on
    several outputs takes the nearest float64 of each number.
    """
    cy, const, strict = dict(atom.terms), atom.const, atom.strict
    span = parser.spans.get(atom)

    def made(terms: dict, c: float, s: bool) -> Atom:
        return Atom(tuple((j, v) for j, v in sorted(terms.items()) if v != 0), c, s)

    exact = (
        all(Fraction(float(v)) == v for v in cy.values() if abs(v) <= _MAX)
        and abs(const) <= _MAX
        and Fraction(float(const)) == const
    )
    if exact:
        return made({j: _float(v, parser, span) for j, v in cy.items()}, float(const) + 0.0, strict)
    if not cy:  # a constant: decided exactly, as 1 >= 0 (true) or 0 > 0 (false)
        return TRUE if (const > 0 if strict else const >= 0) else FALSE
    if len(cy) == 1:
        ((j, a),) = cy.items()
        t = -const / a  # a y + const > 0 (>= 0): y above t when a > 0, below when a < 0
        if abs(t) > _MAX:  # no finite float64 output reaches t: true (1 >= 0) or false
            return TRUE if (t < 0) == (a > 0) else FALSE
        bound = _up(t, strict) if a > 0 else _down(t, strict)
        if not math.isfinite(bound):  # beyond the largest float64: no output gets there
            return FALSE  # 0 > 0
        return made({j: 1.0}, -bound + 0.0, False) if a > 0 else made({j: -1.0}, bound + 0.0, False)
    return made(
        {j: _float(v, parser, span) for j, v in cy.items()}, _float(const, parser, span), strict
    )


def parse_vnnlib(
    text: str,
    path: str,
    n_inputs: int | None = None,
    n_outputs: int | None = None,
    *,
    head: str | None = None,
) -> list[Problem]:
    """The property of a ``.vnnlib`` file: one :class:`Problem` named after the file stem.

    ``n_inputs``/``n_outputs``, when given, must equal the declared sizes (E311).
    Raises :class:`~ivspec.errors.SpecError` with ``file:line:col`` diagnostics. ``head``:
    the network's final Softmax or LogSoftmax, if any: an output condition it does not
    decide is M008 (:class:`~ivspec.errors.ModelError`) at the comparison written.
    """
    parser = _Parser(text, path)
    asserts: list = []
    for node in _read(text, path):
        parser.command(node, asserts)
    interface = _interface(parser)
    interface.check_sizes(n_inputs, n_outputs)
    n_in = len(interface.input_names)
    if not asserts:
        raise parser.fail(
            "V007",
            "the file asserts nothing",
            Span.point(path, 1, 1),
            "a VNN-LIB file asserts the unsafe region",
        )
    first = Span.point(path, 1, 1)
    by_box: dict[tuple, list] = {}
    hull = None
    for xatoms, outs in _split(conj(asserts), parser):
        lo, hi = _box(xatoms, n_in, parser, first)
        if lo is None:
            hull = hull or hi  # an empty part of the unsafe region: dropped
            continue
        key = (tuple(lo.tolist()), tuple(hi.tolist()))
        by_box.setdefault(key, []).append(conj(outs) if outs else None)
    if not by_box:  # the unsafe region is empty: proven, on the closure of a dropped box
        cases = [([hull], TRUE)]
    else:  # safe: no unsafe output condition of the box holds
        cases = [
            ([(lo, hi)], conj([_safe(o, parser) for o in outs]))
            for (lo, hi), outs in by_box.items()
        ]
    stated = Stated(Path(path).stem, tuple(cases), _doc(text), first, parser.output_spans)
    return lower_stated([stated], interface, head=head)


def _safe(unsafe: Formula | None, parser: _Parser) -> Formula:
    """``not unsafe`` over float64 atoms; FALSE when the box is unsafe whatever the outputs."""
    if unsafe is None:
        return FALSE

    def output(atom: Atom) -> Atom:
        out = _output_atom(atom, parser)
        if atom in parser.spans:
            parser.output_spans.setdefault(out, parser.spans[atom])
        return out

    return map_leaves(negate(unsafe), output)


def _interface(parser: _Parser) -> Interface:
    """What the file declares: X_0..X_n-1 and Y_0..Y_m-1 (V003 for a gap, V005 for none)."""
    names = []
    for table, letter, what in ((parser.inputs, "X", "inputs"), (parser.outputs, "Y", "outputs")):
        declared = len(table)
        missing = [i for i in range(declared) if i not in table]
        if missing:
            extra = max(table)
            raise parser.fail(
                "V003",
                f"{letter}_{extra} is declared but {letter}_{missing[0]} is not",
                table[extra],
                f"declare {letter}_0..{letter}_{extra}",
            )
        if declared == 0:
            raise parser.fail(
                "V005",
                f"the file declares no {what}",
                Span.point(parser.path, 1, 1),
                f"add (declare-const {letter}_0 Real) ...",
            )
        names.append(tuple(f"{letter}_{i}" for i in range(declared)))
    n_in, n_out = len(names[0]), len(names[1])
    return Interface(
        names[0],
        names[1],
        np.ones(n_in),
        np.zeros(n_in),
        np.ones(n_out),
        np.zeros(n_out),
        described=(describe_names(names[0]), describe_names(names[1])),
        spans=(parser.inputs[n_in - 1], parser.outputs[n_out - 1]),
        sources={parser.path: parser.text},
        inputs_as_written=True,
    )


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
        unsafe = _write_unsafe(case)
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


def _write_unsafe(case: Case) -> str:
    """``not formula`` of a case in VNN-LIB syntax: its atoms as :class:`Atom`, negated by
    :func:`~ivspec.problem.negate`, then written."""

    def atom(ref: AtomRef) -> Atom:
        row = case.coeffs[ref.index].tolist()
        terms = tuple((j, c) for j, c in enumerate(row) if c != 0)
        return Atom(terms, float(case.consts[ref.index]), bool(case.strict[ref.index]))

    return evaluate(negate(map_leaves(case.formula, atom)), _atom_text, _TEXT)


_TEXT = Logic(lambda parts: f"(and {' '.join(parts)})", lambda parts: f"(or {' '.join(parts)})")
"""Reads a formula over atoms as VNN-LIB text (with :func:`~ivspec.problem.evaluate`)."""


def _atom_text(atom: Atom) -> str:
    """``e.y + k > 0`` (``>= 0``) written as ``(< c.y k)`` (``<=``) with ``c = -e``: the
    orientation VNN-LIB files use for an unsafe output constraint."""
    op = "<" if atom.strict else "<="
    nz = [(j, -c) for j, c in atom.terms]
    bound = atom.const
    if len(nz) == 2 and bound == 0 and sorted(c for _, c in nz) == [-1.0, 1.0]:
        pos = next(j for j, c in nz if c == 1.0)
        neg = next(j for j, c in nz if c == -1.0)
        return f"({op} Y_{pos} Y_{neg})"
    if len(nz) == 1 and nz[0][1] == 1.0:
        return f"({op} Y_{nz[0][0]} {_num(bound)})"
    if not nz:
        return f"({op} 0.0 {_num(bound)})"
    parts = " ".join(f"(* {_num(c)} Y_{j})" for j, c in nz)
    expr = f"(+ {parts})" if len(nz) > 1 else parts
    return f"({op} {expr} {_num(bound)})"
