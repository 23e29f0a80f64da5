"""The problem the engine solves: one property, lowered.

``lang/`` (the .ivs language and .vnnlib import) produces :class:`Problem`;
``engine/`` consumes it. Neither side sees the other: this module is the
contract between them.

A problem is a tuple of :class:`Case`. A case is a union of input boxes (in
network units) paired with an output formula over linear atoms::

    atom i:   coeffs[i] . y + consts[i]  > 0    (strict[i])
              coeffs[i] . y + consts[i] >= 0    (not strict[i])

The formula is in negation normal form (``And`` / ``Or`` over atoms): the
language pushes every ``not`` into the atoms by flipping them. It is defined
once, here, for both sides: the language and VNN-LIB import build it over
:class:`Atom` (a linear comparison, as written), lowering numbers the atoms of
a case (:class:`AtomRef`), and :func:`evaluate` reads it with a pluggable
:class:`Logic` (truth, three-valued truth, margins). The property holds when,
in every case, for every x in its boxes, the formula is true of f(x).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Generic, TypeVar

import numpy as np

from ivspec.errors import Diagnostic, Span, SpecError

T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class Atom:
    """``sum(c * y[j] for j, c in terms) + const > 0`` (``>= 0`` when not strict).

    The linear comparison of outputs that the language and VNN-LIB import build, in the
    units they were written in; lowering numbers the atoms of a case (:class:`AtomRef`).
    Terms ``j >= 0`` are outputs. While it parses, VNN-LIB import also writes constraints
    on inputs as atoms, with term ``~i`` (``-1 - i``) for input ``X_i`` and exact
    :class:`~fractions.Fraction` numbers; they become boxes before lowering, which sees
    output terms only.
    """

    terms: tuple[tuple[int, float], ...]
    const: float
    strict: bool

    def negate(self) -> Atom:
        return Atom(tuple((j, -c) for j, c in self.terms), -self.const, not self.strict)

    @property
    def constant(self) -> bool | None:
        """The atom's truth when it involves no output (``terms`` empty), else None."""
        if self.terms:
            return None
        return self.const > 0 if self.strict else self.const >= 0


@dataclass(frozen=True, slots=True)
class AtomRef:
    """Leaf of a lowered formula: atom ``index`` of its case."""

    index: int


@dataclass(frozen=True, slots=True)
class And:
    children: tuple[Formula, ...]


@dataclass(frozen=True, slots=True)
class Or:
    children: tuple[Formula, ...]


Formula = Atom | AtomRef | And | Or
Leaf = Atom | AtomRef

TRUE = Atom((), 1.0, True)
"""The constant-true atom (``1 > 0``): what a formula folds to when it always holds."""
FALSE = Atom((), 0.0, True)
"""The constant-false atom (``0 > 0``)."""


def conj(parts: Sequence[Formula]) -> Formula:
    """``And`` of ``parts``; the part itself when there is one."""
    return parts[0] if len(parts) == 1 else And(tuple(parts))


def disj(parts: Sequence[Formula]) -> Formula:
    """``Or`` of ``parts``; the part itself when there is one."""
    return parts[0] if len(parts) == 1 else Or(tuple(parts))


def negate(f: Formula) -> Formula:
    """The negation, kept in negation normal form (atoms flip, ``And`` and ``Or`` swap)."""
    if isinstance(f, Atom):
        return f.negate()
    if isinstance(f, AtomRef):
        raise TypeError("a lowered formula cannot be negated: negate before lowering")
    kids = tuple(negate(c) for c in f.children)
    return Or(kids) if isinstance(f, And) else And(kids)


def fold(f: Formula) -> Formula:
    """``f`` with its constant atoms folded away: :data:`TRUE`, :data:`FALSE`, or a formula
    in which no atom is constant. The meaning is unchanged."""
    if isinstance(f, Atom):
        truth = f.constant
        return f if truth is None else (TRUE if truth else FALSE)
    if isinstance(f, AtomRef):
        return f
    is_and = isinstance(f, And)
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


