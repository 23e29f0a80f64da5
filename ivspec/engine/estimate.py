"""A sampled estimate of the failure rate, shown beside the proven bracket.

The bracket [proven unsafe, not proven safe] is what the bounds prove; this is what
sampling says: ``n`` points drawn uniformly in the property's region (a case's box chosen
in proportion to its volume as :class:`~ivspec.problem.Measure` defines it, then a uniform
point of it; pinned inputs stay pinned), cast to the model's precision as the falsifier
feeds its candidates (:func:`~ivspec.engine.falsify.to_precision`: a point with no
admissible image is dropped, not counted), and run through onnxruntime on the original
file. A point fails where its case's formula is false on what onnxruntime returned,
evaluated in float64 (:meth:`~ivspec.problem.Case.holds`): fine for counting, since
only a point within float64 rounding of an atom's zero can be miscounted; a
counterexample is never taken from here.

The interval is Clopper-Pearson's (exact binomial, coverage at least its confidence for
every true rate), computed here without scipy. An estimate whose interval, at the
confidence :data:`CHECK_CONFIDENCE`, lies wholly outside the bracket can only be a bug
(:func:`conflict`).
"""

from __future__ import annotations

import math
import time
import zlib

import numpy as np

from ivspec.engine.falsify import to_precision
from ivspec.engine.options import CheckOptions
from ivspec.engine.result import Estimate, PropertyResult
from ivspec.network.network import Network
from ivspec.problem import Measure, Problem

METHOD = "clopper-pearson"
CONFIDENCE = 0.95
"""The interval the reports show."""
CHECK_CONFIDENCE = 1.0 - 1e-9
"""The interval :func:`conflict` compares with the bracket. Not the 95% one: where the
bracket is tight (a region fully decided), the true rate is its end, and a 95% interval
misses it 5% of the time; at this level a correct engine is flagged once in 10^9."""
BATCH_VALUES = 1 << 20
"""Most input coordinates per onnxruntime batch (points times inputs)."""
BATCH_POINTS = 4096
"""Most points per batch: the budget is checked between batches (the first always runs)."""
STREAM = 0x657374
"""Mixed into the seed, so the estimate's points are not the falsifier's."""


def clopper_pearson(failures: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The two-sided Clopper-Pearson interval for ``failures`` in ``n`` Bernoulli trials.

    ``low`` solves P(X >= failures | low) = alpha / 2, ``high`` solves
    P(X <= failures | high) = alpha / 2 (X ~ Binomial(n, p), alpha = 1 - confidence);
    low = 0 when failures = 0, high = 1 when failures = n; (0, 1) when n = 0.
    """
    if not 0 <= failures <= n:
        raise ValueError(f"need 0 <= failures <= n, got {failures} of {n}")
    if not 0 < confidence < 1:
        raise ValueError("confidence is in (0, 1)")
    tail = (1.0 - confidence) / 2.0
    # P(X >= k | p) = I_p(k, n - k + 1) and P(X <= k | p) = I_{1-p}(n - k, k + 1)
    low = 0.0 if failures == 0 else _solve(failures, n - failures + 1, tail)
    high = 1.0 if failures == n else 1.0 - _solve(n - failures, failures + 1, tail)
    # outward, by more than the incomplete beta's error and the bisection's last step
    low = max(0.0, low * (1.0 - WIDEN) - STEP) if failures else 0.0
    high = min(1.0, high * (1.0 + WIDEN) + STEP) if failures < n else 1.0
    return low, high


WIDEN = 1e-9
"""Relative move outward of each computed end: far more than the error of the incomplete
beta function here, so the interval errs wide, never narrow."""
STEP = 2.0**-52
"""Absolute move outward too: the bisection's resolution next to 1."""


def _solve(a: float, b: float, target: float) -> float:
    """The x in [0, 1] with I_x(a, b) = target, by bisection (I increases in x)."""
    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if _beta_inc(a, b, mid) < target:
            lo = mid
        else:
            hi = mid
    return lo


def _beta_inc(a: float, b: float, x: float) -> float:
    """The regularised incomplete beta function I_x(a, b), a, b > 0 (a continued fraction,
    Numerical Recipes 6.4, on the side where it converges fast)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    log_front = (
        math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    )
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(log_front) * _beta_fraction(a, b, x) / a
    return 1.0 - math.exp(log_front) * _beta_fraction(b, a, 1.0 - x) / b


def _beta_fraction(a: float, b: float, x: float) -> float:
    """The continued fraction of I_x(a, b) by Lentz's method."""
    tiny = 1e-300
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 100_000):
        for aa in (
            m * (b - m) * x / ((a + 2 * m - 1.0) * (a + 2 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1.0)),
        ):
            d = 1.0 + aa * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + aa / c
            c = c if abs(c) > tiny else tiny
            h *= d * c
        if abs(d * c - 1.0) < 1e-15:
            break
    return h


