"""Counterexample search and confirmation on onnxruntime (engine/falsify.py)."""

from __future__ import annotations

from decimal import Decimal, getcontext

import numpy as np
import pytest

from ivspec.engine.falsify import (
    Falsifier,
    admissible,
    exact_holds,
    forward_masks,
    input_gradient,
    to_precision,
)
from ivspec.network import random_mlp
from ivspec.problem import And, AtomRef, Case, Or, Problem


def _problem(net, lo, hi, coeffs, consts, strict, formula, name="p"):
    n, m = net.n_inputs, net.n_outputs
    case = Case(
        np.atleast_2d(lo), np.atleast_2d(hi), np.atleast_2d(coeffs), consts, strict, formula
    )
    return Problem(
        name,
        (case,),
        tuple(f"x{i}" for i in range(n)),
        tuple(f"y{j}" for j in range(m)),
        np.full(n, 2.0),
        np.full(n, 1.0),
        np.ones(m),
        np.zeros(m),
    )


def test_to_precision_lands_inside_the_box():
    rng = np.random.default_rng(0)
    lo = rng.random((200, 3))
    hi = lo + rng.random((200, 3)) * 1e-3
    x = lo + rng.random(lo.shape) * (hi - lo)
    q, ok = to_precision(x, lo, hi, np.float32)
    assert ok.all()
    assert np.array_equal(q.astype(np.float32).astype(np.float64), q)
    assert np.all(q >= lo) and np.all(q <= hi)


def test_intervals_without_a_float32_take_the_value_onnxruntime_is_fed():
    lo = np.array([[1.0 + 2**-40, 0.0]])
    hi = np.array([[1.0 + 2**-39, 1.0]])
    q, ok = to_precision(0.5 * (lo + hi), lo, hi, np.float32)
    assert ok[0] and q[0, 0] == 1.0  # every point of the interval rounds to 1.0f
    other = q.copy()
    other[0, 0] = float(np.nextafter(np.float32(1.0), np.float32(2.0)))
    assert not admissible(other, lo, hi, np.float32)[0]
    assert not admissible(np.array([[1.0, 1.5]]), lo, hi, np.float32)[0]
    q, ok = to_precision(0.5 * (lo + hi), lo, hi, np.float64)
    assert ok[0] and lo[0, 0] <= q[0, 0] <= hi[0, 0]


def test_exact_holds_agrees_with_high_precision_decimal():
    getcontext().prec = 200
    rng = np.random.default_rng(1)
    disagreements = 0
    for _ in range(300):
        y = rng.random(3)
        c = rng.normal(size=(1, 3))
        d = -float(c[0] @ y)  # value within rounding of zero: float64 is unreliable here
        pairs = zip(c[0], y, strict=True)
        exact = sum(Decimal(float(a)) * Decimal(float(b)) for a, b in pairs) + Decimal(d)
        for strict in (True, False):
            want = exact > 0 if strict else exact >= 0
            got = exact_holds(AtomRef(0), c, np.array([d]), np.array([strict]), y)
            assert got == want
            float64 = (c[0] @ y + d > 0) if strict else (c[0] @ y + d >= 0)
            disagreements += float64 != want
    assert disagreements > 0  # the cases really were beyond float64


def test_gradient_matches_finite_differences():
    net = random_mlp([4, 16, 16, 3], seed=3, dtype=np.float64)
    x = np.random.default_rng(0).random((5, 4))
    g_out = np.tile([1.0, -1.0, 0.5], (5, 1))
    _, masks = forward_masks(net, x)
    g = input_gradient(net, masks, g_out)
    h = 1e-7
    for i in range(4):
        e = np.zeros(4)
        e[i] = h
        fd = ((net.forward(x + e) - net.forward(x - e)) @ g_out[0]) / (2 * h)
        assert np.allclose(g[:, i], fd, atol=1e-5)


