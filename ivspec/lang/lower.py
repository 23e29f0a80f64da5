"""A checked :class:`Spec` -> one :class:`~ivspec.problem.Problem` per property.

Boxes and atoms go from the spec's raw units to network units through each
group's scaling (``network = factor * raw + offset``); strictness is kept.
The network's sizes, when given, must match the declarations (E311).
A postcondition the check folded to a constant lowers to one atom with zero
coefficients: ``1 > 0`` (holds everywhere) or ``0 > 0`` (holds nowhere).
"""

from __future__ import annotations

import numpy as np

from ivspec import problem as pb
from ivspec.errors import Diagnostic, SpecError
from ivspec.lang.check import CheckedProperty, FAnd, FOr, Formula, Group, LinAtom, Spec


def _maps(groups: tuple[Group, ...]) -> tuple[np.ndarray, np.ndarray]:
    scale, offset = [], []
    for g in groups:
        for factor, shift in g.scales or [(1.0, 0.0)] * g.length:
            scale.append(factor)
            offset.append(shift)
    return np.asarray(scale, dtype=np.float64), np.asarray(offset, dtype=np.float64)


def _check_sizes(spec: Spec, n_inputs: int | None, n_outputs: int | None) -> None:
    diagnostics = []
    for kind, given, groups, declared in (
        ("inputs", n_inputs, spec.inputs, spec.n_inputs),
        ("outputs", n_outputs, spec.outputs, spec.n_outputs),
    ):
        if given is not None and given != declared:
            names = ", ".join(g.describe() for g in groups) or "none"
            diagnostics.append(Diagnostic(
                "E311",
                f"the spec declares {declared} {kind} ({names}) but the network has {given}",
                groups[0].span if groups else None,
                help=f"declare {given} {kind} in the order the network takes them",
            ))  # fmt: skip
    if diagnostics:
        raise SpecError(diagnostics, {spec.file: spec.source} if spec.source else {})


def _formula(f: Formula, atoms: dict[LinAtom, int]) -> pb.Formula:
    if isinstance(f, LinAtom):
        if f not in atoms:
            atoms[f] = len(atoms)
        return pb.AtomRef(atoms[f])
    kind = type(f)
    kids: list[pb.Formula] = []
    for child in f.children:  # flatten nested and/and, or/or
        while isinstance(child, kind) and len(child.children) == 1:
            child = child.children[0]
        if isinstance(child, kind):
            kids += [_formula(c, atoms) for c in _flat(child, kind)]
        else:
            kids.append(_formula(child, atoms))
    return pb.And(tuple(kids)) if kind is FAnd else pb.Or(tuple(kids))


def _flat(f: FAnd | FOr, kind: type) -> list[Formula]:
    out: list[Formula] = []
    for child in f.children:
        out += _flat(child, kind) if isinstance(child, kind) else [child]
    return out


def lower_property(
    prop: CheckedProperty,
    spec: Spec,
    maps: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> pb.Problem:
    """One checked property -> its Problem (network units)."""
    in_scale, in_offset, out_scale, out_offset = maps or (*_maps(spec.inputs), *_maps(spec.outputs))
    raw_lo = np.array([box[0] for box in prop.boxes], dtype=np.float64)
    raw_hi = np.array([box[1] for box in prop.boxes], dtype=np.float64)
    a = raw_lo * in_scale + in_offset
    b = raw_hi * in_scale + in_offset
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    atoms: dict[LinAtom, int] = {}
    formula = _formula(prop.post, atoms)
    n_out = len(out_scale)
    coeffs = np.zeros((len(atoms), n_out))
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
        ), {spec.file: spec.source} if spec.source else {})  # fmt: skip
    case = pb.Case(lo, hi, coeffs, consts, strict, formula)
    return pb.Problem(
        name=prop.name,
        cases=(case,),
        input_names=spec.input_names(),
        output_names=spec.output_names(),
        input_scale=in_scale,
        input_offset=in_offset,
        output_scale=out_scale,
        output_offset=out_offset,
        action=prop.action,
        doc=prop.doc,
        source=prop.span,
    )


def lower(spec: Spec, n_inputs: int | None = None, n_outputs: int | None = None) -> list:
    """One Problem per property, in order; sizes default to the declared ones."""
    _check_sizes(spec, n_inputs, n_outputs)
    maps = (*_maps(spec.inputs), *_maps(spec.outputs))
    return [lower_property(prop, spec, maps) for prop in spec.properties]
