"""Constant atoms: a list naming the compared output, a family member compared with itself,
and a hand-written comparison whose outputs cancel fold to constants, exactly."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.lang import lower, parse_spec
from tests.lang.helpers import spec_errors

H = "inputs x[3] in [0, 1]\noutputs y[3]\n"
SAMPLES = np.random.default_rng(1).integers(-2, 3, size=(300, 3)).astype(float)  # many ties


def problems(text: str):
    return lower(parse_spec(text))


def truth(problem, ys=SAMPLES) -> list[bool]:
    (case,) = problem.cases
    return case.holds(ys).tolist()


def codes(text: str) -> list[str]:
    return [d.code for d in spec_errors(text).diagnostics]


@pytest.mark.parametrize(
    ("post", "fn"),
    [
        ("y1 < [y0..y2]", lambda y: y[1] < y[0] or y[1] < y[2]),
        ("y1 <= [y0..y2]", lambda y: True),
        ("[y] <= y0", lambda y: y[1] <= y[0] and y[2] <= y[0]),
        ("[y] < y0", lambda y: False),
        ("y1 < any(y)", lambda y: y[1] < y[0] or y[1] < y[2]),
        ("all(y) <= y2", lambda y: y[0] <= y[2] and y[1] <= y[2]),
        ("not y1 < [y0..y2]", lambda y: y[1] >= y[0] and y[1] >= y[2]),
        ("not [y] < y0 and y1 > y2", lambda y: y[1] > y[2]),
        ("[y] < y0 or y1 > y2", lambda y: y[1] > y[2]),
    ],
)
def test_a_list_naming_the_compared_output_is_exact(post, fn):
    text = H + f"property p: x0 in [0, 1] => {post}\n"
    spec = parse_spec(text)
    assert spec.warnings == ()
    (problem,) = lower(spec)
    assert truth(problem) == [bool(fn(y)) for y in SAMPLES]


def test_constant_posts_lower_to_one_constant_atom():
    (true_p,) = problems(H + "property t: x0 in [0, 1] => y1 <= [y1]\n")
    (false_p,) = problems(H + "property f: x0 in [0, 1] => y1 < [y1]\n")
    for problem, value in ((true_p, True), (false_p, False)):
        (case,) = problem.cases
        assert case.coeffs.shape == (1, 3) and not case.coeffs.any()
        assert truth(problem) == [value] * len(SAMPLES)


def test_constant_atoms_survive_output_scaling():
    text = (
        "inputs x[3] in [0, 1]\noutputs y[3] in [0, 1] -> [1, 5]\n"
        "property p: x0 in [0, 1] => y1 < [y0..y2]\n"
    )
    (problem,) = problems(text)
    net = SAMPLES * 4.0 + 1.0  # network units, exact in binary
    assert truth(problem, net) == [bool(y[1] < y[0] or y[1] < y[2]) for y in SAMPLES]


def test_family_members_fold_silently():
    text = H + "for j in 0..2:\n    property p{j}: x0 in [0, 1] => y{j} < y1\n"
    spec = parse_spec(text)
    assert spec.warnings == ()
    p0, p1, p2 = lower(spec)
    assert truth(p1) == [False] * len(SAMPLES)
    assert truth(p0) == [bool(y[0] < y[1]) for y in SAMPLES]


def test_an_explicit_constant_comparison_is_a_warning():
    spec = parse_spec(H + "property p: x0 in [0, 1] => y0 - y0 > 1 or y1 > y2\n")
    assert [w.code for w in spec.warnings] == ["W305"]
    assert "always false" in spec.warnings[0].message
    (problem,) = lower(spec)
    assert truth(problem) == [bool(y[1] > y[2]) for y in SAMPLES]


def test_no_output_at_all_is_still_an_error():
    assert codes(H + "property p: x0 in [0, 1] => 1 < 2\n") == ["E305"]
