"""VNN-LIB import (the unsafe region, negated) and export (round trip)."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from ivspec.errors import SpecError
from ivspec.lang.vnnlib import export_vnnlib, parse_vnnlib
from ivspec.problem import And, AtomRef, Case, Or, Problem
from tests.conftest import require_shared

HEADER = """; a test (with parentheses) in a comment
(declare-const X_0 Real)
(declare-const X_1 Real)
(declare-const Y_0 Real)
(declare-const Y_1 Real)
(declare-const Y_2 Real)
"""


def one(text: str, n_in=None, n_out=None) -> Problem:
    problems = parse_vnnlib(text, "dir/prop_7.vnnlib", n_in, n_out)
    assert len(problems) == 1
    return problems[0]


def test_every_shared_vnnlib_imports():
    files = sorted(require_shared("benchmarks").glob("*/vnnlib/*.vnnlib"))
    assert len(files) > 80
    for path in files:
        problem = one(path.read_text())
        assert problem.input_names[0] == "X_0" and problem.output_names[0] == "Y_0"
        assert problem.cases and all(np.all(c.lo <= c.hi) for c in problem.cases)
        assert problem.equivalent(parse_vnnlib(export_vnnlib(problem), "r.vnnlib", None, None)[0])


def test_acasxu_property_1_is_the_negation():
    path = require_shared("benchmarks", "acasxu", "vnnlib", "prop_1.vnnlib")
    problem = parse_vnnlib(path.read_text(), str(path), 5, 5)[0]
    assert problem.name == "prop_1" and problem.doc == "ACAS Xu property 1"
    (case,) = problem.cases
    _assert_tightest(case.lo[0], ["0.6", "-0.5", "-0.5", "0.45", "-0.5"], lower=True)
    _assert_tightest(case.hi[0], ["0.679857769", "0.5", "0.5", "0.5", "-0.45"], lower=False)
    # unsafe: Y_0 >= c (c = 3.991125645861615 exactly), boundary included
    c = Fraction("3.991125645861615")
    at = next(v for v in _floats_near(c) if Fraction(v) >= c)
    below = next(v for v in reversed(_floats_near(c)) if Fraction(v) < c)
    assert not case.holds(np.array([[at, 0, 0, 0, 0], [5.0, 0, 0, 0, 0]])).any()
    assert case.holds(np.array([[below, 9, 9, 9, 9], [3.99, 9, 9, 9, 9]])).all()


def _floats_near(c: Fraction) -> list[float]:
    f = float(c)
    return [
        math.nextafter(math.nextafter(f, -math.inf), -math.inf),
        math.nextafter(f, -math.inf),
        f,
        math.nextafter(f, math.inf),
    ]


def _assert_tightest(bounds, written, lower: bool) -> None:
    """Each bound is the float64 nearest inside the written decimal: the box holds exactly
    the float64 values that satisfy the bounds as written."""
    for value, text in zip(bounds.tolist(), written, strict=True):
        exact = Fraction(text)
        outside = math.nextafter(value, -math.inf if lower else math.inf)
        if lower:
            assert Fraction(value) >= exact > Fraction(outside)
        else:
            assert Fraction(value) <= exact < Fraction(outside)


def test_unsafe_le_between_outputs_becomes_strict_gt():
    problem = one(
        HEADER + "(assert (<= X_0 1)) (assert (>= X_0 0))\n"
        "(assert (<= X_1 1e-1)) (assert (>= X_1 -1.5E+0))\n(assert (<= Y_0 Y_1))"
    )
    (case,) = problem.cases
    np.testing.assert_array_equal(case.coeffs, [[1.0, -1.0, 0.0]])
    assert case.consts.tolist() == [0.0] and case.strict.tolist() == [True]
    np.testing.assert_array_equal(case.lo, [[0.0, -1.5]])
    np.testing.assert_array_equal(case.hi[0, 0], 1.0)
    _assert_tightest(case.hi[0, 1:], ["1e-1"], lower=False)  # below 0.1: float64 0.1 is above
    assert case.hi[0, 1] == math.nextafter(0.1, 0.0)
    assert case.holds(np.array([[2.0, 1.0, 0.0]])).all()
    assert not case.holds(np.array([[1.0, 1.0, 0.0]])).any()  # the tie is unsafe


def test_strict_unsafe_becomes_non_strict_safe():
    problem = one(
        HEADER + "(assert (and (<= X_0 1) (>= X_0 0) (<= X_1 0) (>= X_1 0)))\n(assert (< Y_2 -0.5))"
    )
    (case,) = problem.cases
    assert case.strict.tolist() == [False]
    assert case.holds(np.array([[0, 0, -0.5]])).all()  # Y_2 = -0.5 is not unsafe
    assert not case.holds(np.array([[0, 0, -0.6]])).any()


def test_disjunction_of_boxes_with_their_own_conditions():
    text = (
        HEADER
        + """
