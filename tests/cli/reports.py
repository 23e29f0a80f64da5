"""Hand-built Reports for the rendering tests: a real tiny model, real counterexamples.

Every counterexample here was found by onnxruntime on the model's bytes and breaks its
property, so the tests that replay written counterexamples test the writers, not luck.
"""

from __future__ import annotations

import numpy as np

from ivspec.engine.result import (
    Counterexample,
    PropertyResult,
    Reason,
    Report,
    Verdict,
    Volume,
)
from ivspec.network import Network, random_mlp
from ivspec.problem import AtomRef, Case, Problem

INPUTS = ("pos", "vel")
OUTPUTS = ("left", "stay", "right")
SCALE = np.array([0.5, 1.0])
"""pos is raw metres in [-2, 2], the network sees [-1, 1]; vel is unscaled."""


def network() -> Network:
    return random_mlp([2, 8, 3], seed=3)


def problem(name: str, lo, hi, coeffs, const: float = 0.0, doc: str = "") -> Problem:
    case = Case(
        lo=np.array([lo], float),
        hi=np.array([hi], float),
        coeffs=np.array([coeffs], float),
        consts=np.array([const]),
        strict=np.array([True]),
        formula=AtomRef(0),
    )
    return Problem(
        name=name,
        cases=(case,),
        input_names=INPUTS,
        output_names=OUTPUTS,
        input_scale=SCALE,
        input_offset=np.zeros(2),
        output_scale=np.ones(3),
        output_offset=np.zeros(3),
        doc=doc,
    )


def violations(net: Network, prob: Problem, k: int = 2, seed: int = 0) -> list[Counterexample]:
    """Up to ``k`` points of the first case that onnxruntime says break the property."""
    case = prob.cases[0]
    rng = np.random.default_rng(seed)
    x = rng.uniform(case.lo[0], case.hi[0], size=(400, prob.n_inputs)).astype(np.float32)
    y = net.run_onnx(x)
    bad = np.flatnonzero(~case.holds(y))[:k]
    return [
        Counterexample(
            input=x[i].astype(np.float64), raw_input=prob.raw_inputs(x[i]), output=y[i], case=0
        )
        for i in bad
    ]


def result(
    prob: Problem,
    verdict: Verdict,
    *,
    reason=None,
    cex=(),
    safe=1.0,
    unsafe=0.0,
    subareas=1,
    time_s=0.25,
    boxes=None,
    tolerated=False,
) -> PropertyResult:
    undecided = max(0.0, 1.0 - safe - unsafe)
    if boxes is None:
        lo = np.zeros((0, prob.n_inputs))
        hi, proven, case = lo.copy(), np.zeros(0, bool), np.zeros(0, np.int64)
    else:
        lo, hi, proven = boxes
        case = np.zeros(len(lo), np.int64)
    return PropertyResult(
        name=prob.name,
        verdict=verdict,
        reason=reason,
        counterexamples=tuple(cex),
        volume=Volume(safe, unsafe, undecided),
        failure_rate=unsafe + undecided,
        subareas=subareas,
        time_s=time_s,
        unsafe_lo=np.asarray(lo, float),
        unsafe_hi=np.asarray(hi, float),
        unsafe_proven=np.asarray(proven, bool),
        unsafe_case=case,
        problem=prob,
        tolerated=tolerated,
    )


def mixed_report(net: Network) -> Report:
    """Three properties: one VERIFIED, one VIOLATED (2 counterexamples), one UNKNOWN."""
    # "stay beats left" (y1 - y0 > 0) somewhere it fails, to have counterexamples
    probe = problem("stay_over_left", [-1, -1], [1, 1], [-1, 1, 0], doc="stay beats left")
    cex = violations(net, probe)
    assert cex, "the fixture model should break stay_over_left somewhere"
    # a trivially true atom (0*y + 1 > 0): VERIFIED by construction
    always = problem("always", [-1, -1], [1, 1], [0, 0, 0], 1.0)
    maybe = problem("maybe", [-0.5, -0.5], [0.5, 0.5], [1, 0, -1])
    lo = np.array([[-1.0, -1.0], [0.0, -1.0], [-1.0, 0.0]])
    hi = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    return Report(
        properties=(
            result(always, Verdict.VERIFIED, subareas=1, time_s=0.01),
            result(
                probe,
                Verdict.VIOLATED,
                cex=cex,
                safe=0.25,
                unsafe=0.5,
                subareas=7,
                boxes=(lo, hi, np.array([True, False, True])),
            ),
            result(
                maybe,
                Verdict.UNKNOWN,
                reason=Reason.TIMEOUT,
                safe=0.9,
                subareas=12345,
                boxes=(lo[:1] / 2, hi[:1] / 2, np.array([False])),
                time_s=60.0,
            ),
        ),
        model_sha256=net.sha256,
        options={"mode": "decide", "timeout": 60.0},
    )
