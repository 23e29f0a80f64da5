"""``ivspec.check`` on Problems built in code (api.py, engine/verify.py)."""

from __future__ import annotations

import numpy as np
import pytest

import ivspec
from ivspec.engine.options import CheckOptions
from ivspec.engine.result import Reason, Verdict
from ivspec.errors import SpecError
from ivspec.network import random_mlp
from ivspec.problem import AtomRef, Case, Or, Problem

NET = random_mlp([3, 16, 16, 2], seed=4)
_Y = NET.forward(np.random.default_rng(0).random((20000, 3)))
_D = _Y[:, 0] - _Y[:, 1]
LOW, HIGH = float(_D.min()), float(_D.max())


def _problem(name, const, lo=(0.0, 0.0, 0.0), hi=(1.0, 1.0, 1.0), strict=True, cases=None):
    if cases is None:
        cases = [
            Case(
                np.array([lo]),
                np.array([hi]),
                np.array([[1.0, -1.0]]),
                [const],
                [strict],
                AtomRef(0),
            )
        ]
    return Problem(
        name,
        tuple(cases),
        ("a", "b", "c"),
        ("u", "v"),
        np.ones(3),
        np.zeros(3),
        np.ones(2),
        np.zeros(2),
    )


def _easy():  # y0 - y1 - LOW + margin > 0 everywhere
    return _problem("holds", -LOW + 0.5 * (HIGH - LOW) + 1.0)


def _broken():
    return _problem("breaks", -(0.5 * (LOW + HIGH)))


def test_verdicts_and_order():
    report = ivspec.check(NET, [_easy(), _broken()], timeout=20)
    a, b = report.properties
    assert (a.name, b.name) == ("holds", "breaks")
    assert a.verdict is Verdict.VERIFIED and a.reason is None and a.failure_rate == 0.0
    assert a.volume.safe == 1.0 and a.unsafe_lo.shape == (0, 3)
    assert b.verdict is Verdict.VIOLATED and b.counterexamples
    ce = b.counterexamples[0]
    assert ce.output[0] - ce.output[1] <= 0.5 * (LOW + HIGH)
    assert report.model_sha256 == NET.sha256
    assert report.options["timeout"] == 20


def test_property_filter_and_overrides():
    report = ivspec.check(NET, [_easy(), _broken()], properties=["hol*"], method="interval")
    assert [p.name for p in report.properties] == ["holds"]
    assert report.options["method"] == "interval"
    with pytest.raises(TypeError, match="unknown option"):
        ivspec.check(NET, [_easy()], tiemout=3)


def test_measure_mode_volumes_add_up():
    p = _problem("half", -(0.5 * (LOW + HIGH)))
    r = ivspec.check(NET, p, mode="measure", max_subareas=20000, max_depth=14).properties[0]
    v = r.volume
    assert v.safe + v.unsafe + v.undecided == pytest.approx(1.0)
    assert 0 < v.safe < 1 and v.unsafe > 0
    assert r.failure_rate == pytest.approx(v.unsafe + v.undecided)
    assert r.verdict is Verdict.VIOLATED and 1 <= len(r.counterexamples) <= 10
    # the sampled fraction of the box that holds lies within the proven bounds
    frac_safe = float(np.mean(_D > 0.5 * (LOW + HIGH)))
    assert v.safe - 0.02 <= frac_safe <= v.safe + v.undecided + 0.02
    assert r.unsafe_lo.shape == r.unsafe_hi.shape and r.unsafe_proven.shape == r.unsafe_case.shape
    assert r.unsafe_proven.any() and r.unsafe_lo.shape[0] == r.unsafe_proven.shape[0]


def test_uniform_failure_rate_is_the_fraction_of_cells():
    p = _problem("grid", -(0.5 * (LOW + HIGH)))
    r = ivspec.check(NET, p, uniform=64, method="interval").properties[0]
    assert r.subareas == 64
    assert r.failure_rate == pytest.approx(r.unsafe_lo.shape[0] / 64)
    tol = ivspec.check(NET, p, uniform=64, method="interval", max_violation_rate=1.0)
    assert tol.properties[0].tolerated and tol.properties[0].passed
    strict = ivspec.check(NET, p, uniform=64, method="interval", max_violation_rate=0.0)
    assert not strict.properties[0].tolerated


