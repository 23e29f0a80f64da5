"""Limits on sizes and families: a huge group, the element limit over all groups, a huge or
nested family are one diagnostic (E321), quickly, never a hang or a traceback."""

from __future__ import annotations

import time

from ivspec.cli import ExitCode, main
from ivspec.lang.check import MAX_ELEMENTS, MAX_INSTANCES
from tests.lang.helpers import spec_errors

H = "inputs x[3] in [0, 1]\noutputs y[3]\n"


def codes(text: str) -> list[str]:
    return [d.code for d in spec_errors(text).diagnostics]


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
