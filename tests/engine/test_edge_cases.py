"""Engine edge cases: volumes of mixed pinned/free regions, inf outputs, options, argmax lists."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ivspec.engine.falsify import exact_holds
from ivspec.engine.options import CheckOptions
from ivspec.engine.verify import box_weights
from ivspec.problem import AtomRef, Case, Problem


def _problem(cases: list[Case]) -> Problem:
    return Problem(
        name="p",
        cases=tuple(cases),
        input_names=("x", "z"),
        output_names=("a", "b"),
        input_scale=np.ones(2),
        input_offset=np.zeros(2),
        output_scale=np.ones(2),
        output_offset=np.zeros(2),
    )


def _case(lo, hi) -> Case:
    return Case(
        lo=lo, hi=hi, coeffs=[[1.0, -1.0]], consts=[0.0], strict=[False], formula=AtomRef(0)
    )


def test_a_box_pinned_where_another_is_free_weighs_nothing():
    pinned_slice = _case([[0.5, 0.0]], [[0.5, 1.0]])
    full_box = _case([[-1.0, 0.0]], [[-0.1, 1.0]])
    weights = box_weights(_problem([pinned_slice, full_box]))
    assert weights[0].tolist() == [0.0]
    assert weights[1].tolist() == [1.0]


def test_boxes_of_one_free_dimension_weigh_by_length():
    weights = box_weights(_problem([_case([[0.0, 0.0], [0.0, 0.0]], [[0.0, 3.0], [0.0, 1.0]])]))
    assert weights[0].tolist() == [0.75, 0.25]


def test_a_problem_of_points_weighs_them_equally():
    weights = box_weights(_problem([_case([[0.1, 0.2], [0.3, 0.4]], [[0.1, 0.2], [0.3, 0.4]])]))
    assert weights[0].tolist() == [0.5, 0.5]


@pytest.mark.parametrize("bad", [math.inf, -math.inf, math.nan])
def test_a_non_finite_output_is_never_a_counterexample(bad):
    coeffs, consts, strict = np.array([[1.0, -1.0]]), np.array([0.0]), np.array([True])
    assert exact_holds(AtomRef(0), coeffs, consts, strict, np.array([bad, 1.0])) is True
    # An output the atom does not use may be anything.
    coeffs = np.array([[0.0, -1.0]])
    assert exact_holds(AtomRef(0), coeffs, consts, strict, np.array([bad, 1.0])) is False


@pytest.mark.parametrize(
    "field", [{"seed": -1}, {"timeout": math.nan}, {"timeout": 0.0}, {"jobs": 0}]
)
def test_invalid_options_are_refused(field):
    with pytest.raises(ValueError):
        CheckOptions(**field)


def test_argmax_in_a_list_is_decided_across_boundaries_inside_the_list():
    """`argmax in [y0, y1]` holds where y2 is never the largest, even though the boundary
    between y0 and y1 crosses the region; `argmax in [all]` holds trivially."""
    import ivspec
    from ivspec.engine.result import Verdict
    from ivspec.network import random_mlp

    net = random_mlp([2, 8, 3], seed=1)  # y2 is never the largest on [0, 1]^2 (by ~0.09)
    spec = (
        "inputs x[2] in [0, 1]\noutputs y[3]\n"
        "property some: x0 in [0, 1] => argmax in [y0, y1]\n"
        "property all_of_them: x0 in [0, 1] => argmax in [y0..y2]\n"
        "property none_of_them: x0 in [0, 1] => argmax not in [y0..y2]\n"
    )
    report = ivspec.check(net, ivspec.parse_spec(spec), timeout=20)
    verdicts = [r.verdict for r in report.properties]
    assert verdicts == [Verdict.VERIFIED, Verdict.VERIFIED, Verdict.VIOLATED]
    x = np.random.default_rng(0).random((20000, 2)).astype(np.float32)
    assert not np.any(net.run_onnx(x).argmax(axis=1) == 2)