class Sampler:
    """Uniform points of a problem's region at a model precision, batch after batch."""

    def __init__(
        self, problem: Problem, measure: Measure, dtype: np.dtype, rng: np.random.Generator
    ) -> None:
        if not measure.usable:
            raise ValueError(f"property {problem.name!r}: its region has no usable volume")
        self.problem, self.dtype, self.rng = problem, np.dtype(dtype), rng
        self.lo = np.concatenate([c.lo for c in problem.cases])
        self.hi = np.concatenate([c.hi for c in problem.cases])
        self.case = np.concatenate(
            [np.full(c.lo.shape[0], i, dtype=np.int64) for i, c in enumerate(problem.cases)]
        )
        volumes = np.concatenate([measure.volumes(c.lo, c.hi) for c in problem.cases])
        cumulative = np.cumsum(volumes)
        self.cumulative = cumulative / cumulative[-1]
        """Ends at exactly 1, so a box of volume 0 (even the last) is never drawn."""

    def draw(self, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``count`` points: their model-precision values (k, n) as float64, the box and the
        case of each (k,), with k <= count (a point with no admissible image is dropped)."""
        u = self.rng.random(count)
        box = np.searchsorted(self.cumulative, u, side="right")
        lo, hi = self.lo[box], self.hi[box]
        t = self.rng.random(lo.shape)
        x = (1.0 - t) * lo + t * hi  # never forms hi - lo, which may pass the float range
        q, ok = to_precision(x, lo, hi, self.dtype, self.problem.inputs_as_written)
        return q[ok], box[ok], self.case[box[ok]]


def sample(
    problem: Problem,
    network: Network,
    points: int,
    seed: int,
    deadline: float | None = None,
) -> Estimate | None:
    """The failure rate of ``points`` uniform points through onnxruntime (None: the region
    has no usable volume, so no uniform distribution). Batches run while
    ``time.perf_counter() < deadline`` (the first always runs); ``n`` says how many ran."""
    measure = Measure.of_problem(problem)
    if not measure.usable:
        return None
    rng = np.random.default_rng([seed, zlib.crc32(problem.name.encode()), STREAM])
    sampler = Sampler(problem, measure, network.dtype, rng)
    per_batch = max(1, min(BATCH_POINTS, BATCH_VALUES // max(1, problem.n_inputs)))
    n = failures = drawn = 0
    while drawn < points:
        if drawn and deadline is not None and time.perf_counter() >= deadline:
            break
        count = min(per_batch, points - drawn)
        drawn += count
        q, _, case = sampler.draw(count)
        if q.shape[0] == 0:
            continue
        y = network.run_onnx(q)
        for c in np.unique(case):
            rows = case == c
            failures += int(np.count_nonzero(~problem.cases[c].holds(y[rows])))
        n += q.shape[0]
    return estimate_of(failures, n, requested=points)


def estimate_of(failures: int, n: int, requested: int) -> Estimate:
    """An Estimate of ``failures`` in ``n`` points, with its 95% Clopper-Pearson interval."""
    low, high = clopper_pearson(failures, n)
    return Estimate(
        n=n,
        failures=failures,
        rate=failures / n if n else 0.0,
        low=low,
        high=high,
        method=METHOD,
        confidence=CONFIDENCE,
        requested=requested,
    )


def estimate_for(
    problem: Problem, network: Network, options: CheckOptions, deadline: float | None
) -> Estimate | None:
    """The estimate ``options`` ask for (:attr:`CheckOptions.estimate_points`), or None."""
    points = options.estimate_points
    return sample(problem, network, points, options.seed, deadline) if points else None


def conflict(result: PropertyResult) -> str | None:
    """Why ``result`` is inconsistent, or None: its estimate's interval at
    :data:`CHECK_CONFIDENCE` lies wholly outside the proven bracket [unsafe, 1 - safe]."""
    e = result.estimate
    if e is None or e.n == 0:
        return None
    low, high = clopper_pearson(e.failures, e.n, CHECK_CONFIDENCE)
    proven_unsafe, not_safe = result.volume.unsafe, 1.0 - result.volume.safe
    slack = 1e-12  # the volumes are normalised sums of floats
    if high >= proven_unsafe - slack and low <= not_safe + slack:
        return None
    return (
        f"property {result.name!r}: the sampled failure rate {e.failures:,} of {e.n:,} "
        f"(interval [{low:.6g}, {high:.6g}] at confidence 1 - {1 - CHECK_CONFIDENCE:.0e}) "
        f"lies outside the proven bracket [{proven_unsafe:.6g}, {not_safe:.6g}]"
    )
