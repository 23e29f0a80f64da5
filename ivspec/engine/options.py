"""The engine's options: one frozen dataclass, passed explicitly."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

Method = Literal["symbolic", "interval"]
Mode = Literal["decide", "measure"]
Split = Literal["influence", "width"]

DEFAULT_ESTIMATE = 100_000
"""Uniform points of a measure run's sampled failure-rate estimate, unless set."""


@dataclass(frozen=True)
class CheckOptions:
    method: Method = "symbolic"
    """How sub-areas are bounded: linear symbolic bounds (default) or plain intervals
    (the paper's method)."""
    mode: Mode = "decide"
    """``decide`` stops at the first confirmed counterexample or the proof; ``measure``
    explores the whole region within the budget (volumes, failure rate, unsafe sub-areas)."""
    timeout: float = 60.0
    """Seconds of engine time per property."""
    max_depth: int = 60
    """Most bisections on the way from the region to a sub-area (the finest sub-area)."""
    max_subareas: int = 50_000_000
    """Most sub-areas bounded per property."""
    jobs: int = 1
    """Threads for bounding; results do not depend on it."""
    seed: int = 0
    """Seed of the counterexample search; the same seed gives the same report."""
    uniform: int | None = None
    """If set, the paper's mode: split the region into this many equal sub-areas and bound
    each once (a measure run, no refinement)."""
    split: Split = "influence"
    """Which input to bisect: the largest share of the bound gap, or the widest (the paper)."""
    batch: int | None = None
    """Sub-areas per bounding call; None picks per method (symbolic 4096, interval 65536).
    The order of work, hence the result for a given seed, depends on it, not on ``jobs``."""
    max_violation_rate: float | None = None
    """If set, implies ``measure``: a property whose failure rate is at most this is
    tolerated (passes the exit code, keeps its verdict)."""
    estimate: int | None = None
    """Uniform points drawn for a sampled failure-rate estimate beside the proven bracket
    (:mod:`ivspec.engine.estimate`); 0 turns it off; None: :data:`DEFAULT_ESTIMATE` in
    measure mode, none in decide mode (see :attr:`estimate_points`)."""

    def __post_init__(self) -> None:
        if self.method not in ("symbolic", "interval"):
            raise ValueError(f"unknown method {self.method!r}")
        if self.mode not in ("decide", "measure"):
            raise ValueError(f"unknown mode {self.mode!r}")
        if self.split not in ("influence", "width"):
            raise ValueError(f"unknown split rule {self.split!r}")
        if not self.timeout > 0 or self.max_depth < 0 or self.max_subareas < 1 or self.jobs < 1:
            raise ValueError("timeout, max_depth, max_subareas and jobs must be positive")
        if self.seed < 0:
            raise ValueError("seed must be a non-negative integer")
        if self.batch is not None and self.batch < 1:
            raise ValueError("batch needs at least one sub-area")
        if self.uniform is not None and self.uniform < 1:
            raise ValueError("uniform needs at least one sub-area")
        if self.max_violation_rate is not None and not 0 <= self.max_violation_rate <= 1:
            raise ValueError("max_violation_rate is a fraction in [0, 1]")
        if self.estimate is not None and self.estimate < 0:
            raise ValueError("estimate is a number of points >= 0")

    @property
    def effective_mode(self) -> Mode:
        if self.uniform is not None or self.max_violation_rate is not None:
            return "measure"
        return self.mode

    @property
    def estimate_points(self) -> int:
        """Points of the sampled estimate this run draws per property (0: none)."""
        if self.estimate is not None:
            return self.estimate
        return DEFAULT_ESTIMATE if self.effective_mode == "measure" else 0

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)