def test_search_finds_and_confirms_a_counterexample():
    net = random_mlp([3, 20, 20, 2], seed=5)
    lo, hi = np.zeros(3), np.ones(3)
    y = net.forward(np.random.default_rng(0).random((4000, 3)))
    threshold = float(np.quantile(y[:, 0] - y[:, 1], 0.02))  # violated on ~2% of the box
    p = _problem(net, lo, hi, [[1.0, -1.0]], [-threshold], [True], AtomRef(0))
    f = Falsifier(net, p, np.random.default_rng(0), keep=3)
    assert f.search_boxes(0, p.cases[0].lo, p.cases[0].hi, 256, 16, 10) >= 1
    for ce in f.found:
        assert np.array_equal(ce.input.astype(np.float32).astype(np.float64), ce.input)
        assert p.cases[0].contains(ce.input[None])[0]
        replay = net.run_onnx(ce.input[None])[0]
        assert np.array_equal(replay, ce.output)
        assert ce.output[0] - ce.output[1] - threshold <= 0
        assert np.allclose(ce.raw_input, (ce.input - 1.0) / 2.0)


def test_descent_finds_a_thin_violation():
    net = random_mlp([4, 24, 24, 2], seed=8)
    y = net.forward(np.random.default_rng(1).random((20000, 4)))
    worst = float((y[:, 0] - y[:, 1]).min())
    # violated only right at the minimum: random points rarely hit it
    p = _problem(
        net, np.zeros(4), np.ones(4), [[1.0, -1.0]], [-(worst - 1e-3)], [False], AtomRef(0)
    )
    f = Falsifier(net, p, np.random.default_rng(0))
    f.search_boxes(0, p.cases[0].lo, p.cases[0].hi, 64, 16, 30)
    assert f.found


def test_confirm_rejects_points_that_hold_or_lie_outside():
    net = random_mlp([2, 8, 2], seed=2)
    p = _problem(net, [0.0, 0.0], [1.0, 1.0], [[0.0, 0.0]], [1.0], [True], AtomRef(0))
    f = Falsifier(net, p, np.random.default_rng(0))
    assert f.confirm(0, np.array([[0.5, 0.5]]), np.zeros(2), np.ones(2)) == 0  # 1 > 0 holds
    q = _problem(net, [0.0, 0.0], [1.0, 1.0], [[0.0, 0.0]], [-1.0], [True], AtomRef(0))
    g = Falsifier(net, q, np.random.default_rng(0))
    # outside the case's box: nudged into the given box, which is the case's, so it counts
    assert g.confirm(0, np.array([[2.0, 0.5]]), np.zeros(2), np.ones(2)) == 1
    assert np.all(g.found[0].input <= 1.0)
    # a given box that is not inside the case's boxes does not make a counterexample
    h = Falsifier(net, q, np.random.default_rng(0))
    assert h.confirm(0, np.array([[2.0, 0.5]]), np.array([1.5, 0.0]), np.array([3.0, 1.0])) == 0


@pytest.mark.parametrize("formula", [And((AtomRef(0), AtomRef(1))), Or((AtomRef(0), AtomRef(1)))])
def test_confirmed_points_break_the_formula(formula):
    net = random_mlp([3, 12, 3], seed=11)
    y = net.forward(np.random.default_rng(2).random((5000, 3)))
    c = np.array([[1.0, -1.0, 0.0], [0.0, 1.0, -1.0]])
    med = np.median(y @ c.T, axis=0)
    p = _problem(net, np.zeros(3), np.ones(3), c, -med, [True, False], formula)
    f = Falsifier(net, p, np.random.default_rng(0), keep=5)
    f.search_boxes(0, p.cases[0].lo, p.cases[0].hi, 256, 8, 5)
    assert f.found
    for ce in f.found:
        assert not p.cases[0].holds(ce.output[None])[0]


def test_pins_only_admits_no_point_where_a_wider_interval_holds_no_float32():
    # [1 + 2^-40, 1 + 2^-39] holds no float32: as written, no model input lies in it
    lo = np.array([[1.0 + 2**-40, 0.0], [0.1, 0.0]])
    hi = np.array([[1.0 + 2**-39, 1.0], [0.1, 1.0]])
    q, ok = to_precision(0.5 * (lo + hi), lo, hi, np.float32, pins_only=True)
    assert not ok[0]
    assert not admissible(np.array([[1.0, 0.5]]), lo[:1], hi[:1], np.float32, pins_only=True)[0]
    # a pin (zero width) is still fed its nearest float32
    assert ok[1] and q[1, 0] == float(np.float32(0.1))
    # inside an interval that holds float32 values, the point stays inside either way
    lo2, hi2 = np.array([[0.7, 0.0]]), np.array([[0.8, 1.0]])
    q2, ok2 = to_precision(lo2, lo2, hi2, np.float32, pins_only=True)
    assert ok2[0] and q2[0, 0] >= 0.7 and q2[0, 0] == float(np.nextafter(np.float32(0.7), 1))


