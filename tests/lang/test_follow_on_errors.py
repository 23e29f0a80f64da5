"""One error, one diagnostic: a failed let is not also called cyclic, a failed declaration
has no follow-on errors; overflowing numbers are errors; a misplaced number gets the hint
for lists."""

from __future__ import annotations

import pytest

from tests.lang.helpers import spec_errors

H = "inputs x[3] in [0, 1]\noutputs y[3]\n"


def codes(text: str) -> list[str]:
    return [d.code for d in spec_errors(text).diagnostics]


# ---- a failed let is not called cyclic ----------------------------------------------


@pytest.mark.parametrize(("let", "code"), [("[1, 0]", "E301"), ("1 / (2 - 2)", "E308")])
def test_a_failed_let_reports_only_its_error(let, code):
    text = H + f"let k = {let}\nproperty p: x0 <= k => y0 < y1\nproperty q: x1 <= k => y0 < y1\n"
    assert codes(text) == [code]


def test_a_real_cycle_is_still_reported():
    text = H + "let a = b + 1\nlet b = a\nproperty p: x0 <= a => y0 < y1\n"
    assert codes(text) == ["E318"]


# ---- follow-on errors, overflow, help text -----------------------------------------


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
