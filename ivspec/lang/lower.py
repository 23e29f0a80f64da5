"""What a spec states -> :class:`~ivspec.problem.Problem`: the one lowering of ``.ivs`` and
``.vnnlib``.

Both state a property as cases, each a union of input boxes and an output formula over
:class:`~ivspec.problem.Atom`, in the spec's raw units (:class:`Stated`), and say what
they declare of the network (:class:`Interface`). Lowering

- checks the network's sizes against the declarations (E311, the one size check,
  :func:`~ivspec.problem.check_sizes`);
- maps boxes and atoms to network units through each element's scaling
  (``network = factor * raw + offset``), strictness kept;
- numbers the atoms of each case (``Atom`` -> ``AtomRef`` and a row of ``coeffs``,
  ``consts``, ``strict``) and flattens its formula;
- makes cases with the same formula one case of several boxes;
- reads ``Problem.action`` off the lowered formula
  (:func:`~ivspec.problem.never_chosen`);
- and, for a network that ends in Softmax or LogSoftmax (``head``), refuses every atom
  the head does not decide (M008, at the comparison that writes it; docs/network.md).

A postcondition the check folded to a constant lowers to one atom with zero
coefficients: ``1 > 0`` (holds everywhere) or ``0 > 0`` (holds nowhere).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ivspec import problem as pb
from ivspec.errors import Diagnostic, ModelError, Span, SpecError, in_source_order
from ivspec.lang.check import Group, Spec

Boxes = Sequence[tuple[Sequence[float], Sequence[float]]]
"""Boxes ``(lo, hi)`` over all input elements in flat order, raw units."""


@dataclass(frozen=True, eq=False)
class Interface:
    """What a spec declares of the network it is about: the names of its elements, how
    each maps from raw to network units, and where it is declared (for E311)."""

    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    input_scale: np.ndarray
    input_offset: np.ndarray
    output_scale: np.ndarray
    output_offset: np.ndarray
    described: tuple[str, str]
    """The inputs and the outputs as the spec declares them, e.g. ``("x0..x2", "y0..y3")``."""
    spans: tuple[Span | None, Span | None]
    """Where the inputs and the outputs are declared."""
    sources: dict[str, str] = field(default_factory=dict)
    """File name -> text, for the caret under a diagnostic."""
    inputs_as_written: bool = False
    """See :attr:`~ivspec.problem.Problem.inputs_as_written`."""

    def check_sizes(self, n_inputs: int | None, n_outputs: int | None) -> None:
        pb.check_sizes(
            "the spec",
            (len(self.input_names), len(self.output_names)),
            (n_inputs, n_outputs),
            self.described,
            self.spans,
            self.sources,
        )


@dataclass(frozen=True, eq=False)
class Stated:
    """One property as a spec states it, raw units: each case is (boxes, formula over Atom)."""

    name: str
    cases: tuple[tuple[Boxes, pb.Formula], ...]
    doc: str = ""
    span: Span | None = None
    atom_spans: Mapping[pb.Atom, Span] = field(default_factory=dict)
    """Where each atom of the cases' formulas is written (those missing: at ``span``)."""


def lower_stated(
    properties: Iterable[Stated],
    interface: Interface,
    n_inputs: int | None = None,
    n_outputs: int | None = None,
    head: str | None = None,
) -> list[pb.Problem]:
    """One Problem per stated property, in order; the sizes, when given, must be the
    declared ones (E311). ``head``: the network's final Softmax or LogSoftmax, if it has
    one (``Network.head``): an atom it does not decide is M008 at the comparison that
    writes it, every one reported at once (:class:`~ivspec.errors.ModelError`)."""
    interface.check_sizes(n_inputs, n_outputs)
    problems, refused = [], {}
    for prop in properties:
        problem, found = _lower(prop, interface, head)
        problems.append(problem)
        for d in found:  # one per place: a family's instances share theirs
            refused.setdefault(d.span, d)
    if refused:
        raise ModelError(in_source_order(refused.values()), interface.sources)
    return problems


def _lower(
    prop: Stated, interface: Interface, head: str | None
) -> tuple[pb.Problem, list[Diagnostic]]:
    """The Problem, and M008 for each atom ``head`` does not decide."""
    cases: list[pb.Case] = []
    boxes: list[tuple[list, list]] = []
    index: dict[tuple, int] = {}
    refused: list[Diagnostic] = []
    for raw_boxes, formula in prop.cases:
        case, atoms = _lower_case(raw_boxes, formula, prop, interface)
        if head is not None:
            refused += _head_refusals(case, atoms, prop, head)
        key = case.key()[1]
        if key in index:  # the same formula: one case, several boxes
            boxes[index[key]][0].append(case.lo)
            boxes[index[key]][1].append(case.hi)
        else:
            index[key] = len(cases)
            cases.append(case)
            boxes.append(([case.lo], [case.hi]))
    cases = [
        pb.Case(np.concatenate(los), np.concatenate(his), c.coeffs, c.consts, c.strict, c.formula)
        if len(los) > 1
        else c
        for c, (los, his) in zip(cases, boxes, strict=True)
    ]
    actions = {pb.never_chosen(case) for case in cases}
    problem = pb.Problem(
        name=prop.name,
        cases=tuple(cases),
        input_names=interface.input_names,
        output_names=interface.output_names,
        input_scale=interface.input_scale,
        input_offset=interface.input_offset,
        output_scale=interface.output_scale,
        output_offset=interface.output_offset,
        action=actions.pop() if len(actions) == 1 else None,
        doc=prop.doc,
        source=prop.span,
        inputs_as_written=interface.inputs_as_written,
    )
    return problem, refused


