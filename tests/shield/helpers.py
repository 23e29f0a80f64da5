"""Builders shared by the shield tests (and its latency benchmark): problems, results and
box sets made in code."""

from __future__ import annotations

import numpy as np

from ivspec.engine.result import PropertyResult, Report, Verdict, Volume
from ivspec.problem import AtomRef, Case, Or, Problem

N_IN = 9
N_OUT = 12


def never_chosen(name: str, lo, hi, action: int | None) -> Problem:
    """``lo <= x <= hi => argmax != y{action}`` (action None: the same formula, no action)."""
    k = 0 if action is None else action
    others = [j for j in range(N_OUT) if j != k]
    coeffs = np.zeros((len(others), N_OUT))
    for row, j in enumerate(others):
        coeffs[row, j], coeffs[row, k] = 1.0, -1.0
    formula = Or(tuple(AtomRef(i) for i in range(len(others))))
    case = Case(
        np.atleast_2d(lo),
        np.atleast_2d(hi),
        coeffs,
        np.zeros(len(others)),
        np.array([j > k for j in others]),
        formula,
    )
    return Problem.unscaled(name, (case,), action=action)


def result(problem: Problem, lo, hi, failure_rate: float, proven=None) -> PropertyResult:
    lo = np.asarray(lo, dtype=np.float64).reshape(-1, N_IN)
    hi = np.asarray(hi, dtype=np.float64).reshape(-1, N_IN)
    k = lo.shape[0]
    proven = np.zeros(k, bool) if proven is None else np.asarray(proven, bool)
    verdict = Verdict.VERIFIED if k == 0 else Verdict.UNKNOWN
    return PropertyResult(
        name=problem.name,
        verdict=verdict,
        reason=None,
        counterexamples=(),
        volume=Volume(1 - failure_rate, 0.0, failure_rate),
        failure_rate=failure_rate,
        subareas=max(k, 1),
        time_s=0.0,
        unsafe_lo=lo,
        unsafe_hi=hi,
        unsafe_proven=proven,
        unsafe_case=np.zeros(k, np.int64),
        problem=problem,
    )


def pinned_region(dim: int, value: float) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.zeros(N_IN), np.ones(N_IN)
    lo[dim] = hi[dim] = value
    return lo, hi


def quadrants(lo: np.ndarray, hi: np.ndarray, dims=(1, 2)) -> tuple[np.ndarray, np.ndarray]:
    """The region split in half along two dims: 4 sub-areas (row order: 00, 01, 10, 11)."""
    los, his = [], []
    a, b = dims
    for ia in (0, 1):
        for ib in (0, 1):
            low, h = lo.copy(), hi.copy()
            mid_a, mid_b = (lo[a] + hi[a]) / 2, (lo[b] + hi[b]) / 2
            low[a], h[a] = (lo[a], mid_a) if ia == 0 else (mid_a, hi[a])
            low[b], h[b] = (lo[b], mid_b) if ib == 0 else (mid_b, hi[b])
            los.append(low)
            his.append(h)
    return np.array(los), np.array(his)


def report(*results: PropertyResult) -> Report:
    return Report(properties=tuple(results), model_sha256="0" * 64)


def bisect_leaves(n: int, d: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` boxes partitioning [0, 1]^d, made by bisecting random leaves on random inputs:
    sub-areas shaped like a bisection run's, for tests and benchmarks of the index."""
    lo, hi = np.zeros((1, d)), np.ones((1, d))
    while lo.shape[0] < n:
        m = lo.shape[0]
        k = min(m, n - m)
        pick = rng.choice(m, k, replace=False)
        dim = rng.integers(0, d, k)
        mid = 0.5 * (lo[pick, dim] + hi[pick, dim])
        new_lo, new_hi = lo[pick].copy(), hi[pick].copy()
        hi[pick, dim] = mid
        new_lo[np.arange(k), dim] = mid
        lo, hi = np.vstack([lo, new_lo]), np.vstack([hi, new_hi])
    return lo, hi
