"""Lowering for a network with a Softmax/LogSoftmax head (``head=``): an atom the head
does not decide is M008 at the comparison that writes it, every place reported at once;
the check keeps where each atom is written through ``not``, lists and families."""

from __future__ import annotations

import pytest

from ivspec.errors import ModelError
from ivspec.lang import load_problems, lower, parse_spec

HEADER = "inputs x[2] in [0, 1]\noutputs y[3]\n"


def _refused(body: str, head: str = "Softmax", header: str = HEADER) -> list:
    with pytest.raises(ModelError) as info:
        lower(parse_spec(header + body, "h.ivs"), 2, 3, head)
    assert all(d.code == "M008" and head in d.message for d in info.value.diagnostics)
    assert info.value.sources == {"h.ivs": header + body}
    return [(d.span.line, d.span.column, d.span.end_column) for d in info.value.diagnostics]


def test_decisions_and_comparisons_lower_as_without_a_head():
    body = (
        "property a: x0 in [0, 1] => argmax != y2\n"
        "property b: x0 in [0, 1] => y0 < [y1, y2] and not (y1 >= y2)\n"
        "property c: x0 in [0, 1] => 2 * (y1 - y0) > 0 or argmin in [y0, y1]\n"
    )
    spec = parse_spec(HEADER + body)
    with_head = lower(spec, 2, 3, "LogSoftmax")
    assert [p.key() for p in with_head] == [p.key() for p in lower(spec, 2, 3)]


def test_each_offending_comparison_is_pointed_at():
    body = (
        "property a: x0 in [0, 1] => y0 < y1 or y0 >= 0.9\n"  # 3:40-48
        "property b: x0 in [0, 1] => y2 in [0.2, 0.8]\n"  # 4:29-44
    )
    assert _refused(body) == [(3, 40, 48), (4, 29, 44)]


def test_a_negated_atom_is_pointed_at_where_it_is_written():
    body = "property a: x0 in [0, 1] => not (y1 < y2 and y0 + y1 < 1)\n"
    assert _refused(body, "LogSoftmax") == [(3, 46, 56)]


def test_a_family_reports_its_comparison_once():
    body = "for j in 0..2:\n    property p{j}: x0 in [0, 1] => y{j} > 0.5\n"
    with pytest.raises(ModelError) as info:
        lower(parse_spec(HEADER + body, "h.ivs"), 2, 3, "Softmax")
    (diag,) = info.value.diagnostics
    assert (diag.span.line, diag.span.column) == (4, 36) and "'p0'" in diag.message


def test_outputs_scaled_differently_refuse_a_decision():
    header = "inputs x[2] in [0, 1]\noutputs y[2] in [0, 1] -> [0, 2], z\n"
    assert _refused("property a: x0 in [0, 1] => argmax != z\n", header=header) == [(3, 29, 39)]
    same = "inputs x[2] in [0, 1]\noutputs y[3] in [0, 1] -> [0, 2]\n"  # scaled alike: fine
    lower(parse_spec(same + "property a: x0 in [0, 1] => argmax != y2\n"), 2, 3, "Softmax")


def test_builder_properties_are_refused_too():
    import ivspec

    x, y = ivspec.inputs("x", 2, domain=(0, 1)), ivspec.outputs("y", 3)
    fine = ivspec.Property("fine", x[0].within(0, 1), y[0] < y[1])
    sure = ivspec.Property("sure", x[0].within(0, 1), y[0] >= 0.9)
    assert len(load_problems([fine], 2, 3, head="Softmax")) == 1
    with pytest.raises(ModelError) as info:
        load_problems([fine, sure], 2, 3, head="Softmax")
    (diag,) = info.value.diagnostics
    assert diag.span.file == "<builder>" and "'sure'" in diag.message


def test_no_head_no_check():
    lower(parse_spec(HEADER + "property a: x0 in [0, 1] => y0 >= 0.9\n"), 2, 3)
