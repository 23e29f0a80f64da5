"""Strict and non-float bounds in VNN-LIB, through ``ivspec check`` and its VNN-COMP file.

A counterexample must satisfy every input constraint as written; a region empty in the
reals (strictness included) is proven. The model is y = x in float32 (onnxruntime).
"""

from __future__ import annotations

import re
from fractions import Fraction

import numpy as np
import pytest

from ivspec.cli import main
from tests.network.graphs import model_bytes, node

HEAD = "(declare-const X_0 Real)\n(declare-const Y_0 Real)\n"
QUICK = ("--timeout", "5", "--max-depth", "8")
NEXT = float(np.nextafter(np.float32(0.5), np.float32(1)))  # the float32 after 0.5


@pytest.fixture
def identity(tmp_path):
    path = tmp_path / "id.onnx"
    path.write_bytes(
        model_bytes([node("MatMul", ["x", "W"], ["y"])], {"W": np.array([[1.0]])}, [1, 1], [1, 1])
    )
    return path


def check(tmp_path, model, body: str, *flags: str) -> tuple[int, str]:
    """Exit code and VNN-COMP result of ``ivspec check`` on HEAD + body."""
    spec, out = tmp_path / "p.vnnlib", tmp_path / "result.txt"
    spec.write_text(HEAD + body)
    code = main(["check", str(model), str(spec), "--quiet", "--vnncomp", str(out), *flags])
    return int(code), out.read_text()


def sat_input(result: str) -> Fraction:
    """X_0 of a ``sat`` result, read exactly as the decimal it is written as."""
    assert result.startswith("sat\n")
    return Fraction(re.search(r"\(X_0 (\S+)\)", result).group(1))


def test_strict_bounds_that_meet_are_an_empty_region(tmp_path, identity):
    code, result = check(
        tmp_path, identity, "(assert (< X_0 0.5))\n(assert (> X_0 0.5))\n(assert (>= Y_0 0.5))\n"
    )
    assert (code, result) == (0, "unsat\n")


@pytest.mark.parametrize(
    "box",
    [
        "(<= X_0 0.5) (> X_0 0.5)",
        "(< X_0 0.5) (>= X_0 0.5)",
        "(>= X_0 0.75) (<= X_0 0.25)",
        "(= X_0 0.5) (> X_0 0.5)",
    ],
)
def test_an_empty_box_is_proven_whatever_the_output_says(tmp_path, identity, box):
    code, result = check(tmp_path, identity, f"(assert (and {box}))\n(assert true)\n")
    assert (code, result) == (0, "unsat\n")


def test_a_box_empty_only_through_strictness_among_several(tmp_path, identity):
    body = """(assert (or
  (and (> X_0 0.5) (< X_0 0.5))
  (and (>= X_0 0) (<= X_0 0.25))
  (and (>= X_0 0.5) (< X_0 0.5))))
(assert (>= Y_0 0.5))
"""
    assert check(tmp_path, identity, body) == (0, "unsat\n")


def test_a_counterexample_strictly_inside(tmp_path, identity):
    # every float32 in (0.5, 0.5000002) is unsafe (y = x > 0.5); the bound 0.5 is not
    code, result = check(
        tmp_path,
        identity,
        "(assert (> X_0 0.5))\n(assert (< X_0 0.5000002))\n(assert (> Y_0 0.5))\n",
    )
    assert code == 1
    x = sat_input(result)
    assert Fraction(1, 2) < x < Fraction("0.5000002")
    assert float(x) in (
        NEXT,
        float(np.nextafter(np.float32(NEXT), np.float32(1))),
        float(np.nextafter(np.nextafter(np.float32(NEXT), np.float32(1)), np.float32(1))),
    )


def test_no_float32_strictly_inside_gives_no_counterexample(tmp_path, identity):
    # (0.5, 0.50000005) holds float64 values but no float32: neither 0.5 nor the next
    # float32 may stand for its points
    code, result = check(
        tmp_path,
        identity,
        "(assert (> X_0 0.5))\n(assert (< X_0 0.50000005))\n(assert (>= Y_0 0.5))\n",
        *QUICK,
    )
    assert code != 1 and not result.startswith("sat")


def test_a_lower_bound_just_above_a_float32_excludes_it(tmp_path, identity):
    # 0.5000000000000000001 rounds to 0.5 in float64, but 0.5 does not satisfy >= it
    code, result = check(
        tmp_path,
        identity,
        "(assert (>= X_0 0.5000000000000000001))\n(assert (<= X_0 0.75))\n(assert (<= Y_0 0.5))\n",
        *QUICK,
    )
    assert code != 1 and not result.startswith("sat")


def test_a_non_float32_lower_bound_holds_of_the_counterexample(tmp_path, identity):
    # float32(0.7) < 0.7: the counterexample is the float32 above it, and satisfies >= 0.7
    code, result = check(
        tmp_path,
        identity,
        "(assert (>= X_0 0.7))\n(assert (<= X_0 0.8))\n(assert (<= Y_0 0.7000001))\n",
    )
    assert code == 1
    x = sat_input(result)
    assert Fraction(7, 10) <= x <= Fraction("0.7000001")
    assert float(np.float32(0.7)) < 0.7 and float(x) == float(
        np.nextafter(np.float32(0.7), np.float32(1))
    )


def test_a_pin_the_model_cannot_hold_is_fed_its_nearest_value(tmp_path, identity):
    # the documented pin rule: X_0 = 0.1 is fed as float32(0.1) > 0.1
    code, result = check(tmp_path, identity, "(assert (= X_0 0.1))\n(assert (> Y_0 0.1))\n")
    assert code == 1 and float(sat_input(result)) == float(np.float32(0.1))


def test_a_strict_lower_bound_is_never_the_counterexample(tmp_path, identity):
    # only X_0 = 0.25 would be unsafe, and (> X_0 0.25) excludes it
    code, result = check(
        tmp_path,
        identity,
        "(assert (> X_0 0.25))\n(assert (<= X_0 0.75))\n(assert (<= Y_0 0.25))\n",
        *QUICK,
    )
    assert code != 1 and not result.startswith("sat")


def test_a_formula_nested_to_the_depth_limit_is_checked(tmp_path, identity):
    from ivspec.lang.vnnlib import MAX_DEPTH

    depth = MAX_DEPTH - 2  # (assert ...) and the innermost comparison take two levels
    chain = "".join(f"({'and' if k % 2 else 'or'} (<= Y_0 {-k - 1}) " for k in range(depth))
    body = (
        f"(assert (>= X_0 0))\n(assert (<= X_0 1))\n(assert {chain}(<= Y_0 -200)"
        + ")" * depth
        + ")\n"
    )
    assert check(tmp_path, identity, body) == (0, "unsat\n")
