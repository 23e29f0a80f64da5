"""``Problem.action``: read off the lowered formula ("action k is never chosen", ties to the
lowest index), whatever the spelling, for .ivs and .vnnlib alike."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.lang import lower, parse_spec
from ivspec.lang.vnnlib import parse_vnnlib
from ivspec.problem import And, AtomRef, Case, Or, never_chosen

H = "inputs x[3] in [0, 1]\noutputs y[3]\n"
H4 = "inputs x[3] in [0, 1]\noutputs y[4]\n"


def problems(text: str):
    return lower(parse_spec(text))


def action(post: str, head: str = H4):
    (problem,) = problems(head + f"property p: x0 in [0, 1] => {post}\n")
    return problem.action


@pytest.mark.parametrize(
    "post", ["y1 < [y0..y2]", "y1 < [y]", "y1 < any(y0, y1, y2)", "y1 < [y0, y2]"]
)
def test_action_is_set_when_the_list_includes_the_output(post):
    (problem,) = problems(H + f"property p: x0 in [0, 1] => {post}\n")
    assert problem.action == 1


def test_action_needs_every_other_output():
    (problem,) = problems(H + "property p: x0 in [0, 1] => y1 < [y1, y2]\n")
    assert problem.action is None


@pytest.mark.parametrize(("post", "k"), [
    ("argmax != y2", 2),
    ("not argmax == y2", 2),  # the same formula as argmax != y2
    ("argmax in [y except y2]", 2),
    ("argmax not in [y2]", 2),  # an or of argmax == y_m over the others
    ("y3 <= [y0..y2]", 3),  # a tie goes to the lower index: y3 is not chosen
    ("any(y0..y2) > y3", 3),
])  # fmt: skip
def test_the_spelling_does_not_matter(post, k):
    assert action(post) == k


@pytest.mark.parametrize("post", [
    "y0 <= [y1..y3]",  # a tie with y1 goes to y0
    "argmax not in [y1, y2]",
    "argmax(y0..y2) != y1",
    "y1 < [y0, y2] and y0 > y3",
    "argmin != y2",
])  # fmt: skip
def test_other_formulas_have_no_action(post):
    assert action(post) is None


def test_with_two_outputs_one_comparison_is_an_action():
    head = "inputs x[3] in [0, 1]\noutputs y[2]\n"
    assert action("y0 < y1", head) == 0
    assert action("y1 <= y0", head) == 1  # a tie goes to y0
    assert action("y0 <= y1", head) is None


def test_output_scaling_counts():
    same = "inputs x[3] in [0, 1]\noutputs y[4] in [0, 10] -> [0, 1]\n"
    mixed = ("inputs x[3] in [0, 1]\noutputs a[2] in [0, 10] -> [0, 1], "
             "b[2] in [0, 1] -> [0, 1]\n")  # fmt: skip
    assert action("y1 < [y except y1]", same) == 1
    assert action("a1 < [a0, b0, b1]", mixed) is None  # the network's argmax is another


def test_vnnlib_properties_get_an_action_too():
    decl = "".join(f"(declare-const X_{i} Real)\n" for i in range(2))
    decl += "".join(f"(declare-const Y_{j} Real)\n" for j in range(3))
    bounds = "(assert (and (>= X_0 0) (<= X_0 1) (>= X_1 0) (<= X_1 1)))\n"
    unsafe = "(assert (and (>= Y_1 Y_0) (>= Y_1 Y_2)))\n"  # Y_1 maximal: safe is y1 < [others]
    (problem,) = parse_vnnlib(decl + bounds + unsafe, "p.vnnlib")
    assert problem.action == 1
    other = "(assert (<= Y_1 Y_0))\n"
    (problem,) = parse_vnnlib(decl + bounds + other, "q.vnnlib")
    assert problem.action is None


def test_never_chosen_reads_a_case_built_in_code():
    lo, hi = np.zeros((1, 1)), np.ones((1, 1))
    beats = [[1.0, -1.0, 0.0], [0.0, -1.0, 1.0]]  # y0 - y1, y2 - y1
    case = Case(lo, hi, beats, [0.0, 0.0], [False, True], Or((AtomRef(0), AtomRef(1))))
    assert never_chosen(case) == 1
    case = Case(lo, hi, beats, [0.0, 0.0], [False, False], Or((AtomRef(0), AtomRef(1))))
    assert never_chosen(case) is None  # y2 - y1 >= 0: a tie goes to y1
    case = Case(lo, hi, beats, [0.0, 0.0], [True, True], And((AtomRef(0), AtomRef(1))))
    assert never_chosen(case) is None
