"""Regressions for the bugs the acceptance corpus (tests/corpus) found."""

from __future__ import annotations

import time

import numpy as np
import pytest

from ivspec.cli import ExitCode, main
from ivspec.lang import lower, parse_spec
from ivspec.lang.check import MAX_ELEMENTS, MAX_INSTANCES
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


# ---- 1. a list may hold the compared output: constant atoms fold -------------------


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


@pytest.mark.parametrize("post", ["y1 < [y0..y2]", "y1 < [y]", "y1 < any(y0, y1, y2)",
                                  "y1 < [y0, y2]"])
def test_action_is_set_when_the_list_includes_the_output(post):
    (problem,) = problems(H + f"property p: x0 in [0, 1] => {post}\n")
    assert problem.action == 1


def test_action_needs_every_other_output():
    (problem,) = problems(H + "property p: x0 in [0, 1] => y1 < [y1, y2]\n")
    assert problem.action is None


# ---- 2. limits on sizes and families -----------------------------------------------


def test_a_huge_group_is_a_diagnostic(tmp_path, capsys):
    path = tmp_path / "huge.ivs"
    path.write_text("inputs x[99999999999] in [0, 1]\noutputs y[2]\n"
                    "property p: x0 <= 0.5 => y0 < y1\n", encoding="utf-8")  # fmt: skip
    assert main(["lint", str(path)]) == ExitCode.BAD_INPUT
    err = capsys.readouterr().err
    assert "E321" in err and "Traceback" not in err
    assert "unknown" not in err  # no follow-on for x0


def test_the_element_limit_counts_all_groups():
    half = MAX_ELEMENTS // 2 + 1
    text = f"inputs a[{half}] in [0, 1], b[{half}] in [0, 1]\noutputs y[2]\n"
    text += "property p: a0 <= 1 => y0 < y1\n"
    assert codes(text) == ["E321"]


def test_a_huge_family_does_not_hang():
    start = time.perf_counter()
    text = H + "for j in 0..99999999:\n    property p{j}: x0 <= 0.5 => y0 < y1\n"
    assert codes(text) == ["E321"]
    # Expanding 10^8 instances would take hours; stopping at the limit takes a second.
    # The bound is generous so that a loaded machine cannot make it flaky.
    assert time.perf_counter() - start < 120


def test_the_family_limit_counts_nested_families():
    assert MAX_INSTANCES == 100_000
    body = "        property p{i}_{j}: x0 <= 0.5 => y0 < y1\n"
    text = H + "for i in 0..99999:\n    for j in 0..1:\n" + body
    assert codes(text) == ["E321"]


# ---- 3. a failed let is not called cyclic ------------------------------------------


@pytest.mark.parametrize(("let", "code"), [("[1, 0]", "E301"), ("1 / (2 - 2)", "E308")])
def test_a_failed_let_reports_only_its_error(let, code):
    text = H + f"let k = {let}\nproperty p: x0 <= k => y0 < y1\nproperty q: x1 <= k => y0 < y1\n"
    assert codes(text) == [code]


def test_a_real_cycle_is_still_reported():
    text = H + "let a = b + 1\nlet b = a\nproperty p: x0 <= a => y0 < y1\n"
    assert codes(text) == ["E318"]


# ---- 4. follow-on errors, overflow, help text --------------------------------------


@pytest.mark.parametrize(
    ("head", "code"),
    [
        ("inputs x[2] in [0.5, -0.5]\noutputs y[2]\n", "E301"),
        ("inputs x[2] in [0, 1]\noutputs y[2]\nlet y = 2\n", "E202"),
        ("inputs x[2.5] in [0, 1]\noutputs y[2]\n", "E312"),
    ],
)
def test_a_failed_declaration_has_no_follow_on(head, code):
    assert codes(head + "property p: x0 <= 0.2 => y0 < y1\n") == [code]


@pytest.mark.parametrize("text", ["x0 <= 1e999", "x0 <= 1e308 * 10", "x0 <= -1e999"])
def test_overflowing_numbers_are_errors(text):
    assert codes(H + f"property p: {text} => y0 < y1\n") == ["E322"]


def test_an_overflowing_let_and_coefficient_are_errors():
    assert codes(H + "let a = 1e308 * 10\nproperty p: x0 <= a => y0 < y1\n") == ["E322"]
    assert codes(H + "property p: x0 <= 1 => 1e308 * 10 * y0 < y1\n") == ["E322"]


def test_a_number_in_a_list_gets_a_list_hint():
    (d,) = spec_errors(H + "property p: x0 <= 1 => y0 < [y1, 3]\n").diagnostics
    assert d.code == "E302" and "interval" not in d.help and "[y1, y2]" in d.help
