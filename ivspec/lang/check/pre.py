"""Preconditions -> boxes: PRE as a union of boxes over the inputs (raw units), judged
against the inputs' domains (clipped, empty boxes dropped, unbounded inputs refused)."""

from __future__ import annotations

import math

from ivspec.lang import ast
from ivspec.lang.check.model import MAX_BOXES
from ivspec.lang.check.values import Const, Decision, Elems, Interval, Lin, Quant, Scope, num

Bounds = dict
"""One box while it is built: ``{input index: (lo, hi, span of the bound)}``; an input
not in it is unbounded."""


def _meet(a: Bounds, b: Bounds) -> Bounds:
    out = dict(a)
    for i, (lo, hi, span) in b.items():
        if i in out:
            lo0, hi0, span0 = out[i]
            out[i] = (max(lo, lo0), min(hi, hi0), span)
        else:
            out[i] = (lo, hi, span)
    return out


def _bound_box(indices, lo: float, hi: float, span) -> Bounds:
    return {i: (lo, hi, span) for i in indices}


class Preconditions:
    """PRE of each property, read through a :class:`Scope`."""

    def __init__(self, scope: Scope) -> None:
        self.scope = scope

    def boxes(self, e: ast.Expr) -> list[Bounds]:
        """PRE as a union of boxes."""
        s = self.scope
        match e:
            case ast.Or():
                boxes = [box for part in e.parts for box in self.boxes(part)]
                if len(boxes) > MAX_BOXES:
                    s.fail(
                        "E314",
                        f"the precondition makes more than {MAX_BOXES} boxes",
                        e,
                        help="split the property, or write fewer 'or's",
                    )
            case ast.And():
                boxes = self.product([self.boxes(part) for part in e.parts], e)
            case ast.Not():
                boxes = self.product([self.complement(b, e) for b in self.boxes(e.operand)], e)
            case ast.Member():
                iv = s.interval(e.target)
                singles = [{i: (iv.lo, iv.hi, e.span)} for i in self.elements(e.items)]
                if e.negated:
                    boxes = self.product([self.complement(b, e) for b in singles], e)
                else:
                    boxes = self.product([[b] for b in singles], e)
            case ast.Compare():
                boxes = [self.compare(e)]
            case _:
                s.fail("E319", "expected a condition on inputs, like 'x0 in [0, 1]'", e)
        return boxes

    def product(self, unions: list[list[Bounds]], e) -> list[Bounds]:
        """The intersection of unions of boxes, as one union."""
        boxes: list[Bounds] = [{}]
        for union in unions:
            if len(boxes) * len(union) > MAX_BOXES:
                self.scope.fail(
                    "E314",
                    f"the precondition makes more than {MAX_BOXES} boxes",
                    e,
                    help="split the property, or write fewer 'or's",
                )
            boxes = [_meet(a, b) for a in boxes for b in union]
        return boxes

    def complement(self, box: Bounds, e) -> list[Bounds]:
        """The closure of the complement of one box: a union of half-spaces."""
        out = []
        for i, (lo, hi, span) in box.items():
            if lo == hi:
                self.scope.fail(
                    "E306",
                    "a negated equality is not a box",
                    e,
                    help="bound the element from both sides instead",
                )
            if math.isfinite(lo):
                out.append({i: (-math.inf, lo, span)})
            if math.isfinite(hi):
                out.append({i: (hi, math.inf, span)})
        return out

    def elements(self, items) -> list[int]:
        """The inputs the items before ``in`` name."""
        s = self.scope
        out: list[int] = []
        for item in items:
            if isinstance(item, ast.Range):
                pairs = s.list_item(item)
            else:
                v = s.value(item)
                if isinstance(v, Decision):
                    s.fail("E305", f"{v.kind} belongs in the postcondition", item)
                if not isinstance(v, Elems):
                    s.fail(
                        "E306",
                        "a precondition bounds elements one at a time",
                        item,
                        help="write 'x0 in [a, b]', 'x0 <= c' or 'a <= x0 <= b'",
                    )
                pairs = [(i, v.kind) for i in v.indices]
            for i, kind in pairs:
                if kind != "input":
                    s.fail(
                        "E305",
                        "outputs cannot appear in the precondition",
                        item,
                        help="PRE bounds inputs; conditions on outputs go after '=>'",
                    )
                out.append(i)
        return out

    def compare(self, e: ast.Compare) -> Bounds:
        """A bound ``x op c``, ``c op x`` or ``a op x op b`` as one box."""
        s = self.scope
        values = []
        for operand in e.operands:
            v = s.value(operand)
            if isinstance(v, Lin) and len(v.terms) == 1 and v.const == 0 and \
                    next(iter(v.terms.values())) == 1.0:  # fmt: skip
                v = Elems(v.kind, tuple(v.terms), True)
            match v:
                case Interval():
                    s.fail(
                        "E302",
                        "an interval where a number belongs",
                        operand,
                        help="write 'x in [a, b]' for an interval",
                    )
                case Lin() | Quant() | Decision() | Elems(kind="output"):
                    if isinstance(v, Elems | Lin) and v.kind == "output":
                        s.fail(
                            "E305",
                            "outputs cannot appear in the precondition",
                            operand,
                            help="PRE bounds inputs; conditions on outputs go after '=>'",
                        )
                    s.fail(
                        "E306",
                        "a precondition bounds elements one at a time",
                        operand,
                        help="write 'x0 in [a, b]', 'x0 <= c' or 'a <= x0 <= b'",
                    )
            values.append(v)
        ops = e.ops
        if "!=" in ops:
            s.fail(
                "E306",
                "'!=' is not allowed in a precondition",
                e,
                help="a precondition is a union of boxes",
            )
        if len(ops) == 2:
            s.one_way(e)
            if not (isinstance(values[1], Elems) and isinstance(values[0], Const)
                    and isinstance(values[2], Const)):  # fmt: skip
                s.fail("E306", "a two-sided bound is 'a <= x <= b' with constants a and b", e)
            if ops[0] in (">", ">="):
                lo, hi = values[2].value, values[0].value
            else:
                lo, hi = values[0].value, values[2].value
            if lo > hi:
                s.fail("E301", f"the bound {num(lo)} .. {num(hi)} is empty", e)
            return _bound_box(values[1].indices, lo, hi, e.span)
        a, b = values
        op = ops[0]
        if isinstance(a, Const) and isinstance(b, Elems):
            a, b = b, a
            op = {"<": ">", "<=": ">=", ">": "<", ">=": "<=", "==": "=="}[op]
        if not (isinstance(a, Elems) and isinstance(b, Const)):
            s.fail("E306", "a precondition compares an input with a constant", e)
        c = b.value
        lo, hi = {"==": (c, c), "<": (-math.inf, c), "<=": (-math.inf, c),
                  ">": (c, math.inf), ">=": (c, math.inf)}[op]  # fmt: skip
        return _bound_box(a.indices, lo, hi, e.span)

    def judge(self, name: str, boxes: list[Bounds], prop: ast.Property) -> tuple:
        """The boxes over every input (raw units): unmentioned inputs take their domain,
        bounds are clipped to it (W301), empty boxes dropped (W302); E309 for an input
        left unbounded, E310 when no box is left."""
        s = self.scope
        n = s.n_inputs
        where = prop.name
        out = []
        unbounded: list[str] = []
        dropped = 0
        for box in boxes:
            lo, hi = [0.0] * n, [0.0] * n
            empty = False
            for g in s.inputs:
                for k in range(g.length):
                    i = g.offset + k
                    a, b, span = box.get(i, (-math.inf, math.inf, None))
                    if a > b:
                        empty = True
                    if g.domains is not None:
                        da, db = g.domains[k]
                        reaches = (math.isfinite(a) and a < da) or (math.isfinite(b) and b > db)
                        if span is not None and reaches and not (b < da or a > db):
                            s.warn(
                                "W301",
                                f"the bound on {g.element(k)} reaches outside its "
                                f"domain [{num(da)}, {num(db)}] and is clipped",
                                span,
                            )
                        a, b = max(a, da), min(b, db)
                        if a > b:
                            empty = True
                    if not (math.isfinite(a) and math.isfinite(b)) and g.element(k) not in \
                            unbounded and g.name not in s.broken:  # fmt: skip
                        unbounded.append(g.element(k))
                    lo[i], hi[i] = a, b
            if empty:
                dropped += 1
                continue
            out.append((tuple(lo), tuple(hi)))
        if dropped:  # one warning for the property, however many boxes
            what = "a box" if dropped == 1 else f"{dropped:,} boxes"
            verb = "is" if dropped == 1 else "are"
            s.warn(
                "W302",
                f"{what} of property '{name}' {verb} empty and {verb} dropped",
                prop.pre,
                help="its bounds contradict each other or the domain",
            )
        if unbounded:
            listed = ", ".join(unbounded[:4]) + (", ..." if len(unbounded) > 4 else "")
            verb = "is" if len(unbounded) == 1 else "are"
            s.fail(
                "E309",
                f"{listed} {verb} unbounded in property '{name}'",
                where,
                help="give the group a domain (inputs x[9] in [0, 1]) or bound it in PRE",
            )
        if not out:
            s.fail(
                "E310",
                f"property '{name}' has no box left",
                where,
                help="every box of its precondition is empty",
            )
        return tuple(out)