def test_pinned_input_and_several_cases():
    c1 = Case(
        np.array([[0.0, 0.5, 0.0]]),
        np.array([[1.0, 0.5, 1.0]]),
        np.array([[1.0, -1.0]]),
        [-LOW + 1.0],
        [False],
        AtomRef(0),
    )
    c2 = Case(
        np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.5]]),
        np.array([[0.5, 0.5, 0.5], [1.0, 1.0, 1.0]]),
        np.array([[1.0, -1.0], [-1.0, 1.0]]),
        [-LOW + 1.0, HIGH + 1.0],
        [True, True],
        Or((AtomRef(0), AtomRef(1))),
    )
    r = ivspec.check(NET, _problem("multi", 0.0, cases=[c1, c2])).properties[0]
    assert r.verdict is Verdict.VERIFIED
    bad = Case(c1.lo, c1.hi, c1.coeffs, [-HIGH - 1.0], [False], AtomRef(0))
    r = ivspec.check(NET, _problem("multi2", 0.0, cases=[c2, bad])).properties[0]
    assert r.verdict is Verdict.VIOLATED
    ce = r.counterexamples[0]
    assert ce.case == 1 and ce.input[1] == 0.5


def test_progress_callback_and_interruption():
    seen = []

    def stop(progress):
        seen.append(progress)
        return False

    p = _problem("long", -(0.5 * (LOW + HIGH)))
    report = ivspec.check(NET, [p, _easy()], mode="measure", progress=stop, batch=16)
    first, second = report.properties
    assert first.reason is Reason.INTERRUPTED and second.reason is Reason.INTERRUPTED
    assert second.verdict is Verdict.UNKNOWN and second.subareas == 0
    assert seen and seen[0].property == "long" and seen[0].total == 2


@pytest.mark.parametrize(("method", "budget"), [("interval", 20000), ("symbolic", 9000)])
def test_results_independent_of_jobs(method, budget):
    p = _problem("half", -(0.5 * (LOW + HIGH)))
    a, b = [
        ivspec.check(
            NET, p, mode="measure", max_subareas=budget, jobs=j, batch=8192, method=method, seed=3
        ).properties[0]
        for j in (1, 2)
    ]
    assert (a.subareas, a.volume, a.verdict) == (b.subareas, b.volume, b.verdict)
    assert np.array_equal(a.unsafe_lo, b.unsafe_lo)
    assert np.array_equal(a.unsafe_proven, b.unsafe_proven)
    assert [c.input.tolist() for c in a.counterexamples] == [
        c.input.tolist() for c in b.counterexamples
    ]


def test_budget_reason():
    p = _problem("tight", -(0.5 * (LOW + HIGH)) + 1e-9)
    r = ivspec.check(NET, p, mode="measure", max_subareas=50, batch=8).properties[0]
    assert r.reason is Reason.BUDGET and r.subareas == 50


def test_spec_that_does_not_fit_the_model():
    other = random_mlp([4, 8, 2], seed=0)
    with pytest.raises(SpecError, match="inputs"):
        ivspec.check(other, _easy())


def test_options_object_and_defaults():
    r = ivspec.check(NET, _easy(), options=CheckOptions(method="interval", timeout=5))
    assert r.options["method"] == "interval" and r.properties[0].verdict is Verdict.VERIFIED


def test_spec_text_and_property_patterns():
    spec = (
        "inputs x[3] in [0, 1]\noutputs y[2]\n"
        f"property wide: x0 in [0, 1] => y0 - y1 > {LOW - 1.0}\n"
        f"property wide_too: x0 in [1, 1] => y0 - y1 < {HIGH + 1.0}\n"
        f"property narrow: x0 in [0, 1] => y0 - y1 > {0.5 * (LOW + HIGH)}\n"
    )
    spec = ivspec.parse_spec(spec)
    report = ivspec.check(NET, spec, timeout=20)
    assert [p.verdict for p in report.properties] == [
        Verdict.VERIFIED,
        Verdict.VERIFIED,
        Verdict.VIOLATED,
    ]
    only = ivspec.check(NET, spec, properties="wide*", timeout=20)
    assert [p.name for p in only.properties] == ["wide", "wide_too"]
