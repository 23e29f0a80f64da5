"""A domain written after several groups belongs to each of them that has none of its own."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.errors import SpecError
from ivspec.lang import lower, parse_spec
from ivspec.lang.format import format_spec
from ivspec.lang.parser import parse_ast

PROP = "property p: x0 in [0, 1] => left < 500\n"


def _scales(spec, kind):
    groups = spec.inputs if kind == "inputs" else spec.outputs
    return {g.name: (g.domains, g.scales) for g in groups}


def test_a_trailing_domain_and_scaling_cover_every_bare_name_before_it():
    spec = parse_spec("inputs x[1] in [0, 1]\noutputs left, stay, right in [0, 1000] -> [0, 1]\n"
                      + PROP)  # fmt: skip
    got = _scales(spec, "outputs")
    assert got["left"] == got["stay"] == got["right"] == (((0.0, 1000.0),), ((0.001, 0.0),))
    # so `left < 500` is checked in network units as left < 0.5, not left < 500
    (case,) = lower(spec)[0].cases
    assert case.coeffs[0, 0] < 0 and np.allclose(case.coeffs[0, 1:], 0)
    assert np.isclose(case.consts[0] / -case.coeffs[0, 0], 0.5)


def test_the_same_rule_holds_for_inputs_and_sized_groups():
    spec = parse_spec("inputs a, b[2], c in [-120, 120] -> [0, 1]\noutputs left, right\n"
                      "property p: a in [0, 120] => left < right\n")  # fmt: skip
    doms = _scales(spec, "inputs")
    assert doms["a"][0] == ((-120.0, 120.0),)
    assert doms["b"][0] == ((-120.0, 120.0),) * 2
    assert doms["a"][1] == doms["c"][1] == ((1 / 240, 0.5),)
    (case,) = lower(spec)[0].cases
    assert np.allclose(case.lo, [0.5, 0, 0, 0]) and np.allclose(case.hi, [1, 1, 1, 1])


def test_a_group_with_its_own_domain_ends_the_run():
    spec = parse_spec("inputs a, b in [0, 1], c, d in [2, 3], e\noutputs y\n"
                      "property p: e in [0, 1] => y > 0\n")  # fmt: skip
    doms = {g.name: g.domains for g in spec.inputs}
    assert doms == {"a": ((0.0, 1.0),), "b": ((0.0, 1.0),), "c": ((2.0, 3.0),),
                    "d": ((2.0, 3.0),), "e": None}  # fmt: skip


def test_a_group_after_the_domain_gets_none():
    with pytest.raises(SpecError) as info:
        parse_spec("inputs a in [0, 1], b\noutputs y\nproperty p: a in [0, 1] => y > 0\n")
    assert [d.code for d in info.value.diagnostics] == ["E309"]  # b is unbounded


def test_a_scaling_without_a_domain_is_still_an_error():
    with pytest.raises(SpecError) as info:
        parse_spec("inputs a -> [0, 1], b in [0, 1]\noutputs y\n")
    assert info.value.diagnostics[0].code == "E315"


def test_per_element_intervals_must_fit_every_group_they_cover():
    with pytest.raises(SpecError) as info:
        parse_spec("inputs a[3], b[2] in [[0, 1], [0, 2]]\noutputs y\n")
    d = info.value.diagnostics[0]
    assert d.code == "E303" and "expected 3 intervals" in d.message


@pytest.mark.parametrize(("source", "canonical"), [
    ("outputs left, stay, right in [0, 1000] -> [0, 1]",
     "outputs left, stay, right in [0, 1000] -> [0, 1]"),
    ("inputs a in [0, 1], b in [0, 1]", "inputs a, b in [0, 1]"),
    ("inputs a in [0, 1], b in [0, 2]", "inputs a in [0, 1], b in [0, 2]"),
    ("inputs a in [0, 1], b", "inputs a in [0, 1], b"),
    ("inputs a, b[2] in D, c", "inputs a, b[2] in D, c"),
    ("inputs a in D -> [0, 1], b in D", "inputs a in D -> [0, 1], b in D"),
])  # fmt: skip
def test_fmt_writes_a_shared_domain_once_and_reads_back_the_same(source, canonical):
    tree = parse_ast(source + "\n")
    text = format_spec(tree)
    assert text == canonical + "\n"
    assert parse_ast(text) == tree