def flatten(f: Formula) -> Formula:
    """``f`` with nested ``And``-in-``And`` and ``Or``-in-``Or`` merged and one-child
    nodes replaced by their child. The meaning is unchanged."""
    if isinstance(f, Atom | AtomRef):
        return f
    kind = type(f)
    kids: list[Formula] = []
    for child in f.children:
        c = flatten(child)
        kids += c.children if isinstance(c, kind) else [c]
    return kids[0] if len(kids) == 1 else kind(tuple(kids))


def leaves(f: Formula) -> list[Leaf]:
    """The distinct leaves of a formula, in first-use order."""
    out: dict[Leaf, None] = {}

    def walk(g: Formula) -> None:
        if isinstance(g, Atom | AtomRef):
            out.setdefault(g, None)
        else:
            for child in g.children:
                walk(child)

    walk(f)
    return list(out)


def map_leaves(f: Formula, leaf: Callable[[Leaf], Formula]) -> Formula:
    """``f`` with each leaf replaced by ``leaf(leaf)``; ``And`` and ``Or`` are kept."""
    if isinstance(f, Atom | AtomRef):
        return leaf(f)
    return type(f)(tuple(map_leaves(child, leaf) for child in f.children))


@dataclass(frozen=True)
class Logic(Generic[T]):
    """How :func:`evaluate` combines the values of the children of ``And`` and ``Or``."""

    all: Callable[[list[T]], T]
    any: Callable[[list[T]], T]


def evaluate(f: Formula, leaf: Callable[[Leaf], T], logic: Logic[T]) -> T:
    """The value of ``f``: ``leaf`` gives each leaf's value, ``logic`` combines them.

    One evaluator for every reading of a formula: truth on points (:data:`BOOLEAN`),
    three-valued truth on boxes (:data:`KLEENE`, over TRUE > UNKNOWN > FALSE codes),
    robustness margins (:data:`MINMAX`; And is the least value, Or the greatest), and
    margins with the atom that decides them (:data:`MARGIN`).
    """
    if isinstance(f, Atom | AtomRef):
        return leaf(f)
    parts = [evaluate(child, leaf, logic) for child in f.children]
    return logic.all(parts) if isinstance(f, And) else logic.any(parts)


def _deciding(least: bool) -> Callable[[list], tuple[np.ndarray, np.ndarray]]:
    def combine(parts: list) -> tuple[np.ndarray, np.ndarray]:
        values = np.stack([p[0] for p in parts])
        atoms = np.stack([p[1] for p in parts])
        pick = values.argmin(axis=0) if least else values.argmax(axis=0)
        cols = np.arange(values.shape[1])
        return values[pick, cols], atoms[pick, cols]

    return combine


BOOLEAN: Logic = Logic(np.logical_and.reduce, np.logical_or.reduce)
"""Element-wise truth of boolean arrays (or plain bools)."""
MINMAX: Logic = Logic(np.minimum.reduce, np.maximum.reduce)
"""Element-wise least / greatest: Kleene truth over ordered codes, and margins."""
KLEENE = MINMAX
MARGIN: Logic = Logic(_deciding(True), _deciding(False))
"""Margins with the atom that decides each: leaves give ``(values, atom indices)`` pairs of
(B,) arrays, And keeps the least value, Or the greatest (for gradients toward failure)."""


def columns(values: np.ndarray) -> Callable[[AtomRef], np.ndarray]:
    """A leaf function for :func:`evaluate`: column ``ref.index`` of (B, m) ``values``."""
    return lambda ref: values[:, ref.index]


def check_sizes(
    subject: str,
    declared: tuple[int, int],
    network: tuple[int | None, int | None],
    described: tuple[str, str],
    spans: tuple[Span | None, Span | None],
    sources: dict[str, str] | None = None,
) -> None:
    """E311 when a property's input or output count is not the network's (a network size of
    None is not checked). The one size check: lowering runs it on what a spec declares
    (``described``, at ``spans``), the engine on every Problem (:meth:`Problem.check_fits`)."""
    diagnostics = []
    for kind, mine, given, names, span in zip(
        ("inputs", "outputs"), declared, network, described, spans, strict=True
    ):
        if given is not None and given != mine:
            diagnostics.append(
                Diagnostic(
                    "E311",
                    f"{subject} declares {mine} {kind} ({names}) but the network has {given}",
                    span,
                    help=f"declare {given} {kind} in the order the network takes them",
                )
            )
    if diagnostics:
        raise SpecError(diagnostics, sources or {})