(assert (or
  (and (>= X_0 0) (<= X_0 1) (>= X_1 0) (<= X_1 1) (>= Y_0 Y_1) (>= Y_0 Y_2))
  (and (>= X_0 2) (<= X_0 3) (>= X_1 0) (<= X_1 1) (> Y_1 (+ Y_0 (* 2 Y_2) 0.5)))
  (and (>= X_0 0) (<= X_0 1) (>= X_1 0) (<= X_1 1) (<= Y_2 -1))
))"""
    )
    problem = one(text)
    assert len(problem.cases) == 2  # the first and third share their box
    by_lo = {tuple(c.lo[0]): c for c in problem.cases}
    shared, other = by_lo[(0.0, 0.0)], by_lo[(2.0, 0.0)]
    assert isinstance(shared.formula, And)
    # unsafe: (Y0 >= Y1 and Y0 >= Y2) or Y2 <= -1; a point of each is unsafe, others safe
    assert not shared.holds(np.array([[5.0, 1.0, 1.0], [0.0, 5.0, -2.0]])).any()
    assert shared.holds(np.array([[0.0, 5.0, 0.0]])).all()
    np.testing.assert_array_equal(other.coeffs, [[1.0, -1.0, 2.0]])
    assert other.consts.tolist() == [0.5] and other.strict.tolist() == [False]
    assert not other.holds(np.array([[0.0, 1.0, 0.0]])).any()  # 1 > 0.5: unsafe


def test_input_disjunction_with_one_condition_is_one_case_of_two_boxes():
    text = (
        HEADER
        + """
