"""The sampled failure-rate estimate: its interval, its sampler, its place in a run."""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np
import pytest

import ivspec
from ivspec.engine import estimate as est
from ivspec.engine.options import DEFAULT_ESTIMATE, CheckOptions
from ivspec.engine.result import PropertyResult, Verdict, Volume
from ivspec.network import mlp_network, random_mlp
from ivspec.problem import AtomRef, Case, Measure, Problem

ALPHA_HALF = Fraction(1, 40)  # (1 - 0.95) / 2


def tail_at_least(k: int, n: int, p: Fraction) -> Fraction:
    return sum((math.comb(n, j) * p**j * (1 - p) ** (n - j) for j in range(k, n + 1)), Fraction(0))


def tail_at_most(k: int, n: int, p: Fraction) -> Fraction:
    return 1 - tail_at_least(k + 1, n, p)


@pytest.mark.parametrize("n", [1, 2, 5, 12])
def test_clopper_pearson_solves_the_exact_binomial_tails(n):
    for k in range(n + 1):
        low, high = est.clopper_pearson(k, n)
        assert 0 <= low <= k / n <= high <= 1
        if k == 0:
            assert low == 0.0
        else:  # P(X >= k | low) = alpha/2, and the bound errs wide
            assert tail_at_least(k, n, Fraction(low)) <= ALPHA_HALF
            assert abs(tail_at_least(k, n, Fraction(low)) - ALPHA_HALF) < 1e-6 * ALPHA_HALF
        if k == n:
            assert high == 1.0
        else:  # P(X <= k | high) = alpha/2, and the bound errs wide
            assert tail_at_most(k, n, Fraction(high)) <= ALPHA_HALF
            assert abs(tail_at_most(k, n, Fraction(high)) - ALPHA_HALF) < 1e-6 * ALPHA_HALF


@pytest.mark.parametrize("n", [4, 13, 30])
def test_clopper_pearson_covers_every_rate_at_least_95_percent(n):
    bounds = [tuple(map(Fraction, est.clopper_pearson(k, n))) for k in range(n + 1)]
    for p in [Fraction(i, 101) for i in range(1, 101)] + [Fraction(1, 1000), Fraction(999, 1000)]:
        coverage = sum(
            math.comb(n, k) * p**k * (1 - p) ** (n - k)
            for k, (low, high) in enumerate(bounds)
            if low <= p <= high
        )
        assert coverage >= Fraction(95, 100), (n, p, float(coverage))


def test_clopper_pearson_for_large_counts_matches_the_beta_quantiles():
    beta = pytest.importorskip("scipy.stats").beta
    n = 200_000
    for k in (1, 3, 420, 100_000, 199_999):
        for confidence in (0.95, est.CHECK_CONFIDENCE):
            tail = (1 - confidence) / 2
            low, high = est.clopper_pearson(k, n, confidence)
            assert low == pytest.approx(beta.ppf(tail, k, n - k + 1), rel=1e-8)
            assert high == pytest.approx(beta.ppf(1 - tail, k + 1, n - k), rel=1e-8)


def test_clopper_pearson_edges_and_bad_counts():
    assert est.clopper_pearson(0, 0) == (0.0, 1.0)
    assert est.clopper_pearson(0, 100)[1] == pytest.approx(1 - 0.025 ** (1 / 100), rel=1e-8)
    for failures, n in [(-1, 5), (6, 5)]:
        with pytest.raises(ValueError):
            est.clopper_pearson(failures, n)


def _case(lo, hi, coeffs, const=0.0) -> Case:
    return Case(
        lo=np.array(lo, float),
        hi=np.array(hi, float),
        coeffs=np.array([coeffs], float),
        consts=np.array([const]),
        strict=np.array([True]),
        formula=AtomRef(0),
    )


def _problem(*cases: Case, name: str = "p") -> Problem:
    return Problem.unscaled(name, cases)


