"""``floats.bump``: an upper bound of ``x (1 + 2 gamma_{ops+2})`` (hence of the exact value
of a quantity computed with ``ops`` roundings), checked in exact rationals."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from ivspec.floats import FLOAT64_UNIT, bump, gamma

SPECIAL = [0.0, 2.0**-1074, 3 * 2.0**-1074, 2.0**-1022, np.nextafter(2.0**-1022, 0), 1.0, 3.0]


@pytest.mark.parametrize("ops", [0, 1, 3, 8, 64, 1000])
def test_bump_bounds_the_grown_value_in_every_range(ops):
    rng = np.random.default_rng(ops)
    x = np.concatenate(
        [SPECIAL, 10.0 ** rng.uniform(-320, 307, 2000), rng.random(500), [np.finfo(float).max / 2]]
    )
    got = bump(x, ops)
    grow = 1 + 2 * Fraction(gamma(ops + 2, FLOAT64_UNIT))
    for value, bound in zip(x, got, strict=True):
        assert Fraction(float(bound)) >= Fraction(float(value)) * grow
    assert bump(0.0, ops) > 0 and np.isinf(bump(np.inf, ops)) and np.isnan(bump(np.nan, ops))
    loose = 1 + 2 * gamma(ops + 2, FLOAT64_UNIT) + 16 * FLOAT64_UNIT  # a few ulps, no more
    assert np.all(got <= x * loose + 2.0**-1070)
