"""What ``train`` and ``evaluate`` share: the success-radius flag and how rates print."""

from __future__ import annotations

import math

from ivspec.cli.argtypes import real

metres = real(positive=True, noun="metres", expected="a positive distance in metres")
"""A finite distance > 0 in metres (success radii)."""


def percent(x: float) -> str:
    """A rate as a percentage with one decimal; ``n/a`` when not measured (nan)."""
    return "n/a" if math.isnan(x) else f"{100 * x:.1f}%"