def _chi_square_limit(df: int, z: float = 4.753) -> float:
    """The chi-square quantile with upper tail ~1e-6 (Wilson-Hilferty)."""
    return df * (1 - 2 / (9 * df) + z * math.sqrt(2 / (9 * df))) ** 3


def test_sampler_draws_boxes_by_volume_and_points_uniformly_in_them():
    # volumes 1, 3, 0 (pinned where the others are free), 4 over two cases
    weighted = _problem(
        _case([[0, 0], [0, 0], [0.5, 0]], [[1, 1], [3, 1], [0.5, 1]], [1, 0]),
        _case([[-2, -2]], [[0, 0]], [0, 1]),
    )
    sampler = est.Sampler(weighted, Measure.of_problem(weighted), np.float64, rng(1))
    n = 40_000
    q, box, case = sampler.draw(n)
    assert q.shape == (n, 2)
    assert np.array_equal(case, (box == 3).astype(int))
    assert np.all((q >= sampler.lo[box]) & (q <= sampler.hi[box]))
    counts = np.bincount(box, minlength=4)
    assert counts[2] == 0
    expected = n * np.array([1, 3, 4]) / 8
    chi = float((((counts[[0, 1, 3]] - expected) ** 2) / expected).sum())
    assert chi < _chi_square_limit(2)
    along = np.histogram(q[box == 1, 0], bins=10, range=(0, 3))[0]  # uniform in its box
    flat = along.sum() / 10
    assert float(((along - flat) ** 2 / flat).sum()) < _chi_square_limit(9)


def rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


def test_pinned_inputs_stay_pinned_at_the_model_precision():
    pinned = _problem(_case([[0, 0.1, 0.5]], [[1, 0.1, 0.5]], [1, 0, 0]))
    q, _, _ = est.Sampler(pinned, Measure.of_problem(pinned), np.float32, rng(0)).draw(500)
    assert np.all(q[:, 1] == float(np.float32(0.1)))  # no float32 0.1: fed its nearest
    assert np.all(q[:, 2] == 0.5)
    assert np.array_equal(q, q.astype(np.float32).astype(np.float64))
    assert np.unique(q[:, 0]).size > 400


IDENTITY = mlp_network([np.eye(2)], [np.zeros(2)])
"""y = x, exactly (float32 weights 1 and 0)."""


def two_cases() -> Problem:
    """Failure rate 0.4 by geometry: x0 <= x1 on [0,2]x[0,1] (1/4 of volume 2) and
    x1 <= 0.7 on [-1,0]x[0,1] (7/10 of volume 1): (2/4 + 7/10) / 3."""
    return _problem(_case([[0, 0]], [[2, 1]], [1, -1]), _case([[-1, 0]], [[0, 1]], [0, 1], -0.7))


def test_the_estimate_finds_a_rate_known_by_geometry():
    e = est.sample(two_cases(), IDENTITY, 30_000, seed=0)
    assert (e.n, e.requested, e.method, e.confidence) == (30_000, 30_000, "clopper-pearson", 0.95)
    assert e.rate == e.failures / e.n and e.low <= e.rate <= e.high
    low, high = est.clopper_pearson(e.failures, e.n, 1 - 1e-6)
    assert low <= 0.4 <= high


def test_always_and_never_failing_properties():
    never = est.sample(_problem(_case([[0, 0]], [[1, 1]], [0, 0], 1.0)), IDENTITY, 3000, seed=0)
    always = est.sample(_problem(_case([[0, 0]], [[1, 1]], [0, 0], -1.0)), IDENTITY, 3000, seed=0)
    assert (never.failures, never.low) == (0, 0.0)
    assert (always.failures, always.high) == (3000, 1.0)


