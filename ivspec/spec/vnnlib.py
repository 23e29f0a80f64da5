"""VNN-LIB 1.0 import and export (the property format of VNN-COMP).

A ``.vnnlib`` file asserts the UNSAFE region: inputs ``X_i`` in some boxes and
outputs ``Y_j`` meeting a condition. The property ivspec verifies is its
negation, so for every (box, unsafe output condition) pair the case formula
is the negation normal form of ``not condition``; VIOLATED means the
asserted region is reachable (``sat``). See docs/vnnlib.md.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ivspec.errors import Diagnostic, Span, SpecError
from ivspec.problem import And, AtomRef, Case, Formula, Or, Problem

MAX_TERMS = 100_000
"""Most (box, condition) terms the disjunctive expansion may produce."""

_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")
_VAR = re.compile(r"([XY])_(\d+)$")
_IGNORED = {"check-sat", "get-model", "exit", "set-logic", "set-info", "set-option"}
_COMPARISONS = ("<=", ">=", "<", ">", "=")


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


def _tokens(text: str, path: str) -> Iterator[tuple[str, Span]]:
    line, col, i, n = 1, 1, 0, len(text)
    while i < n:
        ch = text[i]
        if ch == "\n":
            line, col, i = line + 1, 1, i + 1
        elif ch.isspace():
            col, i = col + 1, i + 1
        elif ch == ";":
            while i < n and text[i] != "\n":
                i += 1
        elif ch in "()":
            yield ch, Span.point(path, line, col)
            col, i = col + 1, i + 1
        else:
            j = i
            while j < n and not text[j].isspace() and text[j] not in "();":
                j += 1
            yield text[i:j], Span(path, line, col, line, col + j - i - 1)
            col, i = col + j - i, j


def _read(text: str, path: str) -> list[_Atom | _List]:
    stack: list[tuple[list, Span]] = []
    top: list[_Atom | _List] = []
    for tok, span in _tokens(text, path):
        if tok == "(":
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
    """``x . cx + y . cy + const`` with sparse coefficients."""

    cx: dict
    cy: dict
    const: float

    def scaled(self, k: float) -> _Lin:
        return _Lin({i: k * v for i, v in self.cx.items()}, {j: k * v for j, v in self.cy.items()},
                    k * self.const)

    def plus(self, other: _Lin, sign: float = 1.0) -> _Lin:
        cx, cy = dict(self.cx), dict(self.cy)
        for i, v in other.cx.items():
            cx[i] = cx[i] + sign * v if i in cx else sign * v
        for j, v in other.cy.items():
            cy[j] = cy[j] + sign * v if j in cy else sign * v
        return _Lin(cx, cy, self.const + sign * other.const)

    @property
    def is_const(self) -> bool:
        return not any(self.cx.values()) and not any(self.cy.values())


@dataclass(frozen=True, slots=True)
class _Cmp:
    """Atom ``expr > 0`` (strict) or ``expr >= 0``."""

    expr: _Lin
    strict: bool
    span: Span

    def negated(self) -> _Cmp:
        return _Cmp(self.expr.scaled(-1.0), not self.strict, self.span)


@dataclass(frozen=True, slots=True)
class _Bool:
    op: str  # "and" | "or"
    kids: tuple


class _Parser:
    def __init__(self, text: str, path: str) -> None:
        self.text = text
        self.path = path
        self.inputs: dict[int, Span] = {}
        self.outputs: dict[int, Span] = {}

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
        match = _VAR.match(name.text)
        if not match:
            raise self.fail("V003", f"cannot declare '{name.text}': names are X_i and Y_j",
                            name.span)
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
                zero = _Lin({}, {}, 0.0)
                return _Cmp(zero, not value, node.span)  # 0 >= 0 is true, 0 > 0 false
            raise self.fail("V001", f"expected a formula, found '{node.text}'", node.span)
        head = self.head(node)
        args = node.items[1:]
        if head in ("and", "or"):
            if not args:
                raise self.fail("V001", f"'{head}' needs operands", node.span)
            op = head if not negate else ("or" if head == "and" else "and")
            kids = tuple(self.formula(a, negate) for a in args)
            return kids[0] if len(kids) == 1 else _Bool(op, kids)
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
                atoms.append(_Cmp(right.plus(left, -1.0), op == "<", node.span))
            elif op in (">=", ">"):
                atoms.append(_Cmp(left.plus(right, -1.0), op == ">", node.span))
            else:
                atoms.append(_Cmp(right.plus(left, -1.0), False, node.span))
                atoms.append(_Cmp(left.plus(right, -1.0), False, node.span))
        if negate:
            atoms = [a.negated() for a in atoms]
            return atoms[0] if len(atoms) == 1 else _Bool("or", tuple(atoms))
        return atoms[0] if len(atoms) == 1 else _Bool("and", tuple(atoms))

    def term(self, node) -> _Lin:
        if isinstance(node, _Atom):
            if _NUMBER.match(node.text):
                return _Lin({}, {}, float(node.text))
            match = _VAR.match(node.text)
            if not match:
                raise self.fail("V003", f"unknown name '{node.text}'", node.span,
                                "variables are X_i (inputs) and Y_j (outputs)")
            index = int(match.group(2))
            table = self.inputs if match.group(1) == "X" else self.outputs
            if index not in table:
                raise self.fail("V003", f"'{node.text}' is used but not declared", node.span,
                                f"add (declare-const {node.text} Real)")
            return _Lin({index: 1.0}, {}, 0.0) if match.group(1) == "X" else \
                _Lin({}, {index: 1.0}, 0.0)
        head = self.head(node)
        args = [self.term(a) for a in node.items[1:]]
        if not args:
            raise self.fail("V001", f"'{head}' needs operands", node.span)
        if head == "+":
            total = args[0]
            for a in args[1:]:
                total = total.plus(a)
            return total
        if head == "-":
            if len(args) == 1:
                return args[0].scaled(-1.0)
            total = args[0]
            for a in args[1:]:
                total = total.plus(a, -1.0)
            return total
        if head == "*":
            factor, linear = 1.0, None
            for a in args:
                if a.is_const:
                    factor *= a.const
                elif linear is None:
                    linear = a
                else:
                    raise self.fail("V004", "a product of variables is not linear", node.span)
            return _Lin({}, {}, factor) if linear is None else linear.scaled(factor)
        if head == "/" and len(args) == 2 and args[1].is_const and args[1].const != 0:
            return args[0].scaled(1.0 / args[1].const)
        raise self.fail("V004", f"unsupported term '{head}'", node.items[0].span,
                        "terms are numbers, X_i, Y_j, (+ ...), (- ...), (* c t)")


# --- lowering to Problem ---------------------------------------------------------------------


def _split(f, parser: _Parser) -> list[tuple[list[_Cmp], tuple]]:
    """``f`` as a disjunction of (input atoms, conjunction of output formulas) terms."""
    if isinstance(f, _Cmp):
        if any(f.expr.cx.values()) and any(f.expr.cy.values()):
            raise parser.fail("V004", "a constraint mixes inputs and outputs", f.span,
                              "constrain inputs and outputs separately")
        if any(f.expr.cx.values()):
            return [([f], ())]
        return [([], (f,))]
    if not _has_inputs(f):
        return [([], (f,))]
    parts = [_split(k, parser) for k in f.kids]
    if f.op == "or":
        return [t for p in parts for t in p]
    terms: list[tuple[list[_Cmp], tuple]] = [([], ())]
    for part in parts:
        if len(terms) * len(part) > MAX_TERMS:
            raise parser.fail("V004", f"the formula expands to more than {MAX_TERMS} boxes", None)
        terms = [(xa + xb, oa + ob) for xa, oa in terms for xb, ob in part]
    return terms


def _has_inputs(f) -> bool:
    if isinstance(f, _Cmp):
        return any(f.expr.cx.values())
    return any(_has_inputs(k) for k in f.kids)


def _box(atoms: list[_Cmp], n_in: int, parser: _Parser, stmt_span: Span | None):
    lo, hi = np.full(n_in, -np.inf), np.full(n_in, np.inf)
    for atom in atoms:
        nz = {i: v for i, v in atom.expr.cx.items() if v != 0}
        if len(nz) != 1:
            raise parser.fail("V004", "only bounds on single inputs are supported (a box)",
                              atom.span, "write each bound as (<= X_i c) or (>= X_i c)")
        (i, a), = nz.items()
        bound = -atom.expr.const / a  # a * x + const >= 0
        if a > 0:
            lo[i] = max(lo[i], bound)
        else:
            hi[i] = min(hi[i], bound)
    for i in range(n_in):
        for side, arr in (("lower", lo), ("upper", hi)):
            if not np.isfinite(arr[i]):
                span = atoms[0].span if atoms else stmt_span
                raise parser.fail("V006", f"X_{i} has no {side} bound in one of the input boxes",
                                  span, f"assert (>= X_{i} c) and (<= X_{i} c)")
    return lo, hi


class _Atoms:
    """Atoms of one case, deduplicated, in ``coeffs . y + const > 0 / >= 0`` form."""

    def __init__(self, n_out: int) -> None:
        self.n_out = n_out
        self.rows: list[tuple[tuple[float, ...], float, bool]] = []

    def ref(self, cmp: _Cmp) -> AtomRef:
        coeffs = [0.0] * self.n_out
        for j, v in cmp.expr.cy.items():
            coeffs[j] = v + 0.0
        row = (tuple(c + 0.0 for c in coeffs), cmp.expr.const + 0.0, cmp.strict)
        if row not in self.rows:
            self.rows.append(row)
        return AtomRef(self.rows.index(row))


def _negate(f):
    if isinstance(f, _Cmp):
        return f.negated()
    return _Bool("or" if f.op == "and" else "and", tuple(_negate(k) for k in f.kids))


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
    whole = asserts[0] if len(asserts) == 1 else _Bool("and", tuple(asserts))
    first = Span.point(path, 1, 1)
    by_box: dict[tuple, list] = {}
    for xatoms, outs in _split(whole, parser):
        out = None if not outs else outs[0] if len(outs) == 1 else _Bool("and", outs)
        lo, hi = _box(xatoms, n_in, parser, first)
        lo, hi = lo + 0.0, hi + 0.0
        if np.any(lo > hi):
            continue  # an empty part of the unsafe region
        key = (tuple(lo.tolist()), tuple(hi.tolist()))
        by_box.setdefault(key, []).append(out)
    if not by_box:
        raise parser.fail("V007", "every input box of the unsafe region is empty", first,
                          "check the bounds: each needs lower <= upper")
    cases: list[Case] = []
    index: dict[tuple, int] = {}
    for (lo, hi), outs in by_box.items():
        atoms = _Atoms(n_out)
        safe = [_to_formula(_negate(o), atoms) if o is not None
                else atoms.ref(_Cmp(_Lin({}, {}, 0.0), True, first)) for o in outs]
        formula = safe[0] if len(safe) == 1 else And(tuple(safe))
        case = _case([lo], [hi], atoms, formula, n_out)
        key = case.key()[1]
        if key in index:  # same condition: one case, several boxes
            old = cases[index[key]]
            cases[index[key]] = Case(np.vstack([old.lo, lo]), np.vstack([old.hi, hi]), old.coeffs,
                                     old.consts, old.strict, old.formula)
        else:
            index[key] = len(cases)
            cases.append(case)
    return [Problem(
        name=Path(path).stem,
        cases=tuple(cases),
        input_names=tuple(f"X_{i}" for i in range(n_in)),
        output_names=tuple(f"Y_{j}" for j in range(n_out)),
        input_scale=np.ones(n_in), input_offset=np.zeros(n_in),
        output_scale=np.ones(n_out), output_offset=np.zeros(n_out),
        doc=_doc(text),
        source=first,
    )]


def _case(lo, hi, atoms: _Atoms, formula: Formula, n_out: int) -> Case:
    m = len(atoms.rows)
    coeffs = np.array([r[0] for r in atoms.rows], dtype=np.float64).reshape(m, n_out)
    return Case(np.array(lo, dtype=np.float64), np.array(hi, dtype=np.float64), coeffs,
                np.array([r[1] for r in atoms.rows]), np.array([r[2] for r in atoms.rows]),
                formula)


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
    of each case's formula. Floats are printed with ``repr`` so that they round-trip."""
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
    return repr(float(v) + 0.0)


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
