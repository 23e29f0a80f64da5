"""Lowering semantics, checked numerically through Case.holds on sample outputs."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.errors import SpecError
from ivspec.lang import load_problems, lower, open_problems, open_spec, parse_spec

H = "inputs x[3] in [0, 1]\noutputs y[4]\n"


def one(post: str, pre: str = "x0 in [0, 1]", head: str = H):
    (problem,) = lower(parse_spec(head + f"property p: {pre} => {post}\n"))
    return problem


def holds(post: str, ys, **kw) -> list[bool]:
    (case,) = one(post, **kw).cases
    return case.holds(np.asarray(ys, dtype=float)).tolist()


def brute(ys, fn) -> list[bool]:
    return [bool(fn(np.asarray(y, dtype=float))) for y in ys]


SAMPLES = np.random.default_rng(0).integers(-2, 3, size=(400, 4)).astype(float)  # many ties


@pytest.mark.parametrize(("post", "truth"), [
    ("argmax == y2", lambda y: int(np.argmax(y)) == 2),
    ("argmax != y2", lambda y: int(np.argmax(y)) != 2),
    ("argmin == y1", lambda y: int(np.argmin(y)) == 1),
    ("argmax in [y0, y3]", lambda y: int(np.argmax(y)) in (0, 3)),
    ("argmax not in [y1..y2]", lambda y: int(np.argmax(y)) not in (1, 2)),
    ("argmin not in [y except y3]", lambda y: int(np.argmin(y)) == 3),
    ("argmax(y1..y3) == y2", lambda y: int(np.argmax(y[1:])) + 1 == 2),
    ("y0 < [y1..y3]", lambda y: y[0] < y[1:].max()),
    ("y0 <= [y1..y3]", lambda y: y[0] <= y[1:].max()),
    ("[y1, y2] < y0", lambda y: max(y[1], y[2]) < y[0]),
    ("[y1, y2] <= y0", lambda y: max(y[1], y[2]) <= y[0]),
    ("y2 < [y except y2]", lambda y: y[2] < np.delete(y, 2).max()),
    ("any(y0, y1) > all(y2..y3)", lambda y: max(y[0], y[1]) > max(y[2], y[3])),
    ("all(y0, y1) >= any(y2, y3)", lambda y: min(y[0], y[1]) >= min(y[2], y[3])),
    ("2*y3 - y1 + 0.5 >= 0", lambda y: 2 * y[3] - y[1] + 0.5 >= 0),
    ("2*(y0 - y1)/4 < y2 - 1", lambda y: (y[0] - y[1]) / 2 < y[2] - 1),
    ("y0 in [-1, 1]", lambda y: -1 <= y[0] <= 1),
    ("y0 not in [-1, 1]", lambda y: not -1 <= y[0] <= 1),
    ("-1 < y0 <= 1", lambda y: -1 < y[0] <= 1),
    ("not (y0 > y1 or y2 >= y3)", lambda y: not (y[0] > y[1] or y[2] >= y[3])),
    ("y0 > y1 and not argmax == y3", lambda y: y[0] > y[1] and int(np.argmax(y)) != 3),
    ("y0..y1 in [0, 2]", lambda y: 0 <= y[0] <= 2 and 0 <= y[1] <= 2),
])  # fmt: skip
def test_postconditions_match_their_meaning(post, truth):
    assert holds(post, SAMPLES) == brute(SAMPLES, truth)


def test_argmax_ties_go_to_the_lowest_index():
    ys = [[1, 3, 3, 0], [3, 3, 3, 3], [0, 1, 2, 2]]
    assert holds("argmax == y1", ys) == [True, False, False]
    assert holds("argmax == y2", ys) == [False, False, True]
    assert holds("argmin == y0", ys) == [False, True, True]


def test_list_forms_keep_strictness():
    p = one("y0 < [y1..y3]")
    assert p.cases[0].strict.all()
    p = one("[y1..y3] <= y0")
    assert not p.cases[0].strict.any()
    assert holds("y0 < [y1..y3]", [[1, 1, 1, 1]]) == [False]
    assert holds("y0 <= [y1..y3]", [[1, 1, 1, 1]]) == [True]


def test_action_is_found_in_the_usual_spellings():
    for post, k in [("y1 < [y except y1]", 1), ("y2 < any(y0, y1, y3)", 2),
                    ("argmax != y3", 3), ("argmax not in [y0]", 0),
                    ("y0 < [y1..y3]", 0)]:  # fmt: skip
        assert one(post).action == k, post
    for post in ["y1 < [y0, y2]", "y0 > y1", "argmax == y1", "[y1..y3] < y0", "y0 <= [y1..y3]",
                 "argmax(y0..y2) != y1"]:  # fmt: skip
        assert one(post).action is None, post


def test_unmentioned_inputs_take_their_domain_and_scaling_applies():
    head = ("inputs joint[2] in [-120, 120] -> [0, 1], t in [2, 4]\n"
            "outputs q[2] in [0, 10] -> [0, 1]\n")  # fmt: skip
    p = one("q0 > 5", pre="joint0 in [120, 120] or joint1 <= -60", head=head)
    (case,) = p.cases
    np.testing.assert_allclose(case.lo, [[1, 0, 2], [0, 0, 2]])
    np.testing.assert_allclose(case.hi, [[1, 1, 4], [1, 0.25, 4]])
    np.testing.assert_allclose(p.input_scale, [1 / 240, 1 / 240, 1])
    np.testing.assert_allclose(p.input_offset, [0.5, 0.5, 0])
    np.testing.assert_allclose(p.raw_inputs(case.lo[0]), [120, -120, 2])
    # q0 > 5 raw is q0_net > 0.5
    assert case.holds(np.array([[0.51, 0], [0.49, 0]])).tolist() == [True, False]
    assert p.input_names == ("joint0", "joint1", "t")


def test_clipping_and_dropping_warn():
    spec = parse_spec(H + "property p: x0 in [0.5, 3] or x0 in [2, 3] => y0 > y1\n")
    assert [w.code for w in spec.warnings] == ["W301", "W302"]
    (p,) = lower(spec)
    np.testing.assert_allclose(p.cases[0].lo[:, 0], [0.5])
    np.testing.assert_allclose(p.cases[0].hi[:, 0], [1.0])


def test_not_in_precondition_is_the_closed_complement():
    p = one("y0 > y1", pre="x0 not in [0.25, 0.75]")
    lo, hi = p.cases[0].lo[:, 0].tolist(), p.cases[0].hi[:, 0].tolist()
    assert sorted(zip(lo, hi, strict=True)) == [(0.0, 0.25), (0.75, 1.0)]


def test_families_expand_in_order_with_templates():
    spec = parse_spec("inputs x[3] in [0, 1]\noutputs y[6]\nfor j in 0..2:\n"
                      "    property t_{j} \"joint {j} -> action {2*j+1}\":\n"
                      "        x[j] in [1, 1] => y{2j+1} < [y except y{2*j + 1}]\n")  # fmt: skip
    problems = lower(spec)
    assert [p.name for p in problems] == ["t_0", "t_1", "t_2"]
    assert [p.doc for p in problems] == [f"joint {j} -> action {2 * j + 1}" for j in range(3)]
    assert [p.action for p in problems] == [1, 3, 5]
    for j, p in enumerate(problems):
        assert p.cases[0].lo[0, j] == 1.0
        ys = np.eye(6)[2 * j + 1][None] * 5
        assert p.cases[0].holds(ys).tolist() == [False]
        assert p.cases[0].holds(np.ones((1, 6))).tolist() == [False]
        assert p.cases[0].holds(np.arange(6.0)[None] if j < 2 else -np.arange(6.0)[None]) == [True]


def test_except_removes_elements():
    p = one("y0 < [y except y0, y2]")
    assert p.cases[0].coeffs.shape[0] == 2
    assert holds("y0 < [y except y0, y2]", [[1, 0, 5, 0], [1, 0, 5, 2]]) == [False, True]


def test_unbounded_and_sizes():
    with pytest.raises(SpecError, match="x1 is unbounded in property 'p'"):
        parse_spec("inputs x[2]\noutputs y[2]\nproperty p: x0 in [0, 1] => y0 > y1\n")
    spec = parse_spec(H)
    assert lower(spec) == [] and lower(spec, 3, 4) == []


def test_text_a_file_and_a_spec_lower_alike(tmp_path):
    text = H + "property p: x0 in [0, 1] => y0 > y1\n"
    path = tmp_path / "p.ivs"
    path.write_text(text, encoding="utf-8")
    spec = open_spec(path)
    loaded = [
        load_problems(text, 3, 4),
        load_problems(spec, 3, 4),
        open_problems(path, 3, 4),
        open_problems(str(path), 3, 4),
    ]
    keys = [[q.key() for q in problems] for problems in loaded]
    assert all(k == keys[0] for k in keys)
    with pytest.raises(SpecError, match="E311|network has 5"):
        load_problems(text, 5, 4)
    for text_only in (parse_spec, load_problems):  # a path goes to open_spec / open_problems
        with pytest.raises(TypeError, match="open_"):
            text_only(path)


def test_load_problems_hands_vnnlib_to_its_parser(tmp_path, monkeypatch):
    import sys
    import types

    seen = {}
    fake = types.ModuleType("ivspec.lang.vnnlib")

    def parse_vnnlib(text, path, n_inputs, n_outputs, *, head=None):
        seen.update(text=text, path=path, n=(n_inputs, n_outputs), head=head)
        return ["problem"]

    fake.parse_vnnlib = parse_vnnlib
    monkeypatch.setitem(sys.modules, "ivspec.lang.vnnlib", fake)
    path = tmp_path / "p.vnnlib"
    path.write_text("(declare-const X_0 Real)\n", encoding="utf-8")
    assert open_problems(path, 5, 2) == ["problem"]
    text = "(declare-const X_0 Real)\n"
    assert seen == {"text": text, "path": str(path), "n": (5, 2), "head": None}
    assert open_problems(path, 5, 2, head="Softmax") == ["problem"]
    assert seen["head"] == "Softmax"