(assert (or (and (>= X_0 0) (<= X_0 1)) (and (>= X_0 2) (<= X_0 3))))
(assert (>= X_1 0.5)) (assert (<= X_1 0.5))
(assert (or (<= Y_0 Y_1) (<= Y_0 Y_2)))"""
    )
    (case,) = one(text).cases
    assert case.lo.shape == (2, 2) and sorted(case.lo[:, 0].tolist()) == [0.0, 2.0]
    assert isinstance(case.formula, And)  # not (a or b) = not a and not b
    assert case.contains(np.array([[2.5, 0.5]])).all()


def test_not_and_equality():
    text = HEADER + "(assert (and (= X_0 0.25) (>= X_1 0) (<= X_1 1)))\n(assert (not (> Y_0 0)))"
    (case,) = one(text).cases
    np.testing.assert_array_equal(case.lo[0], [0.25, 0.0])
    np.testing.assert_array_equal(case.hi[0], [0.25, 1.0])
    assert case.holds(np.array([[0.1, 0, 0]])).all() and not case.holds(np.zeros((1, 3))).any()


def test_sizes_must_match_the_model():
    text = HEADER + "(assert (and (>= X_0 0) (<= X_0 1) (>= X_1 0) (<= X_1 1) (<= Y_0 0)))"
    assert one(text, 2, 3).n_outputs == 3
    with pytest.raises(SpecError) as info:
        one(text, 2, 4)
    (d,) = info.value.diagnostics  # the one size check of .ivs and .vnnlib (E311)
    assert d.code == "E311" and d.span is not None
    assert d.message == "the spec declares 3 outputs (Y_0, Y_1, Y_2) but the network has 4"
    with pytest.raises(SpecError):
        one(text, 5, 3)


@pytest.mark.parametrize(
    "body,code,line,col,words",
    [
        ("(assert (<= X_0 1)", "V001", 7, 1, "unclosed"),
        ("(assert (<= X_0 1)))", "V001", 7, 20, "unbalanced"),
        ("(assert (<= X_5 1))", "V003", 7, 13, "not declared"),
        ("(assert (<= Z 1))", "V003", 7, 13, "unknown name"),
        ("(assert (<= (* X_0 X_1) 1))", "V004", 7, 13, "not linear"),
        ("(assert (<= X_0 Y_0))", "V004", 7, 9, "mixes inputs and outputs"),
        ("(assert (<= (+ X_0 X_1) 1))", "V004", 7, 9, "single inputs"),
        ("(push 1)", "V002", 7, 2, "unknown command"),
        ("(assert (>= X_0 0) (>= X_1 0))", "V001", 7, 1, "one formula"),
        ("(assert (and (<= X_0 1) (>= X_0 0) (<= X_1 1) (<= Y_0 0)))", "V006", 7, 14, "X_1 has no"),
    ],
)
def test_malformed_files_have_line_and_column(body, code, line, col, words):
    with pytest.raises(SpecError) as info:
        one(HEADER + body)
    (diag,) = info.value.diagnostics
    assert diag.code == code and words in diag.message
    assert (diag.span.file, diag.span.line, diag.span.column) == ("dir/prop_7.vnnlib", line, col)
    assert f"dir/prop_7.vnnlib:{line}:{col}: error[{code}]" in info.value.render()


def test_declared_twice_and_gaps():
    with pytest.raises(SpecError, match="declared twice"):
        one(HEADER + "(declare-const X_0 Real)")
    with pytest.raises(SpecError, match="X_3 is declared but X_2 is not"):
        one(HEADER + "(declare-const X_3 Real)(assert (<= Y_0 0))")


def _problem(cases) -> Problem:
    return Problem.unscaled("p", tuple(cases))


def test_round_trip_of_constructed_problems():
    rng = np.random.default_rng(3)
    lo = rng.uniform(-1, 0, (2, 3)) / 3
    c1 = Case(
        lo,
        lo + 0.1,
        rng.normal(size=(3, 4)) / 7,
        rng.normal(size=3) / 3,
        [True, False, True],
        Or((AtomRef(0), And((AtomRef(1), AtomRef(2))))),
    )
    c2 = Case(
        [[0.0, 0.0, 0.0]],
        [[0.0, 1e-300, 1.5e10]],
        [[1.0, -1.0, 0, 0], [0, 0, 1.0, 0]],
        [0.0, -2.5],
        [False, True],
        And((AtomRef(0), AtomRef(1))),
    )
    original = _problem([c1, c2])
    text = export_vnnlib(original)
    back = parse_vnnlib(text, "out/p.vnnlib", 3, 4)[0]
    assert back.name == "p" and original.equivalent(back)
    # semantics agree on random outputs, case by case
    y = rng.normal(size=(200, 4))
    for case in original.cases:
        twin = next(b for b in back.cases if b.key() == case.key())
        np.testing.assert_array_equal(case.holds(y), twin.holds(y))


def test_export_of_an_always_false_formula():
    case = Case([[0.0]], [[1.0]], [[0.0, 0.0]], [0.0], [True], AtomRef(0))
    original = _problem([case])
    back = parse_vnnlib(export_vnnlib(original), "q.vnnlib", 1, 2)[0]
    assert original.equivalent(back)


def _random_formula(rng, m: int, depth: int):
    if depth == 0 or rng.random() < 0.3:
        return AtomRef(int(rng.integers(m)))
    kids = tuple(_random_formula(rng, m, depth - 1) for _ in range(int(rng.integers(2, 4))))
    return And(kids) if rng.random() < 0.5 else Or(kids)


@pytest.mark.parametrize("seed", range(20))
def test_round_trip_of_random_problems(seed):
    rng = np.random.default_rng(seed)
    n_in, n_out = int(rng.integers(1, 5)), int(rng.integers(1, 5))
    cases = []
    for _ in range(int(rng.integers(1, 4))):
        k, m = int(rng.integers(1, 3)), int(rng.integers(1, 5))
        lo = rng.normal(size=(k, n_in)) * 10.0 ** rng.integers(-8, 8)
        hi = lo + rng.uniform(0, 1, size=(k, n_in)) * (rng.random() < 0.8)
        coeffs = rng.normal(size=(m, n_out)) * (rng.random((m, n_out)) < 0.7)
        cases.append(
            Case(
                lo,
                hi,
                coeffs,
                rng.normal(size=m) * (rng.random(m) < 0.5),
                rng.random(m) < 0.5,
                _random_formula(rng, m, 3),
            )
        )
    original = _problem(cases)
    back = parse_vnnlib(export_vnnlib(original), "r.vnnlib", n_in, n_out)[0]
    assert original.equivalent(back)
    y = rng.normal(size=(100, n_out)) * 3
    for case in original.cases:
        twin = next(b for b in back.cases if b.key() == case.key())
        np.testing.assert_array_equal(case.holds(y), twin.holds(y))


@pytest.mark.parametrize("family", ["acasxu", "rl"])
def test_ground_truth_pairs_fit_their_networks(family):
    import csv

    from ivspec.network import load_network

    root = require_shared("benchmarks", family)
    nets = {}
    with open(root / "ground_truth.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert rows
    for row in rows:
        if row["onnx"] not in nets:
            nets[row["onnx"]] = load_network(root / row["onnx"])
        net = nets[row["onnx"]]
        path = root / row["vnnlib"]
        (problem,) = parse_vnnlib(path.read_text(), str(path), net.n_inputs, net.n_outputs)
        assert problem.n_inputs == net.n_inputs and problem.n_outputs == net.n_outputs


def test_acasxu_property_2_unsafe_when_coc_is_maximal():
    path = require_shared("benchmarks", "acasxu", "vnnlib", "prop_2.vnnlib")
    (case,) = parse_vnnlib(path.read_text(), str(path), 5, 5)[0].cases
    assert not case.holds(np.array([[1.0, 0.5, 0.2, 1.0, -3.0]])).any()  # COC maximal (tie too)
    assert case.holds(np.array([[1.0, 0.5, 1.2, 1.0, -3.0]])).all()
