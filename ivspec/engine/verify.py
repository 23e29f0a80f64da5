"""One Problem x Network -> PropertyResult: bounding, bisection and falsification together.

Order of work for a property (all of it counted as engine time, and all of it within
``CheckOptions.timeout``: the clock starts before the network is prepared for the engine,
so preparing a deep network and the first bound count too; loading the numba kernels is
the process's start-up, done once before the first property's clock starts):

1. a search on the region itself: centres and random points of every root box,
   then a few projected gradient steps from the most promising;
2. refinement with a bounder per case: bisection in decide mode, the measuring loop
   (:mod:`ivspec.engine.measure`: best-first, partial credit) in measure mode, or the
   uniform grid; after every batch the
   falsifier looks at it: centres of the boxes proven unsafe are confirmed at once,
   and the undecided boxes nearest to failing give centres, random points and,
   every few batches, gradient steps;
3. if bounds proved some sub-area unsafe but no point was confirmed, a last,
   harder try on those sub-areas;
4. the sampled failure-rate estimate, if asked (``CheckOptions.estimate_points``;
   :mod:`ivspec.engine.estimate`).
"""

from __future__ import annotations

import gc
import time
import zlib
from collections.abc import Callable

import numpy as np

from ivspec.engine import bisect as bs
from ivspec.engine import blas
from ivspec.engine.estimate import estimate_for
from ivspec.engine.falsify import Falsifier
from ivspec.engine.measure import measure
from ivspec.engine.options import CheckOptions
from ivspec.engine.result import Estimate, Progress, PropertyResult, Reason, Verdict, Volume
from ivspec.network.network import Network
from ivspec.problem import Measure, Problem

ProgressCallback = Callable[[Progress], object]

KEEP_COUNTEREXAMPLES = 10
"""Most confirmed counterexamples kept per property (a decide run stops at the first batch)."""
SEARCH_POINTS = 512
"""Random points of the region tried before bisection, per case."""
SEARCH_STARTS = 32
SEARCH_STEPS = 20
BATCH_PROBES = 32
"""Undecided boxes of each batch whose centre and a random point are screened."""
DESCENT_EVERY = 8
"""Every this many batches, gradient steps from the probed boxes."""
PROGRESS_EVERY_S = 0.25
MAX_BATCH_VALUES = 2**23
"""Most box coordinates per batch (sub-areas x inputs): wide inputs get smaller batches, so
the worklist and the bounds stay a few hundred MB however many inputs there are."""


def box_weights(problem: Problem) -> list[np.ndarray]:
    """Volume weight of every root box, per case, normalised over all cases' boxes.

    Volume is :class:`~ivspec.problem.Measure`'s (a box pinned where another box is free
    weighs 0); a region without a usable volume weighs its boxes equally.
    """
    measure = Measure.of_problem(problem)
    vols = [measure.volumes(case.lo, case.hi) for case in problem.cases]
    if not measure.usable:
        count = sum(v.size for v in vols)
        return [np.full(v.size, 1.0 / count) for v in vols]
    return [v / measure.total for v in vols]


class _Hooks(bs.Hooks):
    def __init__(
        self,
        falsifier: Falsifier,
        decide: bool,
        problem: Problem,
        progress: ProgressCallback | None,
        index: int,
        total: int,
        budget: float,
        start: float,
    ) -> None:
        self.f = falsifier
        self.decide = decide
        self.problem = problem
        self.progress = progress
        self.index, self.total, self.budget, self.start = index, total, budget, start
        self.last = -np.inf

    def on_batch(self, task, lo, hi, status, upper, batch_no) -> bool:
        f = self.f
        before = len(f.found)
        if f.full or (f.found and self.decide):
            return bool(f.found)
        false = np.flatnonzero(status == bs.FALSE)
        if false.size:
            pick = false[np.argsort(upper[false], kind="stable")][:8]
            f.confirm_false_boxes(task.index, lo[pick], hi[pick])
        open_ = np.flatnonzero(status == bs.UNKNOWN)
        if open_.size and not (self.decide and f.found) and not f.full:
            pick = open_[np.argsort(upper[open_], kind="stable")][:BATCH_PROBES]
            plo, phi = lo[pick], hi[pick]
            centres = bs.midpoint(plo, phi)
            r = f.rng.random(plo.shape)
            with np.errstate(over="ignore", invalid="ignore"):
                rand = plo + r * (phi - plo)
            rand = np.where(np.isfinite(rand), rand, plo * (1.0 - r) + phi * r)
            x = np.concatenate([centres, rand])
            blo, bhi = np.concatenate([plo, plo]), np.concatenate([phi, phi])
            f.screen_and_confirm(task.index, x, blo, bhi)
            if batch_no % DESCENT_EVERY == 0 and not (self.decide and f.found):
                dx, _ = f.descend(task.index, x, blo, bhi, steps=5)
                f.screen_and_confirm(task.index, dx, blo, bhi)
        return len(f.found) > before

    def keep_going(self, outcome: bs.Outcome, elapsed: float) -> bool:
        if self.progress is None or elapsed - self.last < PROGRESS_EVERY_S:
            return True
        self.last = elapsed
        answer = self.progress(
            Progress(
                property=self.problem.name,
                index=self.index,
                total=self.total,
                subareas=outcome.subareas,
                decided=min(1.0, outcome.safe + outcome.unsafe),
                unsafe=outcome.unsafe,
                counterexamples=len(self.f.found),
                elapsed_s=elapsed,
                budget_s=self.budget,
            )
        )
        return answer is not False


