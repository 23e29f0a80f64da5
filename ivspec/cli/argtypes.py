"""argparse ``type=`` functions shared by the sub-commands: whole numbers, seconds, fractions.

Each raises :class:`argparse.ArgumentTypeError`, which the parser turns into a usage error
(exit 3). The factories take bounds, so every command can build the ones it needs.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def integer(
    minimum: int | None = None, maximum: int | None = None, *, expected: str | None = None
) -> Callable[[str], int]:
    """An int in ``[minimum, maximum]`` (either bound may be None). ``expected`` names the
    accepted values in the out-of-range message (default: from the bounds)."""
    if expected is None:
        expected = (
            "a positive number"
            if minimum == 1 and maximum is None
            else f"a number >= {minimum}"
            if maximum is None and minimum is not None
            else f"a number <= {maximum:,}"
            if minimum is None and maximum is not None
            else f"a number in [{minimum}, {maximum:,}]"
            if maximum is not None
            else "a whole number"
        )

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {value:,}")
        return value

    return parse


def real(
    minimum: float | None = None,
    maximum: float | None = None,
    *,
    positive: bool = False,
    noun: str = "a number",
    expected: str | None = None,
) -> Callable[[str], float]:
    """A finite float in ``[minimum, maximum]``; ``positive`` also excludes 0. ``noun`` names
    the value when the text is no number, ``expected`` when it is out of range."""
    if expected is None:
        parts = (["> 0"] if positive else []) + ([f">= {minimum}"] if minimum is not None else [])
        parts += [f"<= {maximum}"] if maximum is not None else []
        expected = f"a finite number {' and '.join(parts)}".rstrip()

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {noun}, got {text!r}") from None
        if (
            not math.isfinite(value)
            or (positive and not value > 0)
            or (minimum is not None and value < minimum)
            or (maximum is not None and value > maximum)
        ):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text}")
        return value

    return parse


positive_int = integer(1)
"""An int >= 1 (counts: jobs, sub-areas, episodes)."""
non_negative_int = integer(0)
"""An int >= 0 (depths, seeds)."""
positive_float = real(positive=True, expected="a positive finite number")
"""A finite float > 0 (learning rates, scales)."""
seconds = real(positive=True, noun="seconds", expected="a positive time in seconds")
"""A finite float > 0, named as seconds in its errors."""
fraction = real(0.0, 1.0, noun="a fraction in [0, 1]", expected="a fraction in [0, 1]")
"""A float in [0, 1] (rates, probabilities)."""