def test_the_same_seed_gives_the_same_estimate():
    problem = two_cases()
    first = est.sample(problem, IDENTITY, 5000, seed=7)
    assert est.sample(problem, IDENTITY, 5000, seed=7) == first
    twice = [est.Sampler(problem, Measure.of_problem(problem), np.float32, rng(7)) for _ in "ab"]
    assert np.array_equal(twice[0].draw(100)[0], twice[1].draw(100)[0])
    other = est.sample(_problem(*problem.cases, name="q"), IDENTITY, 5000, seed=7)
    assert other != first  # the property's name is in the seed


def test_a_passed_deadline_stops_after_the_first_batch():
    e = est.sample(two_cases(), IDENTITY, 3 * est.BATCH_POINTS, seed=0, deadline=0.0)
    assert e.n == est.BATCH_POINTS and e.cut_short and e.requested == 3 * est.BATCH_POINTS


def test_a_region_without_volume_has_no_estimate():
    crossing = _problem(_case([[0, 0]], [[1, 0]], [1, 0]), _case([[0, 0]], [[0, 1]], [1, 0]))
    assert not Measure.of_problem(crossing).usable
    assert est.sample(crossing, IDENTITY, 100, seed=0) is None


def test_options_default_per_mode_and_validate():
    assert CheckOptions().estimate_points == 0
    assert CheckOptions(mode="measure").estimate_points == DEFAULT_ESTIMATE == 100_000
    assert CheckOptions(uniform=4).estimate_points == DEFAULT_ESTIMATE
    assert CheckOptions(mode="measure", estimate=0).estimate_points == 0
    assert CheckOptions(estimate=50).estimate_points == 50
    with pytest.raises(ValueError):
        CheckOptions(estimate=-1)


NET = random_mlp([2, 8, 3], seed=3)
HOLDS = _problem(_case([[-1, -1]], [[1, 1]], [0, 0, 0], 1.0), name="holds")


def test_decide_mode_draws_nothing_by_default(monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("sampled in decide mode")

    monkeypatch.setattr(est, "sample", boom)
    result = ivspec.check(NET, HOLDS, timeout=5).properties[0]
    assert result.verdict is Verdict.VERIFIED and result.estimate is None
    off = ivspec.check(NET, HOLDS, timeout=5, mode="measure", estimate=0).properties[0]
    assert off.estimate is None


def test_a_measure_run_carries_its_estimate_inside_the_bracket():
    result = ivspec.check(NET, HOLDS, timeout=5, mode="measure", estimate=2000).properties[0]
    e = result.estimate
    assert result.verdict is Verdict.VERIFIED
    assert (e.n, e.failures, e.low) == (2000, 0, 0.0)
    assert est.conflict(result) is None
    decided = ivspec.check(NET, HOLDS, timeout=5, estimate=300).properties[0]  # asked for
    assert decided.estimate.n == 300


def forged(volume: Volume, failures: int, n: int = 1000) -> PropertyResult:
    result = ivspec.check(NET, HOLDS, timeout=5).properties[0]
    return dataclasses.replace(
        result, name="forged", volume=volume, estimate=est.estimate_of(failures, n, requested=n)
    )


def test_an_estimate_outside_the_bracket_is_a_conflict():
    message = est.conflict(forged(Volume(1.0, 0.0, 0.0), failures=50))
    assert message is not None and "'forged'" in message and "[0, 0]" in message
    assert est.conflict(forged(Volume(1.0, 0.0, 0.0), failures=0)) is None
    assert est.conflict(forged(Volume(0.5, 0.5, 0.0), failures=500)) is None
    assert est.conflict(forged(Volume(0.5, 0.5, 0.0), failures=300)) is not None  # too low
    assert est.conflict(forged(Volume(0.2, 0.1, 0.7), failures=600)) is None
    # the 95% interval of 460 of 1000 misses 0.5, yet a tight bracket [0.5, 0.5] is no bug
    assert est.estimate_of(460, 1000, requested=1000).high < 0.5
    assert est.conflict(forged(Volume(0.5, 0.5, 0.0), failures=460)) is None