def make_tasks(
    problem: Problem, network: Network, options: CheckOptions, deadline: float | None = None
) -> list[bs.CaseTask]:
    """A bounder per case, each warmed up once (kernels compiled) unless ``deadline``
    (a ``time.perf_counter()`` value, then set on every bounder) has passed."""
    from ivspec.engine.bounds import make_bounder

    weights = box_weights(problem)
    tasks = []
    for i, case in enumerate(problem.cases):
        bounder = make_bounder(
            network, case.coeffs, case.consts, method=options.method, jobs=options.jobs
        )
        bounder.deadline = deadline
        if deadline is None or time.perf_counter() < deadline:
            try:
                bounder.bound(case.lo[:1], case.hi[:1])  # warm-up: compiles the kernels
            except bs.DeadlinePassed:
                pass  # the run then stops at once, TIMEOUT
        tasks.append(
            bs.CaseTask(i, bounder, case.formula, case.strict, case.lo, case.hi, weights[i])
        )
    return tasks


FINAL_ROWS = 32
ESTIMATE_SHARE = 0.25
"""Most of a property's time budget the sampled estimate may take (it runs first); past it
the estimate is labelled cut short with the points it drew."""
"""Proven-unsafe sub-areas replayed per step of the last try (the budget is checked between)."""


_started = False


def start_up() -> None:
    """The process's start-up, before a property's clock starts: load the numba kernels
    (every call: a few ms once loaded), and the first time, collect and freeze what the
    imports and the kernels left (numba's, onnx's: hundreds of thousands of objects) so
    that the collector never scans them again. A full collection over them took 100-150
    ms and fell inside a property's time at random (ACAS Xu in a fresh process: inside
    the first bound of one run in two, 0.12 s of a 0.13 s check)."""
    global _started
    from ivspec.engine.bounds import warm_kernels

    warm_kernels()
    if not _started:
        gc.collect()
        gc.freeze()
        _started = True


def verify(
    problem: Problem,
    network: Network,
    options: CheckOptions,
    *,
    progress: ProgressCallback | None = None,
    index: int = 0,
    total: int = 1,
) -> PropertyResult:
    """Check one property on one network under ``options``."""
    with blas.single_threaded():  # the engine's threads are its own (ivspec/engine/blas.py)
        return _verify(problem, network, options, progress, index, total)


