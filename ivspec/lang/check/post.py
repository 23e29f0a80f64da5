"""Postconditions -> the formula: POST in negation normal form over linear atoms on the
outputs (:class:`~ivspec.problem.Atom`, raw units), the one formula of ``problem.py``; and
where each atom is written (the comparison it comes from), for diagnostics that lowering
gives about one atom."""

from __future__ import annotations

from ivspec.errors import Span
from ivspec.lang import ast
from ivspec.lang.check.values import (
    Const,
    Decision,
    Elems,
    Interval,
    Lin,
    Quant,
    Scope,
    as_lin,
    sub,
)
from ivspec.problem import TRUE, And, Atom, Formula, Or, conj, disj, fold, negate


class Postconditions:
    """POST of each property, read through a :class:`Scope`."""

    def __init__(self, scope: Scope) -> None:
        self.scope = scope
        self.written: list[tuple[Formula, Span]] = []
        """Each comparison of the postcondition being read: its formula and its place."""

    def read(self, e: ast.Expr) -> tuple[Formula, tuple[tuple[Formula, Span], ...]]:
        """A property's postcondition, constants folded away, and each comparison's formula
        with its place (:meth:`~ivspec.lang.check.CheckedProperty.atom_spans`)."""
        self.written = []
        return fold(self.formula(e)), tuple(self.written)

    def formula(self, e: ast.Expr) -> Formula:
        match e:
            case ast.And():
                return And(tuple(self.formula(part) for part in e.parts))
            case ast.Or():
                return Or(tuple(self.formula(part) for part in e.parts))
            case ast.Not():
                return negate(self.formula(e.operand))
            case ast.Member():
                return self.note(self.member(e), e)
            case ast.Compare():
                return self.note(self.compare(e), e)
        self.scope.fail("E319", "expected a condition on outputs, like 'y0 < y1'", e)

    def note(self, f: Formula, e: ast.Expr) -> Formula:
        """``f``, noted as written at ``e``."""
        if e.span is not None:
            self.written.append((f, e.span))
        return f

    def member(self, e: ast.Member) -> Formula:
        s = self.scope
        parts: list[Formula] = []
        for item in e.items:
            v = s.value(item) if not isinstance(item, ast.Range) else None
            if isinstance(v, Decision):
                target = s.value(e.target)
                if not isinstance(target, Elems) or target.kind != "output":
                    s.fail("E313", f"{v.kind} is 'in' a list of outputs, like [y1, y2]",
                           e.target)  # fmt: skip
                # `argmax in L` is lowered as `argmax != k` for every k outside L: the same
                # set (argmax is exactly one output), but a conjunction of disjunctions of
                # single comparisons, which bounds decide on boxes that a boundary between
                # two members of L crosses; the disjunction of `argmax == k` is undecidable
                # on every such box.
                among = v.among if v.among is not None else range(s.n_outputs)
                for k in target.indices:
                    self.decision(v, k, e.target)  # reports an output outside the choice
                outside = [k for k in among if k not in target.indices]
                f = conj([negate(self.decision(v, k, e.target)) for k in outside]) \
                    if outside else TRUE  # fmt: skip
                parts.append(negate(f) if e.negated else f)
                continue
            indices = [i for i, _ in s.list_item(item)] if v is None else None
            if v is not None:
                if not isinstance(v, Elems):
                    s.fail("E302", "expected outputs before 'in'", item)
                indices = list(v.indices)
                if v.kind != "output":
                    s.fail(
                        "E305",
                        "inputs cannot appear in the postcondition",
                        item,
                        help="conditions on inputs go before '=>'",
                    )
            iv = s.interval(e.target)
            for i in indices:
                f = And((Atom(((i, 1.0),), -iv.lo, False), Atom(((i, -1.0),), iv.hi, False)))
                parts.append(negate(f) if e.negated else f)
        return conj(parts)

    def decision(self, d: Decision, k: int, node) -> Formula:
        """``argmax == y_k`` with ties to the lowest index (``argmin`` mirrored)."""
        s = self.scope
        sign = 1.0 if d.kind == "argmax" else -1.0
        among = d.among if d.among is not None else range(s.n_outputs)
        if k not in among:
            s.fail("E313", f"{d.kind} never chooses an output outside its list", node)
        atoms = [Atom(((k, sign), (j, -sign)), 0.0, j < k) for j in among if j != k]
        if not atoms:
            s.fail("E313", f"{d.kind} needs at least two outputs to choose from", node)
        return conj(atoms)

    def compare(self, e: ast.Compare) -> Formula:
        s = self.scope
        if len(e.ops) == 2:
            s.one_way(e)
            first = ast.Compare(e.operands[:2], e.ops[:1], span=e.span)
            second = ast.Compare(e.operands[1:], e.ops[1:], span=e.span)
            return And((self.compare(first), self.compare(second)))
        (left, right), op = e.operands, e.ops[0]
        lv = None if isinstance(left, ast.ListExpr) else s.value(left)
        rv = None if isinstance(right, ast.ListExpr) else s.value(right)
        if isinstance(lv, Decision) or isinstance(rv, Decision):
            dec, other, node = (lv, right, right) if isinstance(lv, Decision) else (rv, left, left)
            ov = s.value(other)
            if op not in ("==", "!=") or not (isinstance(ov, Elems) and ov.single
                                              and ov.kind == "output"):  # fmt: skip
                s.fail("E313", f"{dec.kind} is compared with one output: "
                       f"'{dec.kind} == y3', '{dec.kind} != y3'", e)  # fmt: skip
            f = self.decision(dec, ov.indices[0], node)
            return negate(f) if op == "!=" else f
        if op in ("==", "!="):
            s.fail(
                "E307",
                f"'{op}' between outputs has measure zero",
                e,
                help="use two inequalities, or a bound 'y0 in [a, b]'",
            )
        # the list forms
        if isinstance(left, ast.ListExpr) or isinstance(right, ast.ListExpr):
            list_form_ok = op in ("<", "<=") and not (
                isinstance(left, ast.ListExpr) and isinstance(right, ast.ListExpr)
            )
            if not list_form_ok:
                s.fail(
                    "E304",
                    "a bare list is only allowed as 'y0 < [L]' or '[L] < y0'",
                    e,
                    help="write any(...) or all(...) for other comparisons with a list",
                )
            if isinstance(left, ast.ListExpr):
                lv = self.quant_list(left, "all")
            else:
                rv = self.quant_list(right, "any")
        lhs, rhs = self.sides(lv, left), self.sides(rv, right)
        outer, inner = lhs, rhs
        expanded = isinstance(lv, Quant) or isinstance(rv, Quant)

        def atom(a: Lin, b: Lin) -> Atom:
            diff = sub(a, b) if op in (">", ">=") else sub(b, a)
            if not diff.terms:
                s.fail("E305", "the comparison involves no output", e)
            terms = tuple(sorted((i, c) for i, c in diff.terms.items() if c != 0))
            out = Atom(terms, diff.const, op in ("<", ">"))
            # an atom whose outputs cancel is a constant: a list naming the compared output
            # (y1 < [y0..y2]) or a family member (y{j} < y1 at j = 1) folds it silently
            if not terms and not expanded and not s.env:
                truth = "true" if out.constant else "false"
                s.warn(
                    "W305",
                    f"the comparison is always {truth} (its outputs cancel)",
                    e,
                    help="compare different outputs, or drop the comparison",
                )
            return out

        rows = []
        for a in outer[1]:
            cols = [atom(a, b) for b in inner[1]]
            rows.append(conj(cols) if inner[0] == "all" else disj(cols))
        return fold(conj(rows) if outer[0] == "all" else disj(rows))

    def quant_list(self, node: ast.ListExpr, kind: str) -> Quant:
        v = self.scope.list_value(node)
        if isinstance(v, Interval):
            self.scope.fail(
                "E302",
                "an interval where a number belongs",
                node,
                help="compare with each end, or use 'in [a, b]'",
            )
        return Quant(kind, v.indices, v.kind)

    def sides(self, v, node: ast.Expr) -> tuple[str, list[Lin]]:
        """One side of a comparison: ("any" | "all", the linear forms it stands for)."""
        s = self.scope
        match v:
            case Quant():
                lins = [Lin(v.elem_kind, {i: 1.0}, 0.0) for i in v.indices]
            case Const() | Lin():
                lins = [as_lin(v)]
            case _:
                lins = [as_lin(s.linear(node))]
        for lin in lins:
            if lin.kind == "input":
                s.fail(
                    "E305",
                    "inputs cannot appear in the postcondition",
                    node,
                    help="conditions on inputs go before '=>'",
                )
        return ("any" if not isinstance(v, Quant) else v.kind, lins)
