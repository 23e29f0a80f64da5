"""Limits that multiply (families times boxes) and numbers past the float range stay clean."""

from __future__ import annotations

import pytest

from ivspec.errors import SpecError
from ivspec.lang import parse_spec
from ivspec.lang.check import MAX_FILE_BOXES

H = "inputs x[3] in [0, 1]\noutputs y[2]\n"


def _codes(text: str) -> list[str]:
    with pytest.raises(SpecError) as info:
        parse_spec(text)
    return [d.code for d in info.value.diagnostics]


def test_families_times_boxes_stop_at_the_file_limit():
    clause = "(x0 <= 0.1 or x0 >= 0.2)"  # 12 clauses: 4,096 boxes a property
    text = H + "for j in 0..999:\n  property p_{j}: " + " and ".join([clause] * 12) + \
        " => y0 < y1\n"  # fmt: skip
    codes = _codes(text)
    assert [c for c in codes if c.startswith("E")] == ["E321"]
    assert 1000 * 4096 > MAX_FILE_BOXES


def test_many_empty_boxes_make_one_warning_a_property():
    text = H + "property p: " + " and ".join(["(x0 <= 0.1 or x0 >= 0.2)"] * 6) + " => y0 < y1\n"
    spec = parse_spec(text)
    (w,) = [d for d in spec.warnings if d.code == "W302"]
    assert w.message == "62 boxes of property 'p' are empty and are dropped"


@pytest.mark.parametrize("post", [
    "y0 < " + "9" * 400,  # an integer literal past the float range
    "y0 < " + "9" * 400 + ".5",
])  # fmt: skip
def test_numbers_past_the_float_range_are_e322(post):
    assert _codes(H + f"property p: x0 in [0, 1] => {post}\n") == ["E322"]


def test_an_element_name_with_a_huge_index_is_e203():
    with pytest.raises(SpecError) as info:
        parse_spec(H + "property p: x0 in [0, 1] => y" + "9" * 400 + " > 0\n")
    (d,) = info.value.diagnostics
    assert d.code == "E203" and "9.99999e+399" in d.message


def test_the_box_budget_grows_with_the_file_so_checking_stays_linear():
    from ivspec.lang.check import check
    from ivspec.lang.parser import parse_ast

    clause = "(x0 <= 0.1 or x0 >= 0.2)"
    text = H + "for j in 0..99:\n  property p_{j}: " + " and ".join([clause] * 12) + \
        " => y0 < y1\n"  # fmt: skip  # 409,600 boxes from 400 bytes
    with pytest.raises(SpecError):
        check(parse_ast(text), text)
    padded = text + "#" * 1_000_000  # a file of 1 MB may make 250,000 more boxes
    assert len(check(parse_ast(padded), padded).properties) == 100