def test_a_problem_of_inputs_as_written_confirms_only_points_of_its_boxes():
    net = random_mlp([1, 4, 1], seed=0)
    lo, hi = np.array([[0.5 + 2**-30]]), np.array([[0.5 + 2**-25]])  # no float32 inside
    for as_written, found in ((False, 1), (True, 0)):
        base = _problem(net, lo, hi, [[0.0]], [0.0], [True], AtomRef(0))  # 0 > 0: never holds
        problem = Problem(
            base.name,
            base.cases,
            base.input_names,
            base.output_names,
            base.input_scale,
            base.input_offset,
            base.output_scale,
            base.output_offset,
            inputs_as_written=as_written,
        )
        falsifier = Falsifier(net, problem, np.random.default_rng(0))
        assert falsifier.confirm(0, 0.5 * (lo + hi), lo, hi) == found


def test_a_search_past_its_deadline_does_nothing():
    net = random_mlp([3, 8, 2], seed=0)
    problem = _problem(net, [0, 0, 0], [1, 1, 1], [[1.0, -1.0]], [0.0], [True], AtomRef(0))
    late = Falsifier(net, problem, np.random.default_rng(0), deadline=0.0)
    assert late.search_boxes(0, problem.cases[0].lo, problem.cases[0].hi, 512, 8, 8) == 0
    assert late.onnx_points == 0


def test_wide_inputs_get_fewer_random_points_not_gigabytes(monkeypatch):
    import ivspec.engine.falsify as falsify

    net = random_mlp([3, 8, 2], seed=0)
    problem = _problem(net, [0, 0, 0], [1, 1, 1], [[1.0, -1.0]], [-1e9], [True], AtomRef(0))
    monkeypatch.setattr(falsify, "SEARCH_VALUES", 3 * 10)  # room for 10 points of 3 inputs
    seen = []
    f = Falsifier(net, problem, np.random.default_rng(0))
    real = f.screen_and_confirm
    monkeypatch.setattr(f, "screen_and_confirm", lambda c, x, *a, **k: seen.append(len(x))
                        or real(c, x, *a, **k))  # fmt: skip
    f.search_boxes(0, problem.cases[0].lo, problem.cases[0].hi, 512, 0, 0)
    assert seen == [10]  # the centre and 9 random points, not 513


def test_boxes_near_the_float_limit_search_without_warnings():
    import warnings

    net = random_mlp([3, 8, 2], seed=0)
    big = np.finfo(np.float64).max
    problem = _problem(net, [-big] * 3, [big] * 3, [[1.0, -1.0]], [0.0], [True], AtomRef(0))
    f = Falsifier(net, problem, np.random.default_rng(0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        f.search_boxes(0, problem.cases[0].lo, problem.cases[0].hi, 64, 4, 3)
        f.confirm_false_boxes(0, problem.cases[0].lo, problem.cases[0].hi)


def test_a_case_refuses_non_finite_atoms():
    with pytest.raises(ValueError, match="finite coefficients"):
        Case(np.zeros((1, 2)), np.ones((1, 2)), [[np.inf, 0.0]], [0.0], [True], AtomRef(0))
    with pytest.raises(ValueError, match="finite coefficients"):
        Case(np.zeros((1, 2)), np.ones((1, 2)), [[1.0, 0.0]], [np.nan], [True], AtomRef(0))


def test_a_box_past_the_float32_range_still_finds_its_counterexamples():
    # points whose outputs overflow float32 come back inf from onnxruntime: they are never
    # candidates, so the search looks where the model's values are finite (here x = 0)
    net = random_mlp([3, 8, 2], seed=0)
    y = net.run_onnx(np.zeros((1, 3)))[0]
    const = -(y[0] - y[1]) - 1.0  # the atom is false at the origin
    problem = _problem(net, [-1e39] * 3, [1e39] * 3, [[1.0, -1.0]], [const], [True],
                       AtomRef(0))  # fmt: skip
    f = Falsifier(net, problem, np.random.default_rng(0))
    assert f.search_boxes(0, problem.cases[0].lo, problem.cases[0].hi, 512, 8, 8) >= 1
    assert np.all(np.isfinite(f.found[0].output))
