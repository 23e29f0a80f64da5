"""What the engine returns: a small, closed set of outcomes per property.

A VIOLATED verdict always carries at least one counterexample that onnxruntime
confirmed on the original ONNX file; sub-areas proven unsafe by bounds alone,
without a confirmed point, leave a property UNKNOWN (reason ``UNCONFIRMED``).
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass, field

import numpy as np

from ivspec.problem import Problem


class Verdict(enum.Enum):
    VERIFIED = "verified"
    """The property holds for every input of its region (bounds sound for float32 onnxruntime)."""
    VIOLATED = "violated"
    """A counterexample was found and confirmed by onnxruntime."""
    UNKNOWN = "unknown"
    """Neither, within the budget; ``reason`` says why."""


class Reason(enum.Enum):
    """Why a property is UNKNOWN (or why a measure run stopped exploring)."""

    TIMEOUT = "timeout"
    DEPTH = "depth"
    """Sub-areas at the maximum depth are still undecided."""
    BUDGET = "budget"
    """The maximum number of sub-areas was reached."""
    INTERRUPTED = "interrupted"
    """Stopped by the user (Ctrl-C) or a progress callback."""
    UNCONFIRMED = "unconfirmed"
    """Some sub-area is unsafe by its bounds, but no point was confirmed by onnxruntime."""


@dataclass(frozen=True, eq=False)
class Counterexample:
    """An input that violates the property, replayed on the original model."""

    input: np.ndarray
    """(n_in,) network units; every value is exactly representable in the model's precision."""
    raw_input: np.ndarray
    """(n_in,) the same point in the spec's raw units."""
    output: np.ndarray
    """(n_out,) what onnxruntime returned for ``input``."""
    case: int = 0
    """Index of the problem case whose box holds the point and whose formula it breaks."""


@dataclass(frozen=True)
class Volume:
    """Fractions of the property's region; they add up to 1."""

    safe: float
    unsafe: float
    undecided: float


@dataclass(frozen=True)
class Estimate:
    """A sampled ESTIMATE of the failure rate (not a proof): ``failures`` of ``n`` uniform
    points of the region broke the property on onnxruntime, with a two-sided interval.

    See :mod:`ivspec.engine.estimate`. ``n < requested`` when the property's time budget
    cut the sampling short (``n`` is what was actually drawn)."""

    n: int
    failures: int
    rate: float
    """``failures / n`` (0 when ``n`` is 0)."""
    low: float
    high: float
    """The interval holding the true rate with probability at least ``confidence``."""
    method: str
    """How the interval is computed: ``clopper-pearson`` (exact binomial)."""
    confidence: float
    requested: int
    """Points asked for (``CheckOptions.estimate_points``)."""

    @property
    def cut_short(self) -> bool:
        return self.n < self.requested


@dataclass(frozen=True, eq=False)
class PropertyResult:
    name: str
    verdict: Verdict
    reason: Reason | None
    """None when decided (VERIFIED or VIOLATED); set when UNKNOWN, or when a measure run
    stopped early."""
    counterexamples: tuple[Counterexample, ...]
    volume: Volume
    failure_rate: float
    """The paper's figure: the fraction of the region not proven safe (= unsafe + undecided
    volume; under uniform subdivision, the fraction of sub-areas not proven safe)."""
    subareas: int
    """Sub-areas whose bounds were computed."""
    time_s: float
    """Engine time for this property, within the timeout but for the step running at the
    deadline and the recording of what is left (docs/engine.md): preparing the network
    for the engine, falsification, bounding, splitting and the last replay; loading the
    model (``Report.load_seconds``) and the numba kernels (once per process) are not in it."""
    unsafe_lo: np.ndarray
    """(k, n_in) lower corners of the sub-areas not proven safe, network units."""
    unsafe_hi: np.ndarray
    unsafe_proven: np.ndarray
    """(k,) bool: True where the sub-area is proven unsafe throughout, False where undecided."""
    unsafe_case: np.ndarray
    """(k,) int: the case each of those sub-areas belongs to."""
    problem: Problem
    tolerated: bool = False
    """Failure rate within the tolerated violation rate: passes the exit code."""
    ran: bool = True
    """False for a property the run was stopped before it began (Ctrl-C, a progress
    callback): UNKNOWN (INTERRUPTED), its whole region undecided, nothing computed."""
    estimate: Estimate | None = None
    """The sampled failure-rate estimate beside the proven bracket [``volume.unsafe``,
    ``1 - volume.safe``]; None when none was drawn (decide mode by default, ``estimate=0``,
    a region without a usable volume, an interrupted property)."""
    unsafe_safe_coef: np.ndarray | None = None
    """(k, n_in) float64, with ``unsafe_safe_const`` (k,): inside undecided sub-area i,
    every real point x (network units) with ``unsafe_safe_coef[i] . x + unsafe_safe_const[i]
    > 0`` is proven safe (measure mode's partial credit, its best safe halfspace); a row
    without one has coefficients 0 and constant -inf. None when no sub-area has one (decide
    mode, uniform subdivision, no partial credit)."""
    unsafe_safe_const: np.ndarray | None = None
    dropped_subareas: int = 0
    """Sub-areas not proven safe whose arrays :meth:`without_areas` dropped."""

    @property
    def passed(self) -> bool:
        return self.verdict is Verdict.VERIFIED or self.tolerated

    @property
    def unsafe_subareas(self) -> int:
        """How many sub-areas were not proven safe: those listed, and any dropped."""
        return len(self.unsafe_lo) + self.dropped_subareas

    def without_areas(self) -> PropertyResult:
        """This result without the arrays of its sub-areas not proven safe (their number
        kept, ``unsafe_subareas``): what a caller that needs neither a shield nor the
        areas keeps, since a measure run's take hundreds of MB a property."""
        n = self.problem.n_inputs
        return dataclasses.replace(
            self,
            unsafe_lo=np.zeros((0, n)),
            unsafe_hi=np.zeros((0, n)),
            unsafe_proven=np.zeros(0, dtype=bool),
            unsafe_case=np.zeros(0, dtype=np.int64),
            unsafe_safe_coef=None,
            unsafe_safe_const=None,
            dropped_subareas=self.unsafe_subareas,
        )


@dataclass(frozen=True, eq=False)
class Report:
    """One result per property, in the spec's order."""

    properties: tuple[PropertyResult, ...]
    model_sha256: str
    model_path: str | None = None
    spec_path: str | None = None
    options: dict = field(default_factory=dict)
    """The options the run used, as plain values (for reports)."""
    load_seconds: float | None = None
    """Seconds spent loading the model (``Network.load_seconds``), outside every property's
    budget; None when not known."""


@dataclass(frozen=True)
class Progress:
    """A snapshot handed to the progress callback while a property is checked.

    The callback may return False to stop: the property then ends UNKNOWN
    (reason INTERRUPTED) with what was decided so far, and no further property runs.
    """

    property: str
    index: int
    """0-based position of the property in the run."""
    total: int
    """Number of properties in the run."""
    subareas: int
    """Sub-areas bounded so far."""
    decided: float
    """Volume fraction decided so far (proven safe + proven unsafe)."""
    counterexamples: int
    elapsed_s: float
    budget_s: float
    """The per-property timeout."""
    unsafe: float = 0.0
    """Of ``decided``, the volume fraction proven unsafe (the rest is proven safe)."""