def _verify(problem, network, options, progress, index, total) -> PropertyResult:
    problem.check_fits(network.n_inputs, network.n_outputs)  # E311
    start_up()  # once per process: not this property's work
    start = time.perf_counter()
    deadline = start + options.timeout
    tasks = make_tasks(problem, network, options, deadline)
    mode = options.effective_mode
    decide = mode == "decide"
    batch = options.batch or bs.DEFAULT_BATCH[options.method]
    batch = max(1, min(batch, MAX_BATCH_VALUES // max(1, problem.n_inputs)))
    rng = np.random.default_rng([options.seed, zlib.crc32(problem.name.encode())])
    falsifier = Falsifier(
        network, problem, rng, keep=1 if decide else KEEP_COUNTEREXAMPLES, deadline=deadline
    )
    hooks = _Hooks(falsifier, decide, problem, progress, index, total, options.timeout, start)

    interrupted = False
    estimate = None
    try:
        # the sampled estimate first, within its share of the budget: the engine's loop
        # refines until the deadline, and would leave it no time
        estimate = estimate_for(problem, network, options, start + ESTIMATE_SHARE * options.timeout)
        for task in tasks:
            if time.perf_counter() >= deadline:
                break
            falsifier.search_boxes(
                task.index, task.lo, task.hi, SEARCH_POINTS, SEARCH_STARTS, SEARCH_STEPS
            )
    except KeyboardInterrupt:
        interrupted = True

    if interrupted or (decide and falsifier.found):
        out = bs.Outcome(undecided=1.0, stop=Reason.INTERRUPTED if interrupted else None)
        for task in tasks:
            out.leaves.add(task.lo, task.hi, False, task.index)
    elif options.uniform is not None:
        out = bs.uniform(
            tasks, n=options.uniform, timeout=options.timeout, batch=batch, hooks=hooks, start=start
        )
    else:
        refine = dict(
            n_inputs=problem.n_inputs,
            timeout=options.timeout,
            max_depth=options.max_depth,
            max_subareas=options.max_subareas,
            batch=batch,
            split_rule=options.split,
            hooks=hooks,
            start=start,
        )
        # measure mode refines best-first with partial credit; decide mode bisects
        out = bs.bisect(tasks, decide=True, **refine) if decide else measure(tasks, **refine)
    if out.false_boxes and not falsifier.found and out.stop is not Reason.INTERRUPTED:
        # the last try, in steps, while the budget lasts (the first step always runs)
        lo, hi, proven, case = out.leaves.arrays(problem.n_inputs)
        first = True
        for c in np.unique(case[proven]):
            rows = np.flatnonzero(proven & (case == c))[:256]
            for part in range(0, rows.size, FINAL_ROWS):
                if not first and time.perf_counter() >= deadline:
                    break
                first = False
                pick = rows[part : part + FINAL_ROWS]
                falsifier.confirm_false_boxes(int(c), lo[pick], hi[pick], tries=8)
                if falsifier.found:
                    break
            if falsifier.found:
                break
    for task in tasks:
        close = getattr(task.bounder, "close", None)
        if close is not None:
            close()
    if out.stop is Reason.INTERRUPTED:
        estimate = None
    return _result(problem, options, out, falsifier, time.perf_counter() - start, estimate)


def _result(
    problem: Problem,
    options: CheckOptions,
    out: bs.Outcome,
    falsifier: Falsifier,
    elapsed: float,
    estimate: Estimate | None = None,
) -> PropertyResult:
    lo, hi, proven, case = out.leaves.arrays(problem.n_inputs)
    safe_coef, safe_const = out.leaves.halfspaces(problem.n_inputs) or (None, None)
    complete = out.stop is None and out.leaves.count == 0 and not falsifier.found
    if complete:
        volume = Volume(1.0, 0.0, 0.0)
    else:
        parts = np.array([out.safe, out.unsafe, out.undecided], dtype=np.float64)
        parts = np.clip(parts, 0.0, None)
        parts = parts / parts.sum() if parts.sum() > 0 else np.array([0.0, 0.0, 1.0])
        volume = Volume(float(parts[0]), float(parts[1]), float(parts[2]))
    if falsifier.found:
        verdict = Verdict.VIOLATED
        reason = out.stop if options.effective_mode == "measure" else None
    elif complete:
        verdict, reason = Verdict.VERIFIED, None
    else:
        verdict = Verdict.UNKNOWN
        if out.stop is not None:
            reason = out.stop
        elif out.depth_limited:
            reason = Reason.DEPTH
        else:
            reason = Reason.UNCONFIRMED
    failure = 0.0 if verdict is Verdict.VERIFIED else volume.unsafe + volume.undecided
    tolerated = options.max_violation_rate is not None and failure <= options.max_violation_rate
    return PropertyResult(
        name=problem.name,
        verdict=verdict,
        reason=reason,
        counterexamples=tuple(falsifier.found),
        volume=volume,
        failure_rate=float(failure),
        subareas=out.subareas,
        time_s=elapsed,
        unsafe_lo=lo,
        unsafe_hi=hi,
        unsafe_proven=proven,
        unsafe_case=case,
        problem=problem,
        tolerated=bool(tolerated),
        estimate=estimate,
        unsafe_safe_coef=safe_coef,
        unsafe_safe_const=safe_const,
    )


def interrupted_result(problem: Problem) -> PropertyResult:
    """A property the run was stopped before: UNKNOWN (INTERRUPTED), nothing decided, so
    its root boxes are its undecided areas. They cover its failure rate of 1, as the areas
    of a property stopped during its first search do, so a shield built from the report
    guards the whole region."""
    n = problem.n_inputs
    lo = np.concatenate([c.lo for c in problem.cases])
    hi = np.concatenate([c.hi for c in problem.cases])
    case = np.concatenate([np.full(c.lo.shape[0], i) for i, c in enumerate(problem.cases)])
    return PropertyResult(
        name=problem.name,
        verdict=Verdict.UNKNOWN,
        reason=Reason.INTERRUPTED,
        counterexamples=(),
        volume=Volume(0.0, 0.0, 1.0),
        failure_rate=1.0,
        subareas=0,
        time_s=0.0,
        unsafe_lo=lo.reshape(-1, n),
        unsafe_hi=hi.reshape(-1, n),
        unsafe_proven=np.zeros(lo.shape[0], bool),
        unsafe_case=case.astype(np.int64),
        problem=problem,
        ran=False,
    )
