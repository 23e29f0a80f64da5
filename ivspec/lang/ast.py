"""The syntax tree of a ``.ivs`` file: frozen, slotted nodes with tuple children.

Every node carries a :class:`~ivspec.errors.Span`, which equality ignores, so
``parse(fmt(s)) == parse(s)``. Parentheses leave no node (the tree's shape
says what they grouped); ``{expr}`` splices do (:class:`Brace`), so ``fmt``
writes them back as the author did. The parser (``parser.py``) and the
builder (``build.py``) both make these nodes; ``check/`` gives them meaning (POST
becomes the formula of ``ivspec/problem.py``: :class:`And`, :class:`Or` and :class:`Not` here
are syntax, as written).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Union

from ivspec.errors import Span


def _span() -> Span | None:
    return field(default=None, compare=False, repr=False)


# ---- expressions -----------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Num:
    """A number literal (never negative: ``-1`` is ``Neg(Num(1))``)."""

    value: int | float
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Name:
    """A possibly templated name: ``theta_{j}L`` is ``("theta_", <j>, "L")``."""

    parts: tuple[str | Expr, ...]
    span: Span | None = _span()

    @property
    def is_plain(self) -> bool:
        return all(isinstance(p, str) for p in self.parts)

    @property
    def text(self) -> str:
        """The name when it has no template part."""
        return "".join(p for p in self.parts if isinstance(p, str))


@dataclass(frozen=True, slots=True)
class Ref:
    """A name in an expression: an element (``x3``, ``x[3]``), a group, a constant."""

    name: Name
    index: Expr | None = None
    """The ``[...]`` subscript: a number or a :class:`Range`."""
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Range:
    """``lo..hi``, inclusive: ``x1..x8``, ``1..8`` in ``x[1..8]``, ``0..5`` in a family."""

    lo: Expr
    hi: Expr
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Sum:
    """``t0 op0 t1 op1 t2 ...`` with each op ``+`` or ``-``: a chain is one node, not a nest.

    ``a + b - c`` is ``Sum((a, b, c), ("+", "-"))``; ``(a + b) + c`` keeps its parentheses as
    a Sum inside a Sum. Chains are flat so that a sum of thousands of terms stays one level
    deep for every walker.
    """

    terms: tuple[Expr, ...]
    ops: tuple[str, ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class BinOp:
    """``left op right`` with ``op`` ``*`` or ``/`` (sums are :class:`Sum`)."""

    op: str
    left: Expr
    right: Expr
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Neg:
    operand: Expr
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Brace:
    """``{expr}``: a template splice, written where an index or name part goes."""

    expr: Expr
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class ListExpr:
    """``[a, b]``: an interval (two constants) or a list of outputs, with ``except``."""

    items: tuple[Expr, ...]
    excepts: tuple[Expr, ...] = ()
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Quant:
    """``any(L)`` or ``all(L)``."""

    kind: str
    items: tuple[Expr, ...]
    excepts: tuple[Expr, ...] = ()
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Decision:
    """``argmax`` / ``argmin``: over all outputs, or ``argmax(L)`` over L; ties to the lowest."""

    kind: str
    items: tuple[Expr, ...] = ()
    excepts: tuple[Expr, ...] = ()
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Compare:
    """``a op b`` or ``a op b op c``; ops among ``< <= > >= == !=``."""

    operands: tuple[Expr, ...]
    ops: tuple[str, ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Member:
    """``items in target`` (``not in`` when ``negated``)."""

    items: tuple[Expr, ...]
    target: Expr
    negated: bool = False
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class And:
    """``p0 and p1 and ...``: a chain is one node (two or more parts), as :class:`Sum`."""

    parts: tuple[Expr, ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Or:
    """``p0 or p1 or ...``: one node for the chain (two or more parts)."""

    parts: tuple[Expr, ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Not:
    operand: Expr
    span: Span | None = _span()


Expr = Union[  # noqa: UP007 - a runtime alias over forward-declared classes
    Num,
    Ref,
    Range,
    Sum,
    BinOp,
    Neg,
    Brace,
    ListExpr,
    Quant,
    Decision,
    Compare,
    Member,
    And,
    Or,
    Not,
]

# ---- statements ------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class GroupDecl:
    """One group: ``x[9] in [0, 1] -> [0, 1]``; ``size`` None for a scalar."""

    name: str
    size: Expr | None = None
    domain: Expr | None = None
    scale: Expr | None = None
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Inputs:
    groups: tuple[GroupDecl, ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Outputs:
    groups: tuple[GroupDecl, ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Let:
    name: str
    value: Expr
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Doc:
    """A docstring: literal text and ``{expr}`` template parts."""

    parts: tuple[str | Expr, ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Property:
    name: Name
    pre: Expr
    post: Expr
    doc: Doc | None = None
    if_kw: bool = False
    """Whether PRE opened with ``If`` (kept so ``fmt`` writes it back)."""
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Family:
    """``for var in lo..hi:`` applied to one property or one nested family."""

    var: str
    domain: Expr
    body: Property | Family
    span: Span | None = _span()


Statement = Union[Inputs, Outputs, Let, Property, Family]  # noqa: UP007


@dataclass(frozen=True, slots=True)
class Comment:
    """A ``#`` comment, its text without the ``#`` and trailing blanks."""

    text: str
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class SpecFile:
    """A whole file: its statements in order and its comments (for ``fmt``)."""

    statements: tuple[Statement, ...]
    comments: tuple[Comment, ...] = ()
    span: Span | None = _span()