def describe_names(names: Sequence[str]) -> str:
    """A short list of element names: ``a, b, c``, or ``x0..x8`` when there are more."""
    if not names:
        return "none"
    return ", ".join(names) if len(names) <= 3 else f"{names[0]}..{names[-1]}"


def never_chosen(case: Case) -> int | None:
    """k when the case's formula says "output k is not the argmax" (ties to the lowest index)
    in one of the two shapes it lowers to, else None:

    - ``or`` over every other output j of an atom "y_j beats y_k" (``y_k < [y except y_k]``,
      ``argmax != y_k``), or
    - ``or`` over every other output m of "argmax == y_m" (``argmax not in [y_k]``).

    An atom "y_j beats y_k" is ``c * (y_j - y_k) > 0`` with c > 0 (``>= 0`` when j < k, as
    a tie goes to j): it alone keeps k from being chosen. Read in network units, so an
    output scaling that is not the same for every output leaves it unrecognised.
    """
    n = case.coeffs.shape[1]
    f = flatten(case.formula)
    disjuncts = f.children if isinstance(f, Or) else (f,)

    def beats(g: Formula) -> tuple[int, int] | None:
        """(winner, loser) when atom ``g`` alone keeps its loser from being chosen."""
        if not isinstance(g, AtomRef) or case.consts[g.index] != 0:
            return None
        row = case.coeffs[g.index]
        nonzero = np.flatnonzero(row)
        if len(nonzero) != 2:
            return None
        j, k = nonzero if row[nonzero[0]] > 0 else nonzero[::-1]
        if row[j] != -row[k] or not (case.strict[g.index] or j < k):
            return None
        return int(j), int(k)

    pairs = [beats(d) for d in disjuncts]
    losers = {p[1] for p in pairs if p is not None}
    if None not in pairs and len(losers) == 1:
        (k,) = losers
        if {p[0] for p in pairs} == set(range(n)) - {k}:
            return k
    chosen = []
    for d in disjuncts:  # each "argmax == y_m": y_m beats every other output
        wins = [beats(g) for g in (d.children if isinstance(d, And) else (d,))]
        winners = {w[0] for w in wins if w is not None}
        if None in wins or len(winners) != 1:
            return None
        (m,) = winners
        if {w[1] for w in wins} != set(range(n)) - {m}:
            return None
        chosen.append(m)
    rest = set(range(n)) - set(chosen)
    return rest.pop() if len(rest) == 1 and len(chosen) == n - 1 else None


