"""specs/panda_workspace.ivs: the case study's 12 properties and the bands beside the limits."""

from __future__ import annotations

import numpy as np

from ivspec.lang import open_problems, open_spec
from tests.lang.helpers import REPO

SPEC = REPO / "specs" / "panda_workspace.ivs"


def test_it_lints_clean():
    spec = open_spec(SPEC)
    assert spec.warnings == ()
    assert spec.n_inputs == 9 and spec.n_outputs == 12


def test_the_twelve_limit_properties():
    problems = open_problems(SPEC, n_inputs=9, n_outputs=12)
    names = [p.name for p in problems]
    limits = [f"theta_{j}{side}" for side in "LR" for j in range(6)]
    assert names[:12] == limits
    assert names[12:] == [f"band_{j}{side}" for side in "LR" for j in range(6)]
    for p in problems:
        j, side = int(p.name.split("_")[1][0]), p.name[-1]
        action = 2 * j if side == "L" else 2 * j + 1
        assert p.action == action
        (case,) = p.cases
        assert case.lo.shape == (1, 9)
        lo, hi = case.lo[0], case.hi[0]
        others = [i for i in range(9) if i != j]
        np.testing.assert_allclose(lo[others], 0)
        np.testing.assert_allclose(hi[others], 1)
        band = 2 / 240 if p.name.startswith("band") else 0
        expected = (1 - band, 1) if side == "L" else (0, band)
        np.testing.assert_allclose((lo[j], hi[j]), expected, atol=1e-12)
        # the chosen action's value above all others violates it; any other winner satisfies it
        ys = np.zeros((2, 12))
        ys[0, action] = 1
        ys[1, (action + 1) % 12] = 1
        assert case.holds(ys).tolist() == [False, True]
        assert case.strict.all()


def test_raw_units_and_names():
    p = open_problems(SPEC)[0]
    assert p.input_names[:7] == ("joint0", "joint1", "joint2", "joint3", "joint4", "joint5",
                                 "target0")  # fmt: skip
    np.testing.assert_allclose(p.raw_inputs(np.ones(9)), [120] * 6 + [0.8523, 0.8523, 1.1853])
    np.testing.assert_allclose(p.raw_inputs(np.zeros(9)), [-120] * 6 + [-0.8523, -0.8523, -0.4226])
