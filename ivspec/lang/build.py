"""Properties from Python: a builder that makes the parser's AST.

    >>> import ivspec
    >>> x = ivspec.inputs("x", 9, domain=(0, 1))
    >>> y = ivspec.outputs("y", 12)
    >>> p = ivspec.Property("theta_0L", x[0].within(1, 1), y[0] < [y[1:12]])
    >>> print(p)  # canonical .ivs text, declarations included

Elements are ``x[3]``; ranges are slices (``x[1:9]`` is ``x1..x8``); a group
is itself. Arithmetic and comparisons build atoms (a Python list on one side
of ``<`` / ``<=`` is a list form); ``&``, ``|``, ``~`` are and, or, not;
``.within(a, b)`` is ``in [a, b]``; ``argmax == y[3]``; ``.any()`` / ``.all()``
and ``any_of`` / ``all_of``; ``g.without(...)`` is ``[g except ...]``.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterable

from ivspec.lang import ast
from ivspec.lang.format import format_spec

_KEYWORDS = {"inputs", "outputs", "let", "property", "for", "in", "and", "or", "not", "any",
             "all", "argmax", "argmin", "If", "if", "except"}  # fmt: skip
_counter = itertools.count()


def _check_name(name: str) -> str:
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name) or name in _KEYWORDS:
        raise ValueError(f"{name!r} is not a valid ivspec name")
    return name


def _ref(text: str) -> ast.Ref:
    return ast.Ref(ast.Name((text,)))


def _number(v: float) -> ast.Expr:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError(f"expected a number, got {v!r}")
    if v != v or v in (float("inf"), float("-inf")):
        raise ValueError("numbers must be finite")
    return ast.Neg(ast.Num(-v)) if v < 0 else ast.Num(v)


def _interval(pair) -> ast.ListExpr:
    lo, hi = pair
    return ast.ListExpr((_number(lo), _number(hi)))


class _Term:
    """Something with a value: an element, a sum, a constant, a list."""

    node: ast.Expr
    groups: frozenset

    def __init__(self, node: ast.Expr, groups: Iterable = ()) -> None:
        self.node = node
        self.groups = frozenset(groups)

    def __bool__(self) -> bool:
        raise TypeError("ivspec atoms have no truth value: use &, |, ~ and .between(a, b)")

    __hash__ = None  # type: ignore[assignment]

    # arithmetic
    def _bin(self, op: str, other, reflected: bool = False) -> _Term:
        o = _term(other)
        left, right = (o, self) if reflected else (self, o)
        if op in "+-":  # a chain built left to right stays one Sum, as the parser makes it
            head = left.node
            terms, ops = (head.terms, head.ops) if isinstance(head, ast.Sum) else ((head,), ())
            node = ast.Sum((*terms, right.node), (*ops, op))
        else:
            node = ast.BinOp(op, left.node, right.node)
        return _Term(node, self.groups | o.groups)

    def __add__(self, other):
        return self._bin("+", other)

    def __radd__(self, other):
        return self._bin("+", other, True)

    def __sub__(self, other):
        return self._bin("-", other)

    def __rsub__(self, other):
        return self._bin("-", other, True)

    def __mul__(self, other):
        return self._bin("*", other)

    def __rmul__(self, other):
        return self._bin("*", other, True)

    def __truediv__(self, other):
        return self._bin("/", other)

    def __rtruediv__(self, other):
        return self._bin("/", other, True)

    def __neg__(self):
        return _Term(ast.Neg(self.node), self.groups)

    def __pos__(self):
        return self

    # comparisons: a list on the right of < / <= is ``y0 < [L]``; on the left, ``[L] < y0``
    def _cmp(self, op: str, other) -> Cond:
        if isinstance(other, (list, tuple)):
            flipped = {">": "<", ">=": "<="}.get(op)
            lst = _list(other)
            if flipped is not None:  # Python reflects ``[L] < y0`` into ``y0 > [L]``
                node = ast.Compare((lst.node, self.node), (flipped,))
                return Cond(node, self.groups | lst.groups)
            return Cond(ast.Compare((self.node, lst.node), (op,)), self.groups | lst.groups)
        o = _term(other)
        return Cond(ast.Compare((self.node, o.node), (op,)), self.groups | o.groups)

    def __lt__(self, other):
        return self._cmp("<", other)

    def __le__(self, other):
        return self._cmp("<=", other)

    def __gt__(self, other):
        return self._cmp(">", other)

    def __ge__(self, other):
        return self._cmp(">=", other)

    def __eq__(self, other):  # type: ignore[override]
        return self._cmp("==", other)

    def __ne__(self, other):  # type: ignore[override]
        return self._cmp("!=", other)

    def between(self, lo: float, hi: float) -> Cond:
        """``lo <= self <= hi``."""
        node = ast.Compare((_number(lo), self.node, _number(hi)), ("<=", "<="))
        return Cond(node, self.groups)

    def within(self, lo, hi=None) -> Cond:
        """``self in [lo, hi]`` (``lo`` may be a pair)."""
        pair = lo if hi is None else (lo, hi)
        return Cond(ast.Member((self.node,), _interval(pair)), self.groups)

    def not_within(self, lo, hi=None) -> Cond:
        pair = lo if hi is None else (lo, hi)
        return Cond(ast.Member((self.node,), _interval(pair), True), self.groups)

    def any(self) -> _Term:
        return any_of(self)

    def all(self) -> _Term:
        return all_of(self)


class Cond:
    """A condition: an atom or a combination; ``&``, ``|``, ``~``."""

    def __init__(self, node: ast.Expr, groups: Iterable = ()) -> None:
        self.node = node
        self.groups = frozenset(groups)

    def _chain(self, kind: type, other: Cond) -> Cond:
        """``a & b & c`` is one And of three parts (a chain is one node), as parsed."""
        parts = self.node.parts if isinstance(self.node, kind) else (self.node,)
        return Cond(kind((*parts, other.node)), self.groups | other.groups)

    def __and__(self, other: Cond) -> Cond:
        return self._chain(ast.And, other)

    def __or__(self, other: Cond) -> Cond:
        return self._chain(ast.Or, other)

    def __invert__(self) -> Cond:
        return Cond(ast.Not(self.node), self.groups)

    def __bool__(self) -> bool:
        raise TypeError("ivspec conditions have no truth value: use &, | and ~")


class Group(_Term):
    """A declared group; ``g[i]`` is an element, ``g[a:b]`` a range, ``g`` the whole group."""

    def __init__(self, name: str, size: int | None, kind: str, domain=None, scale=None) -> None:
        self.name = _check_name(name)
        if size is not None and (not isinstance(size, int) or size < 1):
            raise ValueError("a group size is a positive integer")
        if scale is not None and domain is None:
            raise ValueError("a scaled group needs a domain")
        self.size, self.kind, self.domain, self.scale = size, kind, domain, scale
        self.order = next(_counter)
        super().__init__(_ref(name), (self,))

    __hash__ = object.__hash__  # type: ignore[assignment]

    def decl(self) -> ast.GroupDecl:
        return ast.GroupDecl(
            self.name,
            None if self.size is None else ast.Num(self.size),
            None if self.domain is None else _interval(self.domain),
            None if self.scale is None else _interval(self.scale),
        )

    def _index(self, i: int) -> int:
        if self.size is None:
            raise IndexError(f"{self.name} is a single element")
        if not isinstance(i, int):
            raise TypeError("an index is an integer")
        j = i + self.size if i < 0 else i
        if not 0 <= j < self.size:
            raise IndexError(f"{self.name}[{i}] is out of range 0..{self.size - 1}")
        return j

    def __getitem__(self, key) -> _Term:
        if isinstance(key, slice):
            if self.size is None or key.step not in (None, 1):
                raise IndexError("a range is a slice with step 1")
            start, stop, _ = key.indices(self.size)
            if stop - start < 1:
                raise IndexError("the range is empty")
            lo, hi = _ref(f"{self.name}{start}"), _ref(f"{self.name}{stop - 1}")
            return _Term(ast.Range(lo, hi), (self,))
        return _Term(_ref(f"{self.name}{self._index(key)}"), (self,))

    def without(self, *elements) -> _Term:
        """``[g except e, ...]``."""
        excepts = [_term(e) for e in elements]
        node = ast.ListExpr((self.node,), tuple(e.node for e in excepts))
        return _Term(node, {self, *(g for e in excepts for g in e.groups)})

    def __repr__(self) -> str:
        return f"<ivspec {self.kind} group {self.name}[{self.size}]>"


def _term(v) -> _Term:
    if isinstance(v, _Term):
        return v
    if isinstance(v, (list, tuple)):
        return _list(v)
    return _Term(_number(v))


def _list(items) -> _Term:
    terms = [_term(i) for i in items]
    return _Term(ast.ListExpr(tuple(t.node for t in terms)), (g for t in terms for g in t.groups))


def _quant(kind: str, items) -> _Term:
    terms = [_term(i) for i in items]
    nodes: list[ast.Expr] = []
    excepts: tuple = ()
    for t in terms:
        if isinstance(t.node, ast.ListExpr) and len(terms) == 1:
            nodes += t.node.items
            excepts = t.node.excepts
        else:
            nodes.append(t.node)
    return _Term(ast.Quant(kind, tuple(nodes), excepts), (g for t in terms for g in t.groups))


def any_of(*items) -> _Term:
    """``any(items)``: at least one of them."""
    return _quant("any", items)


def all_of(*items) -> _Term:
    """``all(items)``: every one of them."""
    return _quant("all", items)


class _DecisionTerm:
    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.node = ast.Decision(kind)

    def __eq__(self, other):  # type: ignore[override]
        o = _term(other)
        return Cond(ast.Compare((self.node, o.node), ("==",)), o.groups)

    def __ne__(self, other):  # type: ignore[override]
        o = _term(other)
        return Cond(ast.Compare((self.node, o.node), ("!=",)), o.groups)

    __hash__ = None  # type: ignore[assignment]

    def isin(self, items) -> Cond:
        lst = _list(items) if isinstance(items, (list, tuple)) else _term(items)
        if not isinstance(lst.node, ast.ListExpr):
            lst = _Term(ast.ListExpr((lst.node,)), lst.groups)
        return Cond(ast.Member((self.node,), lst.node), lst.groups)

    def not_in(self, items) -> Cond:
        c = self.isin(items)
        return Cond(ast.Member(c.node.items, c.node.target, True), c.groups)


argmax = _DecisionTerm("argmax")
"""``argmax == y[3]``, ``argmax != y[3]``, ``argmax.isin([...])``, ``argmax.not_in([...])``."""
argmin = _DecisionTerm("argmin")


def inputs(name: str, size: int | None = None, domain=None, scale=None) -> Group:
    """An input group: ``inputs("x", 9, domain=(0, 1))``; ``scale=(a, b)`` maps the domain."""
    return Group(name, size, "input", domain, scale)


def outputs(name: str, size: int | None = None, domain=None, scale=None) -> Group:
    """An output group: ``outputs("y", 12)``."""
    return Group(name, size, "output", domain, scale)


class Property:
    """A property built in Python; ``str()`` is its canonical ``.ivs`` text."""

    def __init__(self, name: str, pre: Cond, post: Cond, doc: str | None = None) -> None:
        for part, what in ((pre, "pre"), (post, "post")):
            if not isinstance(part, Cond):
                raise TypeError(f"{what} must be a condition, got {type(part).__name__}")
        self.name = _check_name(name)
        self.doc = doc
        self.groups = tuple(sorted(pre.groups | post.groups, key=lambda g: g.order))
        self.node = ast.Property(
            ast.Name((name,)), pre.node, post.node, None if doc is None else ast.Doc((doc,))
        )

    def __str__(self) -> str:
        return format_spec(_file([self]))

    def __repr__(self) -> str:
        return f"<ivspec.Property {self.name}>"


def _file(properties: list[Property]) -> ast.SpecFile:
    groups = sorted({g for p in properties for g in p.groups}, key=lambda g: g.order)
    statements: list = []
    ins = tuple(g.decl() for g in groups if g.kind == "input")
    outs = tuple(g.decl() for g in groups if g.kind == "output")
    if ins:
        statements.append(ast.Inputs(ins))
    if outs:
        statements.append(ast.Outputs(outs))
    statements += [p.node for p in properties]
    return ast.SpecFile(tuple(statements))


def build_spec(*properties: Property):
    """A checked Spec from builder properties (its text is ``str()`` of the result)."""
    from ivspec.lang.check import check
    from ivspec.lang.parser import parse_ast

    flat: list[Property] = []
    for p in properties:
        flat += list(p) if isinstance(p, (list, tuple)) else [p]
    text = format_spec(_file(flat))
    return check(parse_ast(text, "<builder>"), text, "<builder>")