@dataclass(frozen=True, eq=False)
class Case:
    """A union of input boxes and the output formula that must hold on all of them."""

    lo: np.ndarray
    """(k, n_inputs) float64: lower corners of the boxes, network units."""
    hi: np.ndarray
    """(k, n_inputs) float64: upper corners; ``lo <= hi`` everywhere."""
    coeffs: np.ndarray
    """(m, n_outputs) float64: the linear part of each atom."""
    consts: np.ndarray
    """(m,) float64: the constant of each atom."""
    strict: np.ndarray
    """(m,) bool: ``> 0`` where True, ``>= 0`` where False."""
    formula: Formula
    """Negation normal form over ``AtomRef(0..m-1)``."""

    def __post_init__(self) -> None:
        lo = np.atleast_2d(np.asarray(self.lo, dtype=np.float64))
        hi = np.atleast_2d(np.asarray(self.hi, dtype=np.float64))
        coeffs = np.atleast_2d(np.asarray(self.coeffs, dtype=np.float64))
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "coeffs", coeffs)
        object.__setattr__(self, "consts", np.asarray(self.consts, dtype=np.float64).reshape(-1))
        object.__setattr__(self, "strict", np.asarray(self.strict, dtype=bool).reshape(-1))
        if lo.shape != hi.shape:
            raise ValueError(f"box corners differ in shape: {lo.shape} vs {hi.shape}")
        if np.any(lo > hi) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ValueError("every box needs finite lo <= hi")
        m = coeffs.shape[0]
        if self.consts.shape != (m,) or self.strict.shape != (m,):
            raise ValueError("coeffs, consts and strict must describe the same atoms")
        if not (np.all(np.isfinite(coeffs)) and np.all(np.isfinite(self.consts))):
            raise ValueError("every atom needs finite coefficients and constant")
        refs = leaves(self.formula)
        if not all(isinstance(r, AtomRef) and 0 <= r.index < m for r in refs):
            raise ValueError("the formula's leaves must be AtomRef(0..m-1) of this case")

    def atom_values(self, y: np.ndarray) -> np.ndarray:
        """(m, B) float64 values ``coeffs . y + consts`` for outputs ``y`` of shape (B, n_out);
        a value past the float range is ``±inf`` (or NaN where infinities cancel), quietly."""
        with np.errstate(over="ignore", invalid="ignore"):
            return self.coeffs @ np.atleast_2d(y).T + self.consts[:, None]

    def holds(self, y: np.ndarray) -> np.ndarray:
        """(B,) bool: the formula on outputs ``y``, evaluated in float64.

        Fine for sampling; confirming a counterexample must use exact arithmetic.
        """
        values = self.atom_values(y)
        with np.errstate(invalid="ignore"):  # NaN compares False: such a point proves nothing
            truth = np.where(self.strict[:, None], values > 0, values >= 0)
        return evaluate(self.formula, lambda ref: truth[ref.index], BOOLEAN)

    def contains(self, x: np.ndarray) -> np.ndarray:
        """(B,) bool: which inputs (B, n_in) lie in at least one box of the case."""
        x = np.atleast_2d(x)
        inside = (x[:, None, :] >= self.lo[None]) & (x[:, None, :] <= self.hi[None])
        return inside.all(axis=2).any(axis=1)

    def key(self) -> tuple:
        """A canonical, hashable form: equal keys mean equal cases up to the order and the
        nesting (``and`` in ``and``, ``or`` in ``or``) of parts."""
        # "+ 0.0" turns -0.0 into 0.0: equal numbers must give equal keys (children sort by repr)
        lo, hi = (self.lo + 0.0).tolist(), (self.hi + 0.0).tolist()
        boxes = tuple(sorted(zip(map(tuple, lo), map(tuple, hi), strict=True)))

        def canon(f: Formula) -> tuple:
            if isinstance(f, AtomRef):
                i = f.index
                return (
                    "atom",
                    tuple((self.coeffs[i] + 0.0).tolist()),
                    float(self.consts[i]) + 0.0,
                    bool(self.strict[i]),
                )
            kids = tuple(sorted((canon(c) for c in f.children), key=repr))
            return ("and" if isinstance(f, And) else "or", kids)

        return boxes, canon(flatten(self.formula))


