"""The problem the engine solves: one property, lowered.

``spec/`` (the .ivs language and .vnnlib import) produces :class:`Problem`;
``engine/`` consumes it. Neither side sees the other: this module is the
contract between them.

A problem is a tuple of :class:`Case`. A case is a union of input boxes (in
network units) paired with an output formula over linear atoms::

    atom i:   coeffs[i] . y + consts[i]  > 0    (strict[i])
              coeffs[i] . y + consts[i] >= 0    (not strict[i])

The formula is in negation normal form (``And`` / ``Or`` over atoms): lowering
pushes every ``not`` into the atoms by flipping them. The property holds when,
in every case, for every x in its boxes, the formula is true of f(x).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ivspec.errors import Span


@dataclass(frozen=True, slots=True)
class AtomRef:
    """Leaf of a formula: atom ``index`` of its case."""

    index: int


@dataclass(frozen=True, slots=True)
class And:
    children: tuple[Formula, ...]


@dataclass(frozen=True, slots=True)
class Or:
    children: tuple[Formula, ...]


Formula = AtomRef | And | Or


def formula_atoms(formula: Formula) -> list[int]:
    """Indices of the atoms a formula uses, in first-use order."""
    out: list[int] = []

    def walk(f: Formula) -> None:
        if isinstance(f, AtomRef):
            if f.index not in out:
                out.append(f.index)
        else:
            for child in f.children:
                walk(child)

    walk(formula)
    return out


def evaluate_formula(formula: Formula, atom_values: np.ndarray) -> np.ndarray:
    """Boolean value of ``formula`` given ``atom_values`` of shape (m, B): one row per atom."""
    if isinstance(formula, AtomRef):
        return atom_values[formula.index].astype(bool)
    parts = [evaluate_formula(child, atom_values) for child in formula.children]
    if isinstance(formula, And):
        return np.logical_and.reduce(parts)
    return np.logical_or.reduce(parts)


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
        if any(i < 0 or i >= m for i in formula_atoms(self.formula)):
            raise ValueError("formula refers to an atom that does not exist")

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
        return evaluate_formula(self.formula, truth)

    def contains(self, x: np.ndarray) -> np.ndarray:
        """(B,) bool: which inputs (B, n_in) lie in at least one box of the case."""
        x = np.atleast_2d(x)
        inside = (x[:, None, :] >= self.lo[None]) & (x[:, None, :] <= self.hi[None])
        return inside.all(axis=2).any(axis=1)

    def key(self) -> tuple:
        """A canonical, hashable form: equal keys mean equal cases up to the order of parts."""
        # "+ 0.0" turns -0.0 into 0.0: equal numbers must give equal keys (children sort by repr)
        lo, hi = (self.lo + 0.0).tolist(), (self.hi + 0.0).tolist()
        boxes = tuple(sorted(zip(map(tuple, lo), map(tuple, hi), strict=True)))

        def canon(f: Formula) -> tuple:
            if isinstance(f, AtomRef):
                i = f.index
                return ("atom", tuple((self.coeffs[i] + 0.0).tolist()),
                        float(self.consts[i]) + 0.0, bool(self.strict[i]))
            kids = tuple(sorted((canon(c) for c in f.children), key=repr))
            return ("and" if isinstance(f, And) else "or", kids)

        return boxes, canon(self.formula)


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

    @property
    def n_inputs(self) -> int:
        return len(self.input_names)

    @property
    def n_outputs(self) -> int:
        return len(self.output_names)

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
