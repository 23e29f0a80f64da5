"""Wide inputs: bounded batches, and counterexamples written short in text."""

from __future__ import annotations

import numpy as np

from ivspec.engine.result import Counterexample
from ivspec.engine.verify import MAX_BATCH_VALUES
from ivspec.problem import AtomRef, Case, Problem
from ivspec.report.common import raw_point


def _problem(n: int) -> Problem:
    case = Case(np.zeros((1, n)), np.ones((1, n)), np.array([[1.0]]), [0.0], [True], AtomRef(0))
    return Problem(
        "p",
        (case,),
        tuple(f"x{i}" for i in range(n)),
        ("y",),
        np.ones(n),
        np.zeros(n),
        np.ones(1),
        np.zeros(1),
    )


def test_counterexample_text_lists_at_most_32_inputs():
    n = 150_528
    cex = Counterexample(np.full(n, 0.5), np.full(n, 0.5), np.zeros(1))
    text = raw_point(_problem(n), cex)
    assert text.startswith("x0=0.5, x1=0.5") and "x31=0.5" in text and "x32=" not in text
    assert text.endswith("... (150,496 more of 150,528 inputs)")
    small = raw_point(_problem(3), Counterexample(np.zeros(3), np.array([1.0, 2, 3]), np.zeros(1)))
    assert small == "x0=1, x1=2, x2=3"


def test_batches_of_wide_inputs_are_capped():
    import ivspec
    from ivspec.network import random_mlp

    net = random_mlp([4096, 2, 1], seed=0)
    # y > -1e9 holds; the run bounds the box in one batch of at most 2**23 / 4096 boxes
    report = ivspec.check(
        net,
        Problem(
            "p",
            (
                Case(
                    np.zeros((1, 4096)),
                    np.ones((1, 4096)),
                    np.array([[1.0]]),
                    [1e9],
                    [True],
                    AtomRef(0),
                ),
            ),
            tuple(f"x{i}" for i in range(4096)),
            ("y",),
            np.ones(4096),
            np.zeros(4096),
            np.ones(1),
            np.zeros(1),
        ),
        timeout=20,
    )
    assert report.properties[0].verdict.value == "verified"
    assert MAX_BATCH_VALUES // 4096 == 2048