@dataclass(frozen=True, eq=False)
class Problem:
    """One property, ready for the engine. All arrays are in network units."""

    name: str
    cases: tuple[Case, ...]
    input_names: tuple[str, ...]
    """Spec names of the input elements in flat order, e.g. ``("joint0", ..., "target2")``."""
    output_names: tuple[str, ...]
    input_scale: np.ndarray
    """(n_in,) network = input_scale * raw + input_offset; ones when the spec does not scale."""
    input_offset: np.ndarray
    output_scale: np.ndarray
    """(n_out,) network = output_scale * raw + output_offset."""
    output_offset: np.ndarray
    action: int | None = None
    """k when the property says "action k is not chosen here" (used by shields), else None."""
    doc: str = ""
    source: Span | None = None
    """Where the property was written, for reports; None for problems built in code."""
    input_units: tuple[str, ...] = field(default=())
    """Optional unit label per input element (e.g. "deg"), for reports; may be empty."""
    inputs_as_written: bool = False
    """True when each box is exactly the inputs its spec allows (VNN-LIB, strict bounds
    already moved inside): a counterexample must lie in its box at the model's precision,
    and only a zero-width interval (a pin) holding no value of that precision is fed its
    nearest one. False (.ivs): any interval holding no such value is fed its nearest one."""

    def __post_init__(self) -> None:
        for name in ("input_scale", "input_offset", "output_scale", "output_offset"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.float64))
        object.__setattr__(self, "cases", tuple(self.cases))
        if not self.cases:
            raise ValueError(f"problem {self.name!r} has no case")
        n_in, n_out = len(self.input_names), len(self.output_names)
        for case in self.cases:
            if case.lo.shape[1] != n_in or case.coeffs.shape[1] != n_out:
                raise ValueError(f"problem {self.name!r}: a case does not match the sizes")
        if self.input_scale.shape != (n_in,) or self.output_scale.shape != (n_out,):
            raise ValueError(f"problem {self.name!r}: scaling does not match the sizes")
        if np.any(self.input_scale == 0) or np.any(self.output_scale == 0):
            raise ValueError(f"problem {self.name!r}: a scale factor is zero")

    @classmethod
    def unscaled(
        cls, name: str, cases: Sequence[Case], *, action: int | None = None, doc: str = ""
    ) -> Problem:
        """A problem built in code: inputs ``x0..``, outputs ``y0..``, network units as
        written (no scaling)."""
        n_in, n_out = cases[0].lo.shape[1], cases[0].coeffs.shape[1]
        return cls(
            name,
            tuple(cases),
            tuple(f"x{i}" for i in range(n_in)),
            tuple(f"y{j}" for j in range(n_out)),
            np.ones(n_in),
            np.zeros(n_in),
            np.ones(n_out),
            np.zeros(n_out),
            action=action,
            doc=doc,
        )

    @property
    def n_inputs(self) -> int:
        return len(self.input_names)

    @property
    def n_outputs(self) -> int:
        return len(self.output_names)

    def check_fits(self, n_inputs: int, n_outputs: int) -> None:
        """E311 unless the network has this problem's input and output counts."""
        check_sizes(
            f"property {self.name!r}",
            (self.n_inputs, self.n_outputs),
            (n_inputs, n_outputs),
            (describe_names(self.input_names), describe_names(self.output_names)),
            (self.source, self.source),
        )

    def raw_inputs(self, x: np.ndarray) -> np.ndarray:
        """Network-unit inputs (..., n_in) back to the spec's raw units."""
        return (np.asarray(x, dtype=np.float64) - self.input_offset) / self.input_scale

    def raw_outputs(self, y: np.ndarray) -> np.ndarray:
        return (np.asarray(y, dtype=np.float64) - self.output_offset) / self.output_scale

    def key(self) -> tuple:
        return tuple(sorted((case.key() for case in self.cases), key=repr))

    def equivalent(self, other: Problem) -> bool:
        """Same sizes and the same cases up to order (names and reports aside)."""
        return (
            self.n_inputs == other.n_inputs
            and self.n_outputs == other.n_outputs
            and self.key() == other.key()
        )


