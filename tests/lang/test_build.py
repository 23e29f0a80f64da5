"""The Python builder makes the parser's AST; str() is canonical .ivs text."""

from __future__ import annotations

import numpy as np
import pytest

import ivspec
from ivspec.lang.parser import parse_ast


def _groups():
    x = ivspec.inputs("x", 9, domain=(0, 1))
    y = ivspec.outputs("y", 12)
    return x, y


def test_builder_text_and_ast_match_the_parser():
    x, y = _groups()
    p = ivspec.Property("theta_0L", x[0].within(1, 1) & x[1:9].within(0, 1), y[0] < [y[1:12]],
                        doc="joint 0 at its left limit")  # fmt: skip
    text = str(p)
    assert text == (
        "inputs x[9] in [0, 1]\noutputs y[12]\n\n"
        'property theta_0L "joint 0 at its left limit":\n'
        "    x0 in [1, 1] and x1..x8 in [0, 1] => y0 < [y1..y11]\n"
    )
    assert parse_ast(text).statements[-1] == p.node


def test_operators_build_every_atom():
    x, y = _groups()
    pre = (x[0] >= 0.5) | ~(x[1] <= 0.5) & x[2].between(0, 0.25) & x[3:5].not_within(0.4, 0.6)
    post = (
        ([y[1], y[2]] < y[0])
        & (ivspec.argmax != y[3])
        & (2 * (y[3] - y[4]) + 0.5 >= y.without(y[3]).any())
        & ivspec.argmin.isin([y[0], y[1]])
        & ivspec.argmax.not_in([y[5]])
        & (ivspec.all_of(y[6:9]) < ivspec.any_of(y[9], y[10]))
        & (y[11] / 2 - -1 > 1 - y[-1])
    )
    p = ivspec.Property("many", pre, post)
    body = str(p).splitlines()[-1].strip()
    assert body == (
        "x0 >= 0.5 or not x1 <= 0.5 and 0 <= x2 <= 0.25 and x3..x4 not in [0.4, 0.6] => "
        "[y1, y2] < y0 and argmax != y3 and 2*(y3 - y4) + 0.5 >= any(y except y3) and "
        "argmin in [y0, y1] and argmax not in [y5] and all(y6..y8) < any(y9, y10) and "
        "y11/2 - -1 > 1 - y11"
    )
    assert parse_ast(str(p)).statements[-1] == p.node


def test_build_spec_checks_and_lowers_like_text():
    x, y = _groups()
    p = ivspec.Property("p", x[0].within(1, 1), y[0] < [y[1:12]])
    q = ivspec.Property("q", x[1] <= 0.5, ivspec.argmax != y[2])
    spec = ivspec.build_spec(p, q)
    assert [prop.name for prop in spec.properties] == ["p", "q"]
    text_problems = ivspec.load_problems(str(spec))
    built = ivspec.load_problems([p, q])
    assert [a.equivalent(b) for a, b in zip(built, text_problems, strict=True)] == [True, True]
    assert ivspec.load_problems(p)[0].action == 0
    assert built[1].cases[0].holds(np.eye(12)[2][None]).tolist() == [False]


def test_scaled_groups_and_scalars():
    j = ivspec.inputs("joint", 2, domain=(-120, 120), scale=(0, 1))
    s = ivspec.inputs("speed", domain=(0, 3))
    q = ivspec.outputs("q", 3)
    p = ivspec.Property("p", j[0].within(120, 120) & (s <= 1), q[0] < [q.without(q[0])])
    assert str(p).splitlines()[0] == "inputs joint[2] in [-120, 120] -> [0, 1], speed in [0, 3]"
    (problem,) = ivspec.load_problems(p)
    np.testing.assert_allclose(problem.cases[0].lo, [[1, 0, 0]])
    np.testing.assert_allclose(problem.cases[0].hi, [[1, 1, 1]])


def test_builder_refuses_misuse():
    x, y = _groups()
    with pytest.raises(TypeError, match="truth value"):
        bool(x[0] < 1)
    with pytest.raises(IndexError):
        x[9]
    with pytest.raises(ValueError, match="not a valid ivspec name"):
        ivspec.inputs("in", 2)
    with pytest.raises(TypeError, match="condition"):
        ivspec.Property("p", x[0], y[0] < y[1])
    spec_error = ivspec.SpecError
    with pytest.raises(spec_error, match="outputs cannot appear in the precondition"):
        ivspec.build_spec(ivspec.Property("p", y[0] > 1, y[0] < y[1]))
