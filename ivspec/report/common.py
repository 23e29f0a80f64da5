"""Small formatting helpers shared by the renderings."""

from __future__ import annotations

import numpy as np

from ivspec.engine.result import Counterexample, Estimate, PropertyResult, Verdict
from ivspec.problem import Problem


def number(value: float) -> str:
    """A short human form of a value: up to 6 significant digits, no trailing zeros."""
    value = float(value)
    if value == 0:
        return "0"
    return f"{value:.6g}"


def percent(fraction: float) -> str:
    """A volume fraction as a percentage; never rounds a non-zero fraction to 0 or 1."""
    fraction = float(fraction)
    if fraction <= 0:
        return "0%"
    if fraction >= 1:
        return "100%"
    value = 100.0 * fraction
    text = f"{value:.1f}"
    if text == "0.0":
        return "<0.1%"
    if text == "100.0":
        return ">99.9%"
    return f"{text}%"


def fine_percent(fraction: float) -> str:
    """A sampled rate as a percentage to 3 significant digits (``0.0172%``); never rounds a
    fraction in (0, 1) to 0 or 1."""
    fraction = float(fraction)
    if fraction <= 0:
        return "0%"
    if fraction >= 1:
        return "100%"
    text = f"{100.0 * fraction:#.3g}".rstrip(".")
    return ">99.9%" if text == "100" else f"{text}%"


def estimate_interval(estimate: Estimate) -> str:
    """``0.017% [0.0099%, 0.0272%]``: the sampled rate and its interval."""
    e = estimate
    return f"{fine_percent(e.rate)} [{fine_percent(e.low)}, {fine_percent(e.high)}]"


def estimate_points(estimate: Estimate) -> str:
    """``17 of 100,000 points``, and ``, cut short: 100,000 asked`` when the budget ran out."""
    e = estimate
    text = f"{e.failures:,} of {e.n:,} point{'' if e.n == 1 else 's'}"
    return text + (f", cut short: {e.requested:,} asked" if e.cut_short else "")


def verdict_word(result: PropertyResult) -> str:
    """VERIFIED / VIOLATED / UNKNOWN, with the reason of an UNKNOWN."""
    word = result.verdict.name
    if result.verdict is Verdict.UNKNOWN and result.reason is not None:
        word = f"{word} ({result.reason.value})"
    return word


POINT_ELEMENTS = 32
"""Most elements of a counterexample written in a line of text (the JSON has them all)."""


def raw_point(problem: Problem, cex: Counterexample, limit: int = POINT_ELEMENTS) -> str:
    """A counterexample in the spec's own element names and raw units: ``pos=-1.5 m, vel=0``.

    Past ``limit`` elements (an image input), the first ``limit`` and how many are left."""
    units = problem.input_units if len(problem.input_units) == problem.n_inputs else ()
    raw = np.asarray(cex.raw_input, dtype=np.float64).reshape(-1)
    names = problem.input_names
    parts = []
    for i, name in enumerate(names[:limit]):
        unit = f" {units[i]}" if units and units[i] else ""
        parts.append(f"{name}={number(raw[i])}{unit}")
    if len(names) > limit:
        parts.append(f"... ({len(names) - limit:,} more of {len(names):,} inputs)")
    return ", ".join(parts)


def floats(values: np.ndarray) -> list[float]:
    """Plain Python floats; ``repr`` of each round-trips the float64 (and float32) value exactly."""
    return [float(v) for v in np.asarray(values, dtype=np.float64).reshape(-1)]