@dataclass(frozen=True, eq=False)
class Measure:
    """Volume in a region, defined once: the engine's box weights and the shield's coverage
    check both measure boxes with it.

    A box's volume is the product of its widths over the region's *free* inputs (of
    positive width in some box of the region), so a box pinned where another box is free
    has volume 0, and a region of points alone gives each point volume 1. Where a width
    of the region passes the float range, every width is taken halved; where the region's
    total then still does, relative to the region's greatest width per input. Every box
    measured gets the same unit, so ratios of volumes are what they would be in exact
    arithmetic, up to rounding.
    """

    free: np.ndarray
    """(n_inputs,) bool: the inputs of positive width in some box of the region."""
    halved: bool
    """Widths are taken as ``0.5 * hi - 0.5 * lo`` (a width of the region is past the range)."""
    unit: np.ndarray | None
    """(free inputs,) what widths are divided by (None: 1), when the total is past the range."""
    total: float
    """The region's volume: the sum of its boxes' (boxes that overlap count twice). Not
    positive (a region of lower dimension in each box, free in different inputs) or not
    finite: the region has no usable volume, and the engine weighs its boxes equally."""

    @classmethod
    def of_region(cls, boxes: Sequence[tuple[np.ndarray, np.ndarray]]) -> Measure:
        """The measure of the union of groups of boxes ``(lo, hi)``, each (k, n_inputs)."""
        free = np.zeros(boxes[0][0].shape[1], dtype=bool)
        for lo, hi in boxes:
            free |= (hi > lo).any(axis=0)
        with np.errstate(over="ignore", invalid="ignore"):
            halved = not all(np.isfinite((hi - lo)[:, free]).all() for lo, hi in boxes)
            measure = cls(free, halved, None, 0.0)
            total = measure._sum(boxes)
            if not np.isfinite(total) and free.any():
                unit = np.max([measure._widths(lo, hi).max(axis=0) for lo, hi in boxes], axis=0)
                measure = cls(free, halved, unit, 0.0)
                total = measure._sum(boxes)
        return cls(free, halved, measure.unit, total)

    @classmethod
    def of_problem(cls, problem: Problem) -> Measure:
        """The measure of a problem's region: all its cases' boxes."""
        return cls.of_region([(case.lo, case.hi) for case in problem.cases])

    @property
    def usable(self) -> bool:
        """True when the region's volume is positive and finite."""
        return bool(np.isfinite(self.total) and self.total > 0)

    def volumes(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """(k,) float64 volumes of the boxes ``[lo[i], hi[i]]``, (k, n_inputs), in this unit."""
        with np.errstate(over="ignore", invalid="ignore"):
            widths = self._widths(np.atleast_2d(lo), np.atleast_2d(hi))
            return np.prod(widths if self.unit is None else widths / self.unit, axis=1)

    def _widths(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        return (0.5 * hi - 0.5 * lo if self.halved else hi - lo)[:, self.free]

    def _sum(self, boxes: Sequence[tuple[np.ndarray, np.ndarray]]) -> float:
        return float(sum(self.volumes(lo, hi).sum() for lo, hi in boxes))


# --- what a Softmax or LogSoftmax head decides ----------------------------------------------


def head_compares(row: np.ndarray, const: float) -> tuple[int, int] | None:
    """``(j, k)`` when the atom ``row . p + const`` is ``lam (p_j - p_k)`` with ``lam > 0`` and
    no constant (its sign is that of ``y_j - y_k``), else None: the atoms a final Softmax or
    LogSoftmax decides (ivspec/engine/heads.py bounds them; lowering refuses the others)."""
    nonzero = np.flatnonzero(row)
    if const != 0.0 or nonzero.size != 2:
        return None
    a, b = (int(i) for i in nonzero)
    if row[a] != -row[b]:
        return None
    return (a, b) if row[a] > 0 else (b, a)


def head_refusal(
    head: str, row: np.ndarray, const: float, span: Span | None = None, name: str | None = None
) -> Diagnostic:
    """M008 for an atom ``row . p + const`` the head does not decide (``name``: its
    property's, when known; ``span``: where the atom is written)."""
    terms = " ".join(f"{c:+g}*y{j}" for j, c in enumerate(row) if c)
    constant = f" {const:+g}" if const else ""
    whose = f"property '{name}': the atom" if name is not None else "the property's atom"
    return Diagnostic(
        "M008",
        f"{whose} {terms or '0'}{constant} (compared with 0, in network units) is not a "
        f"comparison of two outputs, and the model ends in {head}",
        span,
        help=f"ivspec checks the decision of a {head} head on the logits it ranks: atoms "
        "y_j - y_k with no constant, on outputs scaled alike (y_j < y_k, y0 < [y1, y2], "
        "argmax forms); the probabilities themselves (p0 >= 0.9) are not bounded",
    )
