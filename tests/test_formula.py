"""The one output formula (ivspec/problem.py): negate, fold, flatten, and its readings."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from ivspec import problem as pb
from ivspec.problem import (
    BOOLEAN,
    FALSE,
    KLEENE,
    MARGIN,
    MINMAX,
    TRUE,
    And,
    Atom,
    AtomRef,
    Or,
    columns,
    evaluate,
)

T, U, F = 1, 0, -1
A = Atom(((0, 1.0),), 0.0, True)  # y0 > 0
B = Atom(((1, 1.0), (0, -2.0)), 0.5, False)  # y1 - 2 y0 + 0.5 >= 0
C = Atom(((1, -1.0),), 1.0, True)  # 1 - y1 > 0


def truth(f: pb.Formula, y: np.ndarray) -> np.ndarray:
    """Point truth of a formula over Atoms, straight from the definition."""

    def leaf(a: Atom) -> np.ndarray:
        v = sum((c * y[:, j] for j, c in a.terms), np.full(len(y), a.const))
        return v > 0 if a.strict else v >= 0

    return evaluate(f, leaf, BOOLEAN)


FORMULAS = [
    A,
    And((A, B)),
    Or((A, And((B, C)))),
    And((Or((A, C)), Or((B, And((C, A)))))),
    Or((A, Or((B, Or((C,)))))),
    And((A, TRUE)),
    Or((FALSE, And((B, FALSE)))),
]
POINTS = np.array(list(itertools.product([-1.0, -0.25, 0.0, 0.25, 0.5, 1.0], repeat=2)))


@pytest.mark.parametrize("f", FORMULAS)
def test_negate_is_the_complement_and_stays_in_nnf(f):
    g = pb.negate(f)
    np.testing.assert_array_equal(truth(g, POINTS), ~truth(f, POINTS))
    assert pb.negate(g) == f


@pytest.mark.parametrize("f", FORMULAS)
def test_fold_and_flatten_keep_the_meaning(f):
    for g in (pb.fold(f), pb.flatten(f), pb.flatten(pb.fold(f))):
        np.testing.assert_array_equal(truth(g, POINTS), truth(f, POINTS))


def test_fold_leaves_no_constant_atom_unless_it_is_one():
    assert pb.fold(And((A, TRUE))) == A
    assert pb.fold(Or((A, TRUE))) == TRUE
    assert pb.fold(And((A, FALSE))) == FALSE
    assert pb.fold(Or((FALSE, FALSE))) == FALSE
    assert pb.fold(Atom((), 0.0, False)) == TRUE  # 0 >= 0


def test_flatten_merges_nested_chains_of_one_kind():
    assert pb.flatten(Or((A, Or((B, Or((C,))))))) == Or((A, B, C))
    assert pb.flatten(And((Or((A,)),))) == A
    assert pb.flatten(And((A, Or((B, C))))) == And((A, Or((B, C))))


def test_leaves_are_distinct_in_first_use_order():
    assert pb.leaves(And((B, Or((A, B)), C))) == [B, A, C]


def test_a_lowered_formula_cannot_be_negated():
    with pytest.raises(TypeError):
        pb.negate(And((AtomRef(0), AtomRef(1))))


@pytest.mark.parametrize(("a", "b"), list(itertools.product([T, U, F], repeat=2)))
def test_kleene_and_or_tables(a, b):
    status = np.array([[a, b]], dtype=np.int8)
    conj = evaluate(And((AtomRef(0), AtomRef(1))), columns(status), KLEENE)[0]
    disj = evaluate(Or((AtomRef(0), AtomRef(1))), columns(status), KLEENE)[0]
    rank = {F: 0, U: 1, T: 2}
    assert rank[int(conj)] == min(rank[a], rank[b])
    assert rank[int(disj)] == max(rank[a], rank[b])


def test_kleene_nested():
    f = And((Or((AtomRef(0), AtomRef(1))), AtomRef(2)))
    status = np.array([[F, T, T], [F, U, T], [T, F, F], [U, U, U]], dtype=np.int8)
    assert evaluate(f, columns(status), KLEENE).tolist() == [T, U, F, U]


def test_margin_picks_the_deciding_atom():
    f = Or((AtomRef(0), And((AtomRef(1), AtomRef(2)))))
    values = np.array([[-3.0, 2.0, 1.0], [1.0, -5.0, 4.0]])
    m, atom = evaluate(f, lambda r: (values[:, r.index], np.full(2, r.index)), MARGIN)
    assert m.tolist() == [1.0, 1.0]
    assert atom.tolist() == [2, 0]


def test_the_margin_value_is_the_minmax_reading():
    values = np.random.default_rng(3).normal(size=(50, 4))
    f = And((Or((AtomRef(0), AtomRef(1))), Or((AtomRef(2), And((AtomRef(3), AtomRef(0)))))))
    with_atoms = evaluate(f, lambda r: (values[:, r.index], np.full(50, r.index)), MARGIN)[0]
    np.testing.assert_array_equal(evaluate(f, columns(values), MINMAX), with_atoms)
    # and the margin is positive exactly where the strict formula holds
    np.testing.assert_array_equal(with_atoms > 0, evaluate(f, columns(values > 0), BOOLEAN))