def _head_refusals(
    case: pb.Case, atoms: dict[pb.Atom, int], prop: Stated, head: str
) -> list[Diagnostic]:
    """M008 for each atom of ``case`` (its row in ``atoms``) that ``head`` does not decide,
    at the atom's place (:func:`ivspec.problem.head_compares`: the engine's rule too)."""
    refused = []
    for atom, row in atoms.items():
        if pb.head_compares(case.coeffs[row], case.consts[row]) is None:
            span = prop.atom_spans.get(atom, prop.span)
            refused.append(
                pb.head_refusal(head, case.coeffs[row], case.consts[row], span, prop.name)
            )
    return refused


def _lower_case(
    raw_boxes: Boxes, formula: pb.Formula, prop: Stated, interface: Interface
) -> tuple[pb.Case, dict[pb.Atom, int]]:
    """The case in network units, and the row of each of its atoms."""
    in_scale, in_offset = interface.input_scale, interface.input_offset
    out_scale, out_offset = interface.output_scale, interface.output_offset
    raw_lo = np.array([box[0] for box in raw_boxes], dtype=np.float64)
    raw_hi = np.array([box[1] for box in raw_boxes], dtype=np.float64)
    a = raw_lo * in_scale + in_offset
    b = raw_hi * in_scale + in_offset
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    atoms: dict[pb.Atom, int] = {}
    lowered = pb.flatten(
        pb.map_leaves(formula, lambda atom: pb.AtomRef(atoms.setdefault(atom, len(atoms))))
    )
    coeffs = np.zeros((len(atoms), len(out_scale)))
    consts = np.zeros(len(atoms))
    strict = np.zeros(len(atoms), dtype=bool)
    with np.errstate(over="ignore", invalid="ignore"):  # overflow is E322 just below
        for atom, row in atoms.items():
            consts[row] = atom.const
            strict[row] = atom.strict
            for j, c in atom.terms:  # raw_j = (y_j - offset_j) / scale_j
                coeffs[row, j] += c / out_scale[j]
                consts[row] -= c * out_offset[j] / out_scale[j]
    if not (np.isfinite(coeffs).all() and np.isfinite(consts).all()):
        raise SpecError(Diagnostic(
            "E322", f"property '{prop.name}' overflows in network units (a coefficient of an "
            "output, scaled to the network, is not finite)", prop.span,
            help="the property's coefficients and the outputs' scaling multiply beyond "
            "about 1.8e+308: use smaller coefficients or a milder scaling",
        ), interface.sources)  # fmt: skip
    return pb.Case(lo, hi, coeffs, consts, strict, lowered), atoms


def _maps(groups: tuple[Group, ...]) -> tuple[np.ndarray, np.ndarray]:
    scale, offset = [], []
    for g in groups:
        for factor, shift in g.scales or [(1.0, 0.0)] * g.length:
            scale.append(factor)
            offset.append(shift)
    return np.asarray(scale, dtype=np.float64), np.asarray(offset, dtype=np.float64)


def interface(spec: Spec) -> Interface:
    """What a checked ``.ivs`` spec declares."""
    return Interface(
        spec.input_names(),
        spec.output_names(),
        *_maps(spec.inputs),
        *_maps(spec.outputs),
        described=tuple(
            ", ".join(g.describe() for g in groups) or "none"
            for groups in (spec.inputs, spec.outputs)
        ),
        spans=tuple(groups[0].span if groups else None for groups in (spec.inputs, spec.outputs)),
        sources={spec.file: spec.source} if spec.source else {},
    )


def lower(
    spec: Spec,
    n_inputs: int | None = None,
    n_outputs: int | None = None,
    head: str | None = None,
) -> list:
    """One Problem per property of a checked ``.ivs`` spec, in order; sizes default to the
    declared ones; ``head`` as in :func:`lower_stated`."""
    stated = (  # where the atoms are written matters only to a head's refusals
        Stated(p.name, ((p.boxes, p.post),), p.doc, p.span, p.atom_spans() if head else {})
        for p in spec.properties
    )
    return lower_stated(stated, interface(spec), n_inputs, n_outputs, head)
